"""Wall time of the 25-s paper scenario at 1 kHz (one run, FTC on) and per-step cost by component.
Usage: python benchmarks/offline_speed.py"""
import time

import numpy as np

from eha_ftc_ros.core.controller import Controller
from eha_ftc_ros.core.faults import FaultSet
from eha_ftc_ros.core.plant import Plant
from eha_ftc_ros.core.sensors import SensorSuite
from eha_ftc_ros.core.simulate import Scenario, load_setup, package_config_dir, run


def per_call(fn, n=20000):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main():
    sc = Scenario.from_yaml(package_config_dir() / "scenarios" / "paper.yaml")
    s = load_setup(sc)
    run(s, ftc=True)  # warm-up (numba cache)
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        run(s, ftc=True)
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    print(f"25-s paper scenario, 25001 samples, FTC on: best of 5 {wall:.3f} s wall ({wall / 25001 * 1e6:.1f} us/step), "
          f"median {sorted(walls)[2]:.3f} s; goal 0.5 s")
    T = s.plant_cfg.sample_period_s
    plant = Plant(s.true_plant, T)
    sens = SensorSuite.from_dict({})
    faults = FaultSet.from_specs(sc.faults)
    fe = s.fault_estimator()
    uio, gate = fe.uio, fe.gate
    ctrl = Controller(s.plant_cfg.plant, s.ctrl_params, sc.reference, T)
    y = [0.0, plant.x[2], plant.x[3]]
    uio.correct(y[1:])
    fe.correct(y[1:])
    k = [0]

    def fault_step():
        k[0] += 1
        faults.apply_array(k[0] * T, y)

    def uio_step():
        uio.correct(y[1:])
        uio.predict(1.0)

    def fe_step():
        fe.correct(y[1:])
        fe.predict(1.0)
    rows = [("plant.step (10 RK4 substeps, numba)", per_call(lambda: plant.step(0.4))),
            ("sensors.measure", per_call(lambda: sens.measure(0.0, 8e5, 3e5))),
            ("faults.apply_array", per_call(fault_step)),
            ("uio.correct + predict", per_call(uio_step)),
            ("gate.step", per_call(lambda: gate.step(np.array([1.0])))),
            ("  FaultEstimator.correct + predict (all of the above three)", per_call(fe_step)),
            ("controller.step", per_call(lambda: ctrl.step(1.0, y, [0.0], [0.0])))]
    for name, us in rows:
        print(f"  {name:40s} {us:7.2f} us/call")
    parts = [r for r in rows if not r[0].startswith("  ")]
    print(f"  {'sum of components':40s} {sum(r[1] for r in parts):7.2f} us; the rest is logging and loop overhead")
    import os
    print(f"  (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
