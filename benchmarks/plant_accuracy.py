"""Plant integrator vs scipy solve_ivp (Radau, rtol 1e-9) on the closed-loop pump command of the
paper scenario (FTC on).  Prints the largest position difference.  Usage:
    python benchmarks/plant_accuracy.py [duration_s]"""
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from eha_ftc_ros.core.params import kernel_vector
from eha_ftc_ros.core.plant import derivatives, disturbance
from eha_ftc_ros.core.simulate import Scenario, load_setup, package_config_dir, run


def compare(duration_s: float) -> float:
    sc = Scenario.from_yaml(package_config_dir() / "scenarios" / "paper.yaml")
    sc.duration_s = duration_s
    setup = load_setup(sc)
    log = run(setup, ftc=True)
    T = setup.plant_cfg.sample_period_s
    p = setup.true_plant
    pv = kernel_vector(p)
    d = np.array([p.disturbance_bias_n, p.disturbance_amplitude_n, p.disturbance_frequency_hz])
    out = np.empty(4)
    x = log.x[0].copy()
    worst = 0.0
    for k in range(len(log.t) - 1):  # one solve per sample: the input is held over [t_k, t_k+1]
        u = log.u[k]

        def f(t, s):
            derivatives(s, u, disturbance(t, d), pv, out)
            return out.copy()
        sol = solve_ivp(f, (k * T, (k + 1) * T), x, method="DOP853", rtol=1e-10, atol=[1e-13, 1e-12, 1e-5, 1e-5])
        x = sol.y[:, -1]
        worst = max(worst, abs(x[0] - log.x[k + 1, 0]))
        # re-synchronise nothing: both integrate independently from the same start
    return worst


if __name__ == "__main__":
    dur = float(sys.argv[1]) if len(sys.argv) > 1 else 25.0
    t0 = time.perf_counter()
    w = compare(dur)
    print(f"plant RK4 (10 substeps/ms) vs solve_ivp DOP853 rtol 1e-10 over {dur} s: "
          f"max |position difference| = {w * 1e9:.3f} nm ({time.perf_counter() - t0:.1f} s)")
