"""The corners of the declared operating envelope as short scenarios (issue 10's robustness set).

``envelope_cases`` builds one scenario mapping per corner from config/envelope.yaml and
config/uncertainty.yaml: references at the amplitude, speed and offset limits; faults at 0.1x,
1x, 10x and 30x the paper's 6 kPa, and with the onset at peak velocity; the noise and
quantisation limits; each uncertainty bound, one at a time (with a fault); the head-side
configuration.  ``check_case`` runs one without and with FTC and returns its figures and the
rules it breaks (rule 2: nothing diverges or leaves physics; rule 5: FTC never worse than no FTC
+ 0.02 mm per window for faults above the minimum compensated size; signed eta consistent).
test/robustness asserts that no rule is broken; benchmarks/robustness_table.py prints the table.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

PAPER_FAULT_PA = 6000.0
TOLERANCE_MM = 0.02
DURATION_S = 5.0
WINDOWS_S = [[0.0, 2.5], [2.5, 5.0]]


def _case(name, reference, faults=(), noise=None, overrides=None, estimator=None, tags=()):
    doc = {"name": name, "duration_s": DURATION_S, "reference": dict(reference), "faults": list(faults),
           "windows_s": WINDOWS_S}
    if noise:
        doc["sensor_noise"] = noise
    if overrides:
        doc["plant_overrides"] = overrides
    if estimator:
        doc["estimator"] = estimator
    return {"scenario": doc, "tags": tuple(tags)}


def _bias(sensor, magnitude, onset):
    return {"kind": "bias", "sensor": sensor, "magnitude": float(magnitude), "onset_s": float(onset)}


def envelope_cases(env: dict, unc: dict) -> list[dict]:
    """Scenario mappings (with tags) for every corner of the envelope (module docstring)."""
    r = env["reference"]
    xmax, vmax = float(r["max_position_m"]), float(r["max_speed_m_s"])
    n = env["noise"]
    paper = {"amplitude_m": 0.02, "frequency_rad_s": 1.25}
    refs = {
        "amplitude": {"amplitude_m": xmax, "frequency_rad_s": min(1.25, vmax / xmax)},
        "speed": {"amplitude_m": 0.2 * xmax / 0.625, "frequency_rad_s": vmax / (0.2 * xmax / 0.625)},
        "offset_low": {"amplitude_m": 0.2 * xmax, "frequency_rad_s": vmax / (0.2 * xmax), "offset_m": -0.8 * xmax},
        "offset_high": {"amplitude_m": 0.2 * xmax, "frequency_rad_s": vmax / (0.2 * xmax), "offset_m": 0.8 * xmax},
    }
    out = []
    for k, ref in refs.items():
        out.append(_case(f"ref_{k}_fault_free", ref, tags=("reference",)))
        out.append(_case(f"ref_{k}_bias_1x", ref, [_bias("rod_pressure", PAPER_FAULT_PA, 2.0)], tags=("reference",)))
    for scale in (0.1, 1.0, 10.0, 30.0):
        out.append(_case(f"fault_{scale:g}x", paper, [_bias("rod_pressure", scale * PAPER_FAULT_PA, 2.0)],
                         tags=("fault",)))
    sp = refs["speed"]
    t_peak_v = 2 * math.pi / sp["frequency_rad_s"]            # v = A w cos(w t) peaks here
    out.append(_case("fault_onset_peak_velocity", sp, [_bias("rod_pressure", PAPER_FAULT_PA, t_peak_v)],
                     tags=("fault",)))
    out.append(_case("fault_30x_onset_peak_velocity", sp,
                     [_bias("rod_pressure", 30 * PAPER_FAULT_PA, t_peak_v)], tags=("fault",)))
    step = float(n["pressure_full_scale_pa"]) / 2 ** int(n["min_quantization_bits"])
    noises = {
        "uniform_max": {s: {"noise": "uniform", "amplitude": float(n["max_uniform_pa"]), "seed": i + 1}
                        for i, s in enumerate(("head_pressure", "rod_pressure"))},
        "gaussian_max": {s: {"noise": "gaussian", "amplitude": float(n["max_gaussian_std_pa"]), "seed": i + 3}
                         for i, s in enumerate(("head_pressure", "rod_pressure"))},
        "quantized": {s: {"noise": "uniform", "amplitude": 200.0, "quantization": step, "seed": i + 5}
                      for i, s in enumerate(("head_pressure", "rod_pressure"))},
    }
    for k, nz in noises.items():
        out.append(_case(f"noise_{k}_fault_free", paper, noise=nz, tags=("noise",)))
        out.append(_case(f"noise_{k}_bias_1x", paper, [_bias("rod_pressure", PAPER_FAULT_PA, 2.0)], noise=nz,
                         tags=("noise",)))
    for par, (lo, hi) in unc.items():
        for s in (lo, hi):
            out.append(_case(f"unc_{par}_x{s:g}", paper, [_bias("rod_pressure", PAPER_FAULT_PA, 2.5)],
                             overrides={par: {"scale": s}}, tags=("uncertainty",)))
    head = {"gains": "uio_gains_head.yaml", "measured_outputs": ["position", "head_pressure", "rod_pressure"],
            "faulty_sensors": ["head_pressure"], "scaling": {"position_m": 0.02, "velocity_m_s": 0.025,
                                                              "head_pressure_pa": 1e5, "rod_pressure_pa": 1e5,
                                                              "fault_pa": 1e5, "disturbance_n": 1.0}}
    out.append(_case("head_bias_1x", paper, [_bias("head_pressure", PAPER_FAULT_PA, 2.0)], estimator=head,
                     tags=("head",)))
    out.append(_case("head_bias_10x_noise", paper, [_bias("head_pressure", 10 * PAPER_FAULT_PA, 2.0)],
                     noise={"head_pressure": {"noise": "uniform", "amplitude": 1000.0, "seed": 9},
                            "position": {"noise": "gaussian", "amplitude": 1e-5, "seed": 10}},
                     estimator=head, tags=("head",)))
    return out


def check_case(case: dict, config_dir: str | Path | None = None) -> dict:
    """Run one case without and with FTC; return {"name", "results", "broken": [rule texts], figures}."""
    from .simulate import Scenario, load_setup, results_for, run
    sc = Scenario.from_dict(case["scenario"])
    setup = load_setup(sc, config_dir)
    broken = []
    try:
        a, b = run(setup, ftc=False), run(setup, ftc=True)
    except Exception as exc:  # noqa: BLE001 - rule 2: a crash is a broken rule, reported, not raised
        return {"name": sc.name, "results": None, "broken": [f"rule 2: {type(exc).__name__}: {exc}"]}
    res = results_for(setup, a, b)
    p = setup.true_plant
    for tag, log in (("no FTC", a), ("FTC", b)):
        if not (np.all(np.isfinite(log.x)) and np.all(np.isfinite(log.xhat)) and np.all(np.isfinite(log.fhat))):
            broken.append(f"rule 2: non-finite values ({tag})")
        if log.resets:
            broken.append(f"rule 2: {log.resets} observer reset(s) ({tag})")
        if np.max(np.abs(log.x[:, 0])) > p.half_stroke_m + 0.005:
            broken.append(f"rule 2: piston at {np.max(np.abs(log.x[:, 0])) * 1e3:.1f} mm, beyond the stroke ({tag})")
        if np.min(log.x[:, 2:]) < 0.0 or np.max(log.x[:, 2:]) > p.relief_pressure_pa + 1e6:
            broken.append(f"rule 2: chamber pressure out of [0, relief + 10 bar] ({tag})")
    mag = max([abs(float(f.get("magnitude", 0.0))) for f in sc.faults] or [0.0])
    gate = setup.gains.get("certificate", {}).get("calibration", {})
    mcf = max(gate.get("min_compensated_fault_pa", [math.inf]) or [math.inf])
    above = bool(sc.faults) and mag >= mcf
    ef, ec = res["no_ftc"]["e_max_mm"], res["ftc"]["e_max_mm"]
    if above or not sc.faults:
        for i, (x, y) in enumerate(zip(ef, ec)):
            if y is not None and x is not None and y > x + TOLERANCE_MM:
                broken.append(f"rule 5: window {i}: FTC {y:.4f} mm > no FTC {x:.4f} + {TOLERANCE_MM} mm")
    if above and res["ftc"].get("missed_detection"):
        broken.append(f"rule 5: a {mag:g} Pa fault (above the minimum compensated {mcf:.0f} Pa) was missed")
    for i, eta in enumerate(res["eta_pos_percent"]):
        if eta is not None and (eta < 0) != (i in res["ftc_worse_windows"]):
            broken.append(f"rule 6: window {i}: eta {eta:.1f} % disagrees with ftc_worse_windows")
    fr = res["ftc"].get("false_alarm_rate")
    if fr is not None and fr > 0.01:
        broken.append(f"false-alarm rate {100 * fr:.2f} % > 1 % of fault-free samples")
    return {"name": sc.name, "results": res, "broken": broken, "magnitude_pa": mag, "above_mcf": above,
            "tags": case["tags"], "min_compensated_fault_pa": mcf}
