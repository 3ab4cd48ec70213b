"""Performance metrics of a run and the results.json schema (pure Python, no ROS).

Tracking error e = x_ref - x.  Inputs are SI (s, m, Pa); the tables are in mm as in the
paper (Table 1: max |e| per time window without / with FTC, Table 2: eta_pos, Eq. 41).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .params import ConfigError

#: Time windows (s) of the paper's Tables 1 and 2.
PAPER_WINDOWS_S = ((0.0, 6.0), (6.0, 12.0), (12.0, 18.5), (18.5, 19.5), (19.5, 25.0))
#: Paper Table 1: max |e| (mm) per window, without and with FTC.
PAPER_TABLE1 = {
    "no_ftc_e_max_mm": [0.8405, 2.3003, 1.0510, 1.2006, 1.4143],
    "ftc_e_max_mm": [0.08040, 0.06410, 0.06401, 0.04556, 0.06384],
}
#: Paper Table 2: eta_pos (%) per window.
PAPER_TABLE2_ETA_PERCENT = [90.4, 97.21, 93.9, 96.2, 95.5]
#: Paper, sensor-noise case: mean |e| (mm) over the run.
PAPER_NOISE_MEAN_ABS_MM = {"no_ftc": 1.08265, "ftc": 0.0212}

M_TO_MM = 1000.0
_REQUIRED_RUN_KEYS = ("e_max_mm", "mean_abs_error_mm", "rmse_mm")


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------
def _vec(name: str, a: Any) -> np.ndarray:
    try:
        v = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a 1-D array of numbers") from None
    if v.ndim != 1:
        raise ConfigError(f"{name} must be 1-D, got shape {v.shape}")
    return v


def _same_len(**arrays: np.ndarray) -> int:
    lens = {k: len(v) for k, v in arrays.items()}
    if len(set(lens.values())) > 1:
        raise ConfigError("arrays must have equal lengths, got " + ", ".join(f"{k}={n}" for k, n in lens.items()))
    return next(iter(lens.values()))


def check_windows(windows: Sequence[Sequence[float]]) -> list[list[float]]:
    """Validate time windows [(lo_s, hi_s), ...] (finite, lo < hi); returns [[lo, hi], ...]."""
    if isinstance(windows, (str, bytes)) or not isinstance(windows, Sequence) or len(windows) == 0:
        raise ConfigError(f"windows must be a non-empty list of (lo_s, hi_s), got {windows!r}")
    out = []
    for i, w in enumerate(windows):
        if isinstance(w, (str, bytes)) or not isinstance(w, Sequence) or len(w) != 2:
            raise ConfigError(f"windows[{i}] must be a pair (lo_s, hi_s), got {w!r}")
        lo, hi = w
        for k, v in (("lo", lo), ("hi", hi)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise ConfigError(f"windows[{i}] {k} must be a finite number, got {v!r}")
        if not lo < hi:
            raise ConfigError(f"windows[{i}] must have lo < hi, got ({lo!r}, {hi!r})")
        out.append([float(lo), float(hi)])
    return out


# --------------------------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------------------------
def window_max_abs(t, e, windows=PAPER_WINDOWS_S) -> list[float]:
    """max |e| over the samples with lo <= t < hi, per window (the last window includes hi).

    ``t`` (s) and ``e`` (any unit): 1-D arrays of equal length.  Returns one float per window,
    in the unit of ``e``; NaN for a window without samples.
    """
    tv, ev = _vec("t", t), _vec("e", e)
    _same_len(t=tv, e=ev)
    ws = check_windows(windows)
    out = []
    for i, (lo, hi) in enumerate(ws):
        mask = (tv >= lo) & ((tv <= hi) if i == len(ws) - 1 else (tv < hi))
        out.append(float(np.max(np.abs(ev[mask]))) if mask.any() else math.nan)
    return out


def eta_pos_percent(e_f_max, e_c_max) -> list[float]:
    """Paper Eq. (41), SIGNED: eta = (e_f - e_c) / e_f * 100 per window.

    ``e_f_max``: max error without FTC, ``e_c_max``: with FTC (same unit, equal lengths, >= 0).
    Returns a list of floats (%): negative where FTC made the error worse (the paper's |...| would
    hide that); NaN where e_f == 0 or either value is NaN.
    """
    f, c = _vec("e_f_max", e_f_max), _vec("e_c_max", e_c_max)
    _same_len(e_f_max=f, e_c_max=c)
    out = []
    for a, b in zip(f.tolist(), c.tolist()):
        out.append(math.nan if a == 0.0 or math.isnan(a) or math.isnan(b) else (a - b) / a * 100.0)
    return out


def worse_windows(e_f_max, e_c_max, tolerance: float = 0.0) -> list[int]:
    """Indices of the windows where FTC's max error exceeds no-FTC's by more than ``tolerance``."""
    f, c = _vec("e_f_max", e_f_max), _vec("e_c_max", e_c_max)
    _same_len(e_f_max=f, e_c_max=c)
    return [i for i, (a, b) in enumerate(zip(f.tolist(), c.tolist())) if b > a + tolerance]


def mean_abs(e) -> float:
    """mean |e| (unit of e); NaN for an empty array."""
    v = _vec("e", e)
    return float(np.mean(np.abs(v))) if v.size else math.nan


def rmse(e) -> float:
    """sqrt(mean e^2) (unit of e); NaN for an empty array."""
    v = _vec("e", e)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def slope_change_times(t, f, rel_tol: float = 1e-9) -> list[float]:
    """Sample times where the piecewise-linear signal ``f`` changes slope (incl. steps).

    Flags sample i when |s_i - s_{i-1}| * (t_{i+1} - t_{i-1}) / 2 (the second difference for
    uniform sampling) exceeds ``rel_tol * max|f|``; s_i = slope between samples i and i+1.
    ``t`` (s) strictly increasing.  Returns times in s (empty if f is constant).
    """
    tv, fv = _vec("t", t), _vec("f", f)
    n = _same_len(t=tv, f=fv)
    if not (isinstance(rel_tol, (int, float)) and math.isfinite(rel_tol) and rel_tol >= 0):
        raise ConfigError(f"rel_tol must be a finite number >= 0, got {rel_tol!r}")
    if n < 3:
        return []
    dt = np.diff(tv)
    if not np.all(dt > 0):
        raise ConfigError("t must be strictly increasing")
    scale = float(np.max(np.abs(fv)))
    if scale == 0.0:
        return []
    s = np.diff(fv) / dt
    d2 = np.abs(np.diff(s)) * 0.5 * (dt[1:] + dt[:-1])
    idx = np.nonzero(d2 > rel_tol * scale)[0] + 1
    return tv[idx].tolist()


def fault_estimate_max_error(t, f_true, f_hat, exclude_after_change_s: float = 0.05,
                             breakpoints: Sequence[float] | None = None, rel_tol: float = 1e-9) -> float:
    """max |f_hat - f_true| excluding samples within ``exclude_after_change_s`` after a slope change.

    ``t`` (s), ``f_true`` and ``f_hat`` (same unit, e.g. Pa): 1-D arrays of equal length.
    The changes are ``breakpoints`` (absolute times in s) if given, else detected from f_true
    with slope_change_times(t, f_true, rel_tol).  A sample is excluded when
    t_c <= t < t_c + exclude_after_change_s for some change time t_c.  Returns a float (unit
    of f); NaN when no sample is left.  For faults that follow the signal (gain, noise,
    dropout, delay) pass explicit breakpoints (e.g. onset and end), or every sample is a change.
    """
    tv, fv, hv = _vec("t", t), _vec("f_true", f_true), _vec("f_hat", f_hat)
    _same_len(t=tv, f_true=fv, f_hat=hv)
    ex = exclude_after_change_s
    if isinstance(ex, bool) or not isinstance(ex, (int, float)) or not math.isfinite(ex) or ex < 0:
        raise ConfigError(f"exclude_after_change_s must be a finite number >= 0, got {ex!r}")
    if breakpoints is None:
        changes = slope_change_times(tv, fv, rel_tol)
    else:
        changes = _vec("breakpoints", breakpoints).tolist()
        if any(not math.isfinite(c) for c in changes):
            raise ConfigError("breakpoints must be finite")
    keep = np.ones(tv.shape, dtype=bool)
    for c in changes:
        keep &= ~((tv >= c) & (tv < c + ex))
    if not keep.any():
        return math.nan
    return float(np.max(np.abs(hv[keep] - fv[keep])))


def fault_episodes(fault_active, merge_gap: int = 0) -> list[tuple[int, int]]:
    """The fault episodes of a run: [(first, stop), ...] sample index ranges (stop exclusive) of the
    runs of ``fault_active`` (bool, 1-D); runs separated by at most ``merge_gap`` inactive samples
    are one episode (a piecewise fault crossing zero, a dropout between spans)."""
    a = np.asarray(fault_active, dtype=bool)
    if a.ndim != 1:
        raise ConfigError("fault_active must be 1-D")
    if isinstance(merge_gap, bool) or not isinstance(merge_gap, (int, np.integer)) or merge_gap < 0:
        raise ConfigError(f"merge_gap must be an integer >= 0, got {merge_gap!r}")
    idx = np.nonzero(a)[0]
    if idx.size == 0:
        return []
    breaks = np.nonzero(np.diff(idx) > merge_gap + 1)[0]
    starts = np.concatenate([idx[:1], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks] + 1, idx[-1:] + 1])
    return [(int(a0), int(b0)) for a0, b0 in zip(starts, stops)]


def detection_summary(t, fault_active, detected, merge_gap: int = 0) -> dict:
    """The detection figures of a run, from one pass over its fault episodes (fault_episodes):

    * ``detection_delays_s``: per episode, the time (s) from its first sample to the first sample
      of it where the fault is active and ``detected``; NaN for an episode never detected while
      its fault was active (a missed episode), and NaN for an episode whose onset found the alarm
      already raised (``detected`` at the sample before it: a false alarm or another fault's
      release), whose delay cannot be measured -- before, that was a delay of 0.0 s. A detection
      after the fault has ended is not a detection of it (in fault-free samples it is a false
      alarm, false_alarm_rate);
    * ``detection_delay_s``: that of the first episode (NaN without one). Before, any alpha > 0
      after the onset counted, so a fault missed while it was active got the delay of a later
      false alarm (a power-up fault: 'delay 3.006 s', missed_detection True);
    * ``fault_episodes``, ``missed_episodes`` (never detected while active),
      ``alarm_at_onset_episodes`` (alarm raised at the sample before the onset);
    * ``missed_detection``: True when some episode was missed, None when no fault was active.
      Before, one detected episode hid every later missed one.

    ``t`` (s) and ``detected`` (bool): 1-D arrays of equal length; ``fault_active`` (bool): 1-D of
    that length, or 2-D with one such row per fault source (a sensor): each row makes its own
    episodes, never merged with another row's, and the episodes are taken in order of their first
    sample (of their row, for equal ones).  With 2-D ``fault_active``, ``detected`` may be 2-D
    too, one row per source (its own alarm: an episode of a sensor is detected by that sensor's
    alarm only, so another sensor's alarm raised meanwhile does not count for it), or 1-D (one
    alarm for every source)."""
    tv = _vec("t", t)
    rows = np.asarray(fault_active, dtype=bool)
    rows = rows[None, :] if rows.ndim == 1 else rows
    if rows.ndim != 2:
        raise ConfigError("fault_active must be 1-D, or 2-D with one row per fault source")
    alarms = np.asarray(detected, dtype=bool)
    if alarms.ndim == 2 and alarms.shape[0] != rows.shape[0]:
        raise ConfigError(f"detected has {alarms.shape[0]} rows, fault_active {rows.shape[0]}: one alarm per source")
    alarms = np.broadcast_to(alarms, rows.shape) if alarms.ndim == 1 else alarms
    episodes = []
    for j, row in enumerate(rows):
        a, d = _flags(row, alarms[j])
        _same_len(t=tv, fault_active=a, detected=d)
        episodes += [(i0, j, i1) for i0, i1 in fault_episodes(a, merge_gap)]
    delays, at_onset, missed = [], 0, 0
    for i0, j, i1 in sorted(episodes):
        a, d = rows[j], alarms[j]
        hit = np.nonzero(a[i0:i1] & d[i0:i1])[0]
        raised = i0 > 0 and bool(d[i0 - 1])
        at_onset += raised
        missed += hit.size == 0
        delays.append(float(tv[i0 + int(hit[0])] - tv[i0]) if hit.size and not raised else math.nan)
    return {"detection_delay_s": delays[0] if delays else math.nan, "detection_delays_s": delays,
            "fault_episodes": len(delays), "missed_episodes": missed, "alarm_at_onset_episodes": at_onset,
            "missed_detection": (missed > 0) if delays else None}


def _flags(fault_active, detected) -> tuple[np.ndarray, np.ndarray]:
    """``fault_active`` and ``detected`` as bool arrays, checked 1-D and of equal length."""
    a = np.asarray(fault_active, dtype=bool)
    d = np.asarray(detected, dtype=bool)
    if a.shape != d.shape or a.ndim != 1:
        raise ConfigError("fault_active and detected must be 1-D of equal length")
    return a, d


def episode_detection_delays_s(t, fault_active, detected, merge_gap: int = 0) -> list[float]:
    """Per fault episode: its detection delay (s), NaN if missed or raised at onset (detection_summary)."""
    return detection_summary(t, fault_active, detected, merge_gap)["detection_delays_s"]


def alarm_at_onset(fault_active, detected, merge_gap: int = 0) -> list[bool]:
    """Per fault episode: the alarm (``detected``) was already raised at the sample before its onset."""
    a, d = _flags(fault_active, detected)
    return [i0 > 0 and bool(d[i0 - 1]) for i0, _ in fault_episodes(a, merge_gap)]


def missed_episodes(fault_active, detected, merge_gap: int = 0) -> int:
    """The number of fault episodes never detected while their fault was active (detection_summary)."""
    a, d = _flags(fault_active, detected)
    return detection_summary(np.zeros(a.size), a, d, merge_gap)["missed_episodes"]


def detection_delay_s(t, fault_active, detected, merge_gap: int = 0) -> float:
    """The detection delay (s) of the first fault episode; NaN if no fault is active, that episode
    was missed, or its onset found the alarm already raised (detection_summary)."""
    return detection_summary(t, fault_active, detected, merge_gap)["detection_delay_s"]


def false_alarm_rate(fault_free, detected) -> float:
    """Fraction of the ``fault_free`` samples (bool mask: no fault active, estimator armed, not in
    the recovery after a fault) with ``detected`` (alpha > 0).  NaN when there is no such sample."""
    ff = np.asarray(fault_free, dtype=bool)
    d = np.asarray(detected, dtype=bool)
    if ff.shape != d.shape or ff.ndim != 1:
        raise ConfigError("fault_free and detected must be 1-D of equal length")
    n = int(np.sum(ff))
    return math.nan if n == 0 else float(np.sum(ff & d)) / n


def missed_detection(fault_active, detected, merge_gap: int = 0) -> bool | None:
    """True when some fault episode was never detected while its fault was active; None when no
    fault was active (detection_summary)."""
    a, d = _flags(fault_active, detected)
    return detection_summary(np.zeros(a.size), a, d, merge_gap)["missed_detection"]


def run_metrics(t, x, x_ref, windows=PAPER_WINDOWS_S) -> dict:
    """Tracking metrics of one run.

    ``t`` (s), ``x`` and ``x_ref`` (m): 1-D arrays of equal length.  Returns
    {"e_max_mm": [max |x_ref - x| per window], "mean_abs_error_mm": float, "rmse_mm": float}.
    """
    tv, xv, rv = _vec("t", t), _vec("x", x), _vec("x_ref", x_ref)
    _same_len(t=tv, x=xv, x_ref=rv)
    e_mm = (rv - xv) * M_TO_MM
    return {"e_max_mm": window_max_abs(tv, e_mm, windows),
            "mean_abs_error_mm": mean_abs(e_mm),
            "rmse_mm": rmse(e_mm)}


# --------------------------------------------------------------------------------------------
# results.json
# --------------------------------------------------------------------------------------------
def to_json_types(obj: Any, where: str = "results") -> Any:
    """Recursively convert to plain JSON types: numpy scalars/arrays and tuples to floats/lists,
    NaN and +-inf to None.  Dict keys must be strings."""
    if obj is None or isinstance(obj, (bool, np.bool_)):
        return None if obj is None else bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, str):
        return obj
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: key {k!r} is not a string")
            out[k] = to_json_types(v, f"{where}.{k}")
        return out
    if isinstance(obj, np.ndarray):
        return [to_json_types(v, where) for v in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [to_json_types(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise ConfigError(f"{where}: {type(obj).__name__} is not JSON-serialisable")


def paper_reference() -> dict:
    """The paper's numbers as stored under results['paper']."""
    return {
        "windows_s": [list(w) for w in PAPER_WINDOWS_S],
        "table1": {k: list(v) for k, v in PAPER_TABLE1.items()},
        "table2_eta_percent": list(PAPER_TABLE2_ETA_PERCENT),
        "noise_mean_abs_mm": dict(PAPER_NOISE_MEAN_ABS_MM),
    }


