"""One campaign run: the offline ``simulate`` path without and with FTC, flattened into one table row.

Workers return metrics only (no time series), so memory stays bounded whatever the campaign size.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
import traceback
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..simulate import (RunLog, Scenario, Setup, check_fault_samples, check_reference, load_setup, results_for,
                        run, scenario_overrides)
from .spec import CampaignSpec, axis_kind, run_seed

#: |residual| beyond this (sensor units) = the observer diverged (the estimator node's threshold)
DIVERGED_RESIDUAL = 1e8

#: STAND-IN tolerance: a window counts as "FTC worse" when signed eta < -this (%), so that
#: differences at the noise floor of a fault-free window do not count
WORSE_TOLERANCE_PERCENT = 5.0

#: per-run metrics taken from results_for (key, arrow type); None when absent (see STANDIN_KEYS)
RUN_METRICS = (("mean_abs_error_mm", "float"), ("rmse_mm", "float"), ("fault_estimate_max_error_pa", "float"),
               ("fault_estimate_rms_error_pa", "float"), ("fault_peak_pa", "float"),
               ("detection_delay_s", "float"), ("false_alarm_rate", "float"), ("missed_detection", "bool"),
               ("fault_episodes", "int"), ("missed_episodes", "int"), ("alarm_at_onset_episodes", "int"),
               ("max_alpha", "float"), ("observer_resets", "int"))
#: STAND-INS: metrics the lead adds to results_for; computed here (from the RunLog) only while absent
STANDIN_KEYS = ("false_alarm_rate", "missed_detection", "fault_estimate_rms_error_pa")

# one Setup per worker process and estimator configuration (load_setup is not free)
_SETUPS: dict = {}


def setup_for(scenario: Scenario, config_dir: str | Path | None = None) -> Setup:
    """load_setup(scenario), reusing this process's cached setup of the same estimator configuration
    and controller mode; only the simulated plant (plant_overrides) and the scenario change."""
    key = (str(config_dir), json.dumps(scenario.estimator, sort_keys=True), scenario.controller_mode)
    base = _SETUPS.get(key)
    if base is None:
        base = _SETUPS[key] = load_setup(scenario, config_dir)
    model = base.plant_cfg.plant
    true_plant = model.replace(**scenario_overrides(model, scenario.plant_overrides))
    check_reference(scenario, true_plant)
    check_fault_samples(scenario, base.plant_cfg.sample_period_s)
    return dataclasses.replace(base, true_plant=true_plant, scenario=scenario)


def _fault_window(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """Samples where some fault of the scenario is active (onset_s <= t < onset_s + duration_s)."""
    active = np.zeros(t.shape, dtype=bool)
    for f in scenario.faults:
        on = float(f.get("onset_s", 0.0))
        dur = f.get("duration_s")
        end = math.inf if dur is None else on + float(dur)
        active |= (t >= on) & (t < end)
    return active


def standin_metrics(setup: Setup, log: RunLog, run_res: Mapping) -> dict:
    """STAND-IN for the lead's per-run keys (used only where results_for lacks them):
    false_alarm_rate = fraction of fault-free samples (after the gate arms) with alpha > 0;
    missed_detection = a fault was injected and never detected (detection_delay_s null);
    fault_estimate_rms_error_pa = RMS of f_hat - f after the gate arms (faulty channels)."""
    t = log.t
    armed = t >= setup.gate_params.arm_after_s
    alarm = np.any(log.alpha > 0, axis=1) if log.alpha.size else np.zeros(t.shape, bool)
    free = armed & ~_fault_window(setup.scenario, t)
    with np.errstate(over="ignore", invalid="ignore"):
        rms = (float(np.sqrt(np.mean((log.fhat[armed] - log.f_true[armed]) ** 2)))
               if log.fhat.size and armed.any() else None)
    out = {"false_alarm_rate": float(np.mean(alarm[free])) if free.any() else None,
           "missed_detection": (run_res.get("detection_delay_s") is None) if setup.scenario.faults else None,
           "fault_estimate_rms_error_pa": rms}
    return out


def diverged(log: RunLog) -> str | None:
    """A message if the observer or the plant left the finite / bounded region, else None."""
    for name, a in (("plant state", log.x), ("state estimate", log.xhat), ("fault estimate", log.fhat)):
        if not np.all(np.isfinite(a)):
            k = int(np.argmax(~np.all(np.isfinite(a.reshape(len(a), -1)), axis=1)))
            return f"{name} not finite from t = {log.t[k]:.3f} s"
    if log.residual.size and float(np.max(np.abs(log.residual))) >= DIVERGED_RESIDUAL:
        k = int(np.argmax(np.max(np.abs(log.residual), axis=1) >= DIVERGED_RESIDUAL))
        return f"|residual| >= {DIVERGED_RESIDUAL:g} at t = {log.t[k]:.3f} s"
    return None


def columns(spec: CampaignSpec) -> list[tuple[str, str]]:
    """The table's columns (name, type in float|int|bool|str|list_int), in order."""
    cols = [("index", "int"), ("seed", "int")]
    for name in spec.axes:
        cols.append((name, "str" if axis_kind(name)[1] in ("kind", "sensor") else "float"))
    cols += [("status", "str"), ("message", "str"), ("wall_time_s", "float")]
    nw = len(Scenario.from_dict(spec.base).windows_s)
    for r in ("no_ftc", "ftc"):
        cols += [(f"{r}.e_max_mm.w{i}", "float") for i in range(nw)]
        cols += [(f"{r}.{k}", t) for k, t in RUN_METRICS]
    cols += [(f"eta_pos_percent.w{i}", "float") for i in range(nw)]
    cols += [("ftc_worse_windows", "list_int"), ("ftc_worse", "bool"), ("rmse_improvement_percent", "float"),
             ("standin_metrics", "str"), ("scenario", "str")]
    return cols


