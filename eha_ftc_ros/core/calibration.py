"""Monte Carlo calibration of the residual gate and the divergence monitor (issue 10, rule 4).

Fault-free closed-loop runs (FTC off) are drawn, seeded, from the declared operating envelope
(config/envelope.yaml: reference amplitude, speed and offset; sensor noise and quantisation) and
the declared model uncertainty (config/uncertainty.yaml: the simulated plant differs from the
estimator's model).  Two passes:

1. noise-free runs (model uncertainty only): the gate level (filtered |fhat - b|) they reach is
   what model error makes look like a fault; the gate's floors are threshold_low = margin x the
   (1 - false_alarm_target) quantile of those levels over all armed samples, threshold_high =
   threshold_high_ratio x threshold_low.  The largest healthy-channel
   innovation sets the divergence monitor's bound (x monitor_margin, never below a physical floor).
2. runs with noise and uncertainty, through the final gate (floors + the constant-false-alarm
   term that adapts to the measured noise): the false-alarm rate (fraction of armed fault-free
   samples with alpha > 0) is measured there and must stay below the target.

A run with a NaN, an observer reset, an estimate projected onto the physical box or (noise-free)
a healthy-channel innovation beyond the monitor's physical floor for the monitor's number of
samples is a divergence: the
calibration refuses the gain (CalibrationError).  The minimum detectable fault is reported:
a constant fault is compensated fully (alpha = 1) above threshold_high + the largest fake fault.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .params import ConfigError, PlantConfig, load_yaml

CALIBRATION_SEED = 20261216


class CalibrationError(RuntimeError):
    """The fault-free calibration diverged or produced NaN: the gain is not fit for the envelope."""


def _load(path: str | Path, key: str | None = None) -> dict:
    path = Path(path)
    doc = load_yaml(path)
    if not isinstance(doc, dict) or (key is not None and not isinstance(doc.get(key), dict)):
        raise ConfigError(f"{path}: expected a mapping" + (f" with '{key}'" if key else ""))
    return doc[key] if key else doc


def load_envelope(path: str | Path) -> dict:
    """config/envelope.yaml as a dict (validated: positive limits)."""
    env = _load(path)
    try:
        r, n = env["reference"], env["noise"]
        for k in ("max_position_m", "max_speed_m_s", "min_amplitude_m", "min_frequency_rad_s"):
            if not float(r[k]) > 0:
                raise ConfigError(f"{path}: reference.{k} must be > 0")
        for k in ("max_uniform_pa", "max_gaussian_std_pa", "position_std_m", "pressure_full_scale_pa",
                  "position_full_scale_m"):
            if not float(n[k]) >= 0:
                raise ConfigError(f"{path}: noise.{k} must be >= 0")
        if not 4 <= int(n["min_quantization_bits"]) <= 32:
            raise ConfigError(f"{path}: noise.min_quantization_bits must be in [4, 32]")
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: malformed envelope ({exc!s})") from None
    return env


def load_uncertainty(path: str | Path, plant=None) -> dict[str, tuple[float, float]]:
    """config/uncertainty.yaml as {plant parameter: (low scale, high scale)}."""
    unc = _load(path, "uncertainty")
    out = {}
    for k, v in unc.items():
        if plant is not None and not hasattr(plant, k):
            raise ConfigError(f"{path}: unknown plant parameter {k!r}")
        try:
            lo, hi = (float(a) for a in v["scale"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"{path}: {k} must be {{scale: [low, high]}}, got {v!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= 1 <= hi):
            raise ConfigError(f"{path}: {k}: need 0 < low <= 1 <= high, got [{lo}, {hi}]")
        out[k] = (lo, hi)
    return out


def draw_reference(rng: np.random.Generator, env: dict) -> dict:
    """A sine reference inside the envelope: amplitude, frequency (A w <= max speed), offset."""
    r = env["reference"]
    xmax, vmax = float(r["max_position_m"]), float(r["max_speed_m_s"])
    A = float(rng.uniform(float(r["min_amplitude_m"]), xmax))
    wmax = vmax / A
    w = float(rng.uniform(min(float(r["min_frequency_rad_s"]), wmax), wmax))
    off = float(rng.uniform(-(xmax - A), xmax - A))
    return {"amplitude_m": A, "frequency_rad_s": w, "offset_m": off}


def draw_noise(rng: np.random.Generator, env: dict, seed: int) -> dict:
    """Sensor noise and quantisation inside the envelope (pressures; position std up to the limit)."""
    n = env["noise"]
    out = {}
    for i, s in enumerate(("head_pressure", "rod_pressure")):
        if rng.uniform() < 0.5:
            d = {"noise": "uniform", "amplitude": float(rng.uniform(0, float(n["max_uniform_pa"])))}
        else:
            d = {"noise": "gaussian", "amplitude": float(rng.uniform(0, float(n["max_gaussian_std_pa"])))}
        if rng.uniform() < 0.3:
            d["quantization"] = float(n["pressure_full_scale_pa"]) / 2 ** int(n["min_quantization_bits"])
        d["seed"] = int(seed + 1 + i)
        out[s] = d
    out["position"] = {"noise": "gaussian", "amplitude": float(rng.uniform(0, float(n["position_std_m"]))),
                       "seed": int(seed)}
    return out


def draw_plant(rng: np.random.Generator, unc: dict) -> dict:
    """plant_overrides {param: {scale: s}}, s uniform in the declared range of each parameter."""
    return {k: {"scale": float(rng.uniform(lo, hi))} for k, (lo, hi) in unc.items()}


def fault_free_scenarios(n: int, seed: int, env: dict, unc: dict, duration_s: float, noisy: bool) -> list[dict]:
    """``n`` seeded fault-free scenario mappings (run i uses the generator of (seed, i))."""
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, int(noisy)])
        doc = {"name": f"calibration_{'noisy' if noisy else 'clean'}_{i}", "duration_s": float(duration_s),
               "reference": draw_reference(rng, env), "faults": [], "plant_overrides": draw_plant(rng, unc),
               "windows_s": [[0.0, float(duration_s)]]}
        if noisy:
            doc["sensor_noise"] = draw_noise(rng, env, 1000 * i + 17)
        out.append(doc)
    return out


@dataclass
class _Job:
    doc: dict
    plant_cfg: PlantConfig
    design: Any
    K: np.ndarray
    gate: Any
    monitor: Any
    ctrl: Any
    floor: float = 2e4


def _run_one(job: _Job) -> dict:
    """One fault-free run (FTC off); the figures the calibration needs."""
    from .simulate import Scenario, Setup, run, scenario_overrides
    sc = Scenario.from_dict(job.doc)
    true = job.plant_cfg.plant.replace(**scenario_overrides(job.plant_cfg.plant, sc.plant_overrides))
    setup = Setup(job.plant_cfg, true, job.design, {"K": job.K}, job.gate, job.ctrl, sc, job.monitor)
    try:
        log = run(setup, ftc=False)
    except (ValueError, FloatingPointError) as exc:
        return {"name": sc.name, "finite": False, "resets": 0, "error": f"{type(exc).__name__}: {exc}"}
    est = job.design.est
    healthy = [i for i, s in enumerate(est.measured_outputs) if s not in est.faulty_sensors]
    T = job.plant_cfg.sample_period_s
    armed = log.t >= job.gate.arm_after_s
    a = T / (job.gate.filter_time_constant_s + T)
    r_rel = T / (job.gate.release_time_constant_s + T)
    levels, series = [], []
    for j in range(log.fhat.shape[1]):
        lvl, peak = 0.0, 0.0
        ser = np.empty(int(np.sum(armed)))
        for i, v in enumerate(np.abs(log.fhat[armed, j])):
            lvl += (a if v > lvl else r_rel) * (v - lvl)
            peak = max(peak, lvl)
            ser[i] = lvl
        levels.append(peak)
        series.append(ser)
    finite = bool(np.all(np.isfinite(log.xhat)) and np.all(np.isfinite(log.fhat)) and np.all(np.isfinite(log.x)))
    # longest run of samples with a healthy-channel innovation beyond the physical floor
    beyond = np.zeros(log.t.shape, dtype=bool)
    for i in healthy:
        beyond |= ~(np.abs(log.innovation[:, i]) <= job.floor)
    longest, cur = 0, 0
    for b in beyond[armed]:
        cur = cur + 1 if b else 0
        longest = max(longest, cur)
    return {"name": sc.name, "finite": finite, "resets": int(log.resets), "clipped": int(log.clipped),
            "beyond_floor_samples": int(longest),
            "level_peak": levels, "level_series": series, "fhat_peak": [float(np.max(np.abs(log.fhat[armed, j]))) for j in range(log.fhat.shape[1])],
            "innov_peak": [float(np.max(np.abs(log.innovation[armed, i]))) for i in range(log.innovation.shape[1])],
            "healthy": healthy, "false_alarm_samples": int(np.sum(np.any(log.alpha[armed] > 0, axis=1))),
            "armed_samples": int(np.sum(armed)), "emax_mm": float(np.max(np.abs(log.x[:, 0] - log.x_ref)) * 1e3)}


def _map(jobs: list, workers: int, progress: Callable | None) -> list[dict]:
    out = []
    if workers <= 1:
        for i, j in enumerate(jobs):
            out.append(_run_one(j))
            if progress:
                progress(i + 1, len(jobs))
        return out
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as ex:  # no idle processes
        for i, r in enumerate(ex.map(_run_one, jobs, chunksize=4)):
            out.append(r)
            if progress:
                progress(i + 1, len(jobs))
    return out


def calibrate(design, K: np.ndarray, plant_cfg: PlantConfig, ctrl, cal: dict, env: dict, unc: dict,
              fault_noise_gain: float, n_runs: int = 200, duration_s: float = 6.0, seed: int = CALIBRATION_SEED,
              workers: int = 2, progress: Callable | None = None):
    """Return (ResidualGateParams, MonitorParams, report dict); raise CalibrationError on divergence.

    ``cal``: estimator.yaml ``calibration`` (time constants, arm_after_s, baseline_window_s, margins,
    noise_multiplier, false_alarm_target, monitor_samples, monitor_floor_pa); ``n_runs`` in total
    (half noise-free, half noisy).
    """
    from .estimator import MonitorParams, ResidualGateParams
    q, p = len(design.est.faulty_sensors), len(design.est.measured_outputs)
    common = dict(filter_time_constant_s=cal["filter_time_constant_s"],
                  release_time_constant_s=cal["release_time_constant_s"], arm_after_s=cal["arm_after_s"],
                  baseline_window_s=cal["baseline_window_s"])
    probe = ResidualGateParams([1e30] * q, [2e30] * q, **common)
    open_monitor = MonitorParams([1e30] * p, 10 ** 5)
    n1 = max(1, n_runs // 2)
    clean = fault_free_scenarios(n1, seed, env, unc, duration_s, noisy=False)
    floor = float(cal["monitor_floor_pa"])
    r1 = _map([_Job(d, plant_cfg, design, K, probe, open_monitor, ctrl, floor) for d in clean], workers,
              (lambda i, n: progress(i, n_runs)) if progress else None)
    bad = [r for r in r1 if not r["finite"]]
    if bad:
        raise CalibrationError(f"{len(bad)} of {len(r1)} noise-free calibration runs produced NaN/inf "
                               f"(first: {bad[0]['name']}{': ' + bad[0]['error'] if 'error' in bad[0] else ''}): "
                               "the gain is not fit for the envelope")
    M = int(cal["monitor_samples"])
    bad = [r for r in r1 if r["clipped"] or r["beyond_floor_samples"] >= M]
    if bad:
        r = bad[0]
        raise CalibrationError(
            f"{len(bad)} of {len(r1)} noise-free calibration runs diverged (first: {r['name']}: healthy innovation "
            f"beyond {floor:g} for {r['beyond_floor_samples']} samples, {r['clipped']} estimates projected onto "
            "the physical box): the gain is not fit for the envelope")
    fake = [max(r["level_peak"][j] for r in r1) for j in range(q)]
    # the low threshold: the (1 - false_alarm_target) quantile of every armed noise-free sample's gate level
    # (x margin): model error alone raises alpha in at most that fraction of fault-free samples
    quant = [float(np.quantile(np.concatenate([r["level_series"][j] for r in r1]), 1.0 - cal["false_alarm_target"]))
             for j in range(q)]
    low = [max(cal["threshold_margin"] * f, cal["threshold_floor_pa"]) for f in quant]
    healthy = r1[0]["healthy"]
    bound = []
    for i in range(p):
        peak = max(r["innov_peak"][i] for r in r1)
        bound.append(max(cal["monitor_margin"] * peak, cal["monitor_floor_pa"]) if i in healthy else 1e30)
    ratio = float(cal["threshold_high_ratio"])
    if not ratio > 1.0:
        raise ConfigError(f"calibration.threshold_high_ratio must be > 1, got {ratio}")
    gate = ResidualGateParams(low, [ratio * v for v in low], noise_multiplier=cal["noise_multiplier"],
                              fault_noise_gain=float(fault_noise_gain), **common)
    monitor = MonitorParams(bound, int(cal["monitor_samples"]))
    noisy = fault_free_scenarios(n_runs - n1, seed, env, unc, duration_s, noisy=True)
    r2 = _map([_Job(d, plant_cfg, design, K, gate, monitor, ctrl, floor) for d in noisy], workers,
              (lambda i, n: progress(n1 + i, n_runs)) if progress else None)
    bad = [r for r in r2 if not r["finite"] or r["resets"] or r["clipped"]]
    if bad:
        raise CalibrationError(f"{len(bad)} of {len(r2)} noisy fault-free calibration runs diverged (NaN or "
                               f"observer reset; first: {bad[0]['name']}{': ' + bad[0]['error'] if 'error' in bad[0] else ''}"
                               "): the gain is not fit for the envelope")
    fa_samples = sum(r["false_alarm_samples"] for r in r2)
    armed = sum(r["armed_samples"] for r in r2)
    fa_rate = fa_samples / max(armed, 1)
    if fa_rate > cal["false_alarm_target"]:
        raise CalibrationError(f"false-alarm rate {fa_rate:.4%} on the noisy calibration runs exceeds the "
                               f"target {cal['false_alarm_target']:.2%}: raise calibration.noise_multiplier")
    report = {"runs": len(r1) + len(r2), "runs_noise_free": len(r1), "runs_noisy": len(r2),
              "duration_s": float(duration_s), "seed": int(seed),
              "fake_fault_level_max_pa": [float(v) for v in fake],
              "fake_fault_level_quantile_pa": [float(v) for v in quant],
              "false_alarm_rate": float(fa_rate), "false_alarm_runs": int(sum(1 for r in r2 if r["false_alarm_samples"])),
              "false_alarm_target": float(cal["false_alarm_target"]),
              "min_detectable_fault_pa": [float(lo + f) for lo, f in zip(low, fake)],
              "min_compensated_fault_pa": [float(ratio * lo + f) for lo, f in zip(low, fake)],
              "healthy_innovation_max": [float(max(r["innov_peak"][i] for r in r1 + r2)) for i in range(p)],
              "observer_resets": 0}
    return gate, monitor, report