def _check_run(name: str, d: Any, n_windows: int) -> None:
    if not isinstance(d, Mapping):
        raise ConfigError(f"{name} must be a dict (from run_metrics), got {type(d).__name__}")
    for k in _REQUIRED_RUN_KEYS:
        if k not in d:
            raise ConfigError(f"{name} is missing '{k}'")
    if len(d["e_max_mm"]) != n_windows:
        raise ConfigError(f"{name}.e_max_mm has {len(d['e_max_mm'])} values for {n_windows} windows")


def build_results(scenario_name: str, sample_period_s: float, windows, no_ftc: Mapping[str, Any],
                  ftc: Mapping[str, Any], extra: Mapping[str, Any] | None = None) -> dict:
    """The results.json document of one scenario (plain JSON types, NaN -> None).

    ``no_ftc`` / ``ftc``: dicts from run_metrics plus any extra keys (``ftc`` gets
    ``fault_estimate_max_error_pa`` = None if absent).  ``extra``: additional top-level keys
    (must not collide with the schema keys).  Schema::

        {"scenario", "sample_period_s", "windows_s": [[lo, hi], ...],
         "no_ftc": {"e_max_mm", "mean_abs_error_mm", "rmse_mm", ...},
         "ftc": {..., "fault_estimate_max_error_pa"}, "eta_pos_percent": [... signed],
         "ftc_worse_windows": [indices where FTC's max error > no-FTC's],
         "paper": {"windows_s", "table1": {...}, "table2_eta_percent", "noise_mean_abs_mm"}, ...extra}
    """
    if not isinstance(scenario_name, str) or not scenario_name:
        raise ConfigError(f"scenario_name must be a non-empty string, got {scenario_name!r}")
    T = sample_period_s
    if isinstance(T, bool) or not isinstance(T, (int, float, np.integer, np.floating)) or not math.isfinite(T) or T <= 0:
        raise ConfigError(f"sample_period_s must be a finite number > 0, got {T!r}")
    ws = check_windows(windows)
    _check_run("no_ftc", no_ftc, len(ws))
    _check_run("ftc", ftc, len(ws))
    ftc_d = dict(ftc)
    ftc_d.setdefault("fault_estimate_max_error_pa", None)
    res = {
        "scenario": scenario_name,
        "sample_period_s": float(T),
        "windows_s": ws,
        "no_ftc": dict(no_ftc),
        "ftc": ftc_d,
        "eta_pos_percent": eta_pos_percent(
            [math.nan if v is None else v for v in no_ftc["e_max_mm"]],
            [math.nan if v is None else v for v in ftc["e_max_mm"]]),
        "ftc_worse_windows": worse_windows(
            [math.nan if v is None else v for v in no_ftc["e_max_mm"]],
            [math.nan if v is None else v for v in ftc["e_max_mm"]]),
        "paper": paper_reference(),
    }
    if extra:
        clash = [k for k in extra if k in res]
        if clash:
            raise ConfigError(f"extra key(s) {', '.join(map(repr, clash))} collide with the results schema")
        res.update(extra)
    return to_json_types(res)


