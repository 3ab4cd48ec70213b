"""What each model error costs (docs/method.md section 11): for every parameter at the issue's
default bounds, one at a time, fault-free, at the paper reference and at the speed limit: the largest
fake fault the estimator sees (|fhat - b| after arming, Pa) and the position error (mm).

Usage: python benchmarks/uncertainty_sensitivity.py
"""
from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: the issue's default uncertainty (config/uncertainty.yaml declares the narrowed ranges)
ISSUE_DEFAULTS = {"pump_displacement_m3_per_rad": (0.98, 1.02), "bulk_modulus_pa": (0.9, 1.1), "mass_kg": (0.9, 1.1),
                  "viscous_damping_n_s_per_m": (0.7, 1.3), "coulomb_friction_n": (0.5, 1.5),
                  "spring_stiffness_n_per_m": (0.95, 1.05), "leakage_coefficient_m3_per_s_pa": (0.5, 2.0),
                  "accumulator_pressure_pa": (0.95, 1.05), "check_valve_conductance_m3_per_s_pa": (0.8, 1.2),
                  "payload_force_n": (0.95, 1.05)}
REFS = {"paper": {"amplitude_m": 0.02, "frequency_rad_s": 1.25}, "speed": {"amplitude_m": 0.008, "frequency_rad_s": 5.0}}


def one(args):
    from eha_ftc_ros.core.simulate import Scenario, load_setup, run
    ref, par, scale = args
    doc = {"name": "s", "duration_s": 6.0, "reference": REFS[ref], "faults": [],
           "plant_overrides": {par: {"scale": scale}}, "windows_s": [[0.0, 6.0]]}
    s = load_setup(Scenario.from_dict(doc))
    log = run(s, ftc=False)
    armed = log.t >= s.gate_params.arm_after_s
    return ref, par, scale, float(np.max(np.abs(log.fhat[armed, 0]))), float(np.max(np.abs(log.x[:, 0] - log.x_ref)) * 1e3)


def main() -> int:
    jobs = [(r, p, s) for r in REFS for p, b in ISSUE_DEFAULTS.items() for s in b]
    with ProcessPoolExecutor(2) as ex:
        rows = list(ex.map(one, jobs))
    print("| parameter | scale | fake fault, paper ref [Pa] | fake fault, speed limit [Pa] | e_max paper [mm] |")
    print("|---|---|---|---|---|")
    by = {(r, p, s): (f, e) for r, p, s, f, e in rows}
    for p, b in ISSUE_DEFAULTS.items():
        for s in b:
            fp, ep = by[("paper", p, s)]
            fs, _ = by[("speed", p, s)]
            print(f"| {p} | {s:g} | {fp:.0f} | {fs:.0f} | {ep:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