def _signed_eta(res: Mapping) -> tuple[list, list]:
    """Signed eta per window and the windows where FTC is worse.  The lead's results_for makes eta
    signed and adds ftc_worse_windows; before that (no ftc_worse_windows key) eta is |.|, so the
    signed value is recomputed here from e_max (STAND-IN), worse meaning eta < -WORSE_TOLERANCE_PERCENT."""
    if "ftc_worse_windows" in res:
        return list(res["eta_pos_percent"]), [int(i) for i in res["ftc_worse_windows"]]
    eta, worse = [], []
    for i, (a, b) in enumerate(zip(res["no_ftc"]["e_max_mm"], res["ftc"]["e_max_mm"])):
        if a is None or b is None or a == 0:
            eta.append(None)
            continue
        eta.append((a - b) / a * 100.0)
        if eta[-1] < -WORSE_TOLERANCE_PERCENT:
            worse.append(i)
    return eta, worse


def run_one(spec: CampaignSpec, index: int, point: Mapping | None = None) -> dict:
    """Run ``index`` of the campaign: its row (every column of ``columns(spec)``).  Never raises for
    a failing run: status 'error' and the message instead; 'diverged' when the observer blew up."""
    t0 = time.perf_counter()
    cols = columns(spec)
    row: dict[str, Any] = {c: None for c, _ in cols}
    point = spec.point(index) if point is None else point
    row.update({"index": int(index), "seed": run_seed(spec.seed, index), "status": "ok", "message": ""})
    row.update(point)
    stage = "scenario"
    try:
        doc = spec.scenario_doc(index, point)
        row["scenario"] = json.dumps(doc, sort_keys=True, default=float)
        sc = Scenario.from_dict(doc)
        setup = setup_for(sc, spec.config_dir)
        logs = {}
        for r, ftc in (("no_ftc", False), ("ftc", True)):
            stage = r
            logs[r] = run(setup, ftc=ftc)
        stage = "metrics"
        res = results_for(setup, logs["no_ftc"], logs["ftc"])
        standins = set()
        for r in ("no_ftc", "ftc"):
            rr = res[r]
            stand = standin_metrics(setup, logs[r], rr) if any(k not in rr for k in STANDIN_KEYS) else {}
            for i, v in enumerate(rr["e_max_mm"]):
                row[f"{r}.e_max_mm.w{i}"] = v
            for k, _ in RUN_METRICS:
                if k in rr:
                    row[f"{r}.{k}"] = rr[k]
                elif k in stand:
                    row[f"{r}.{k}"] = stand[k]
                    standins.add(k)
            if not sc.faults:
                row[f"{r}.missed_detection"] = None
            msg = diverged(logs[r])
            if msg is None and (rr.get("observer_resets") or 0) > 0:
                msg = f"observer reset {rr['observer_resets']} time(s)"
            if msg is not None:   # both diverged: both named (the FTC run's message hid the no-FTC one)
                prev = row["message"] + "; " if row["status"] == "diverged" else ""
                row["status"], row["message"] = "diverged", f"{prev}{r}: {msg}"
        eta, worse = _signed_eta(res)
        for i, v in enumerate(eta):
            row[f"eta_pos_percent.w{i}"] = v
        row["ftc_worse_windows"] = worse
        row["ftc_worse"] = bool(worse)
        a, b = row["no_ftc.rmse_mm"], row["ftc.rmse_mm"]
        row["rmse_improvement_percent"] = (a - b) / a * 100.0 if a and b is not None else None
        row["standin_metrics"] = ",".join(sorted(standins))
        if res.get("warnings") and not row.get("message"):  # status stays ok: the numbers are there, with a caveat
            row["message"] = "warning: " + " | ".join(res["warnings"])[:500]
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, never the end of the campaign
        # a core check that refuses non-finite numbers mid-run means the loop blew up: diverged
        text = str(exc).lower()
        blew_up = isinstance(exc, OverflowError) or any(w in text for w in ("finite", "nan", "infinity"))
        row["status"] = "diverged" if blew_up and row["scenario"] else "error"
        last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        where = f" ({Path(last.filename).name}:{last.lineno})" if last else ""
        row["message"] = f"{stage}: " + " ".join(f"{type(exc).__name__}: {exc}".split())[:500] + where
    row["wall_time_s"] = time.perf_counter() - t0
    for c, t in cols:   # plain types, NaN -> None
        v = row[c]
        if t == "float" and v is not None:
            v = float(v)
            row[c] = v if math.isfinite(v) else None
    return row


def run_batch(spec_doc: Mapping, config_dir: str | None, items: list) -> list[dict]:
    """A Dask task: the rows of the runs ``items`` [(index, point), ...] of the spec ``spec_doc``;
    ``config_dir`` None = the worker's own package config/ (on another host, another path)."""
    spec = _spec_from_doc(spec_doc, config_dir)
    return [run_one(spec, int(i), p) for i, p in items]


_SPECS: dict = {}


def _spec_from_doc(doc: Mapping, config_dir: str | None) -> CampaignSpec:
    key = (json.dumps(doc, sort_keys=True, default=str), str(config_dir))
    sp = _SPECS.get(key)
    if sp is None:
        sp = _SPECS[key] = CampaignSpec(doc, "campaign", None, config_dir)
    return sp