def write_results(path: str | Path, results: Mapping[str, Any]) -> Path:
    """Write results as strict JSON (NaN -> null, indent 2), creating parent folders; returns the
    path.  Whole or not at all (a temporary file renamed): an interrupt never leaves half a file."""
    import os
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(to_json_types(results), indent=2, allow_nan=False)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return format(v, spec)


def format_table(results: Mapping[str, Any]) -> str:
    """Text analogue of the paper's Tables 1 and 2 for a results dict (from build_results).

    One row per window: our max |e| without / with FTC (mm), our eta (%), and the paper's
    three numbers beside them when the windows are the paper's (else n/a).
    """
    ws = results["windows_s"]
    ours_n = results["no_ftc"]["e_max_mm"]
    ours_f = results["ftc"]["e_max_mm"]
    eta = results["eta_pos_percent"]
    paper = results.get("paper") or paper_reference()
    same = [list(map(float, w)) for w in ws] == [list(map(float, w)) for w in paper["windows_s"]]
    pn = paper["table1"]["no_ftc_e_max_mm"] if same else [None] * len(ws)
    pf = paper["table1"]["ftc_e_max_mm"] if same else [None] * len(ws)
    pe = paper["table2_eta_percent"] if same else [None] * len(ws)
    head = (f"{'window [s]':>13} | {'no FTC [mm]':>11} {'FTC [mm]':>9} {'eta [%]':>7} | "
            f"{'paper no FTC':>12} {'paper FTC':>9} {'paper eta':>9}")
    lines = [f"scenario: {results.get('scenario', '?')}  (T = {results.get('sample_period_s', float('nan'))} s)",
             head, "-" * len(head)]
    worse = set(results.get("ftc_worse_windows") or [])
    for i, (lo, hi) in enumerate(ws):
        lines.append(f"{f'{lo:g}-{hi:g}':>13} | {_fmt(ours_n[i], '11.4f')} {_fmt(ours_f[i], '9.5f')} "
                     f"{_fmt(eta[i], '7.2f')} | {_fmt(pn[i], '12.4f')} {_fmt(pf[i], '9.5f')} {_fmt(pe[i], '9.2f')}"
                     + ("   <- FTC WORSE" if i in worse else ""))
    lines.append("-" * len(head))
    pnm = paper.get("noise_mean_abs_mm", PAPER_NOISE_MEAN_ABS_MM)
    lines.append(f"mean |e| [mm]: no FTC {_fmt(results['no_ftc']['mean_abs_error_mm'], '.5f')}, "
                 f"FTC {_fmt(results['ftc']['mean_abs_error_mm'], '.5f')}   "
                 f"(paper, for its sensor-noise case only: {_fmt(pnm['no_ftc'], '.5f')} / {_fmt(pnm['ftc'], '.4f')})")
    lines.append(f"rmse [mm]:     no FTC {_fmt(results['no_ftc']['rmse_mm'], '.5f')}, "
                 f"FTC {_fmt(results['ftc']['rmse_mm'], '.5f')}")
    fe = results["ftc"].get("fault_estimate_max_error_pa")
    fr = results["ftc"].get("fault_estimate_rms_error_pa")
    # the two are taken over different samples (docs/results.md): without saying so, "max 198.6, rms
    # 413.0" read as an error, the RMS above the max
    lines.append(f"fault estimate error [Pa]: max {_fmt(fe, '.1f')} (50 ms after each change of the fault "
                 f"left out), rms {_fmt(fr, '.1f')} (every sample from the gate's arming)")
    f = results["ftc"]
    missed = f.get("missed_detection")
    at_onset = f.get("alarm_at_onset_episodes") or 0
    lines.append(f"detection (FTC run): delay {_fmt(f.get('detection_delay_s'), '.3f')} s from onset"
                 + (f" (alpha already > 0 at the onset of {at_onset} fault episode(s))" if at_onset else "") + ", "
                 f"missed {'n/a (no fault)' if missed is None else missed}"
                 + (f" ({f['missed_episodes']} of {f['fault_episodes']} fault episodes)"
                    if missed is not None and f.get("fault_episodes") is not None else "")
                 + ", false-alarm rate "
                 f"{_fmt(None if f.get('false_alarm_rate') is None else 100 * f['false_alarm_rate'], '.3f')} % "
                 f"of fault-free samples, observer resets {_fmt(f.get('observer_resets'), 'd')}")
    lines += [f"WARNING {w}" for w in results.get("warnings") or []]
    return "\n".join(lines)
