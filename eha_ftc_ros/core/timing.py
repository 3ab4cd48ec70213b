"""Timing of a realtime loop from the plant's per-tick log (no ROS): how often the command for
sample k was there before the tick that produced k+1, and the sample -> command latency.

The plant logs, per tick: ``k``, ``t_pub_ns`` (when it published sample k, perf_counter ns),
``t_cmd_ns`` (when the command stamped k arrived, 0 = never) and ``fresh`` (the command applied
over [t_k, t_k+1) was the one for k).  Start-up (before the first on-time command, and
``skip_s`` after it) is excluded: discovery and imports are not the loop.
"""
from __future__ import annotations

import numpy as np


def realtime_timing(log, rate_hz: float, skip_s: float = 1.0, window_ns=None) -> dict:
    """Figures of a realtime plant log (a mapping with the arrays above).

    ``window_ns``: (t0, t1) in perf_counter ns to restrict the ticks to, or None = all.
    Keys: ticks, on_time (fraction), cmd_missing (fraction), lat_p50_us, lat_p99_us,
    lat_max_us, period_std_us; NaN where there is nothing to measure."""
    fresh = np.asarray(log["fresh"], dtype=bool)
    t_pub = np.asarray(log["t_pub_ns"], dtype=np.int64)
    t_cmd = np.asarray(log["t_cmd_ns"], dtype=np.int64)
    sel = np.ones(len(fresh), dtype=bool)
    if window_ns is not None:
        sel &= (t_pub >= window_ns[0]) & (t_pub <= window_ns[1])
    first = int(np.argmax(fresh)) if fresh.any() else len(fresh)
    sel[: first + int(round(skip_s * rate_hz))] = False
    n = int(sel.sum())
    got = sel & (t_cmd > 0)
    lat = (t_cmd[got] - t_pub[got]) / 1e3
    period = np.diff(t_pub[sel]) / 1e3
    nan = float("nan")
    return {"ticks": n,
            "on_time": float(fresh[sel].mean()) if n else nan,
            "cmd_missing": float(np.mean(t_cmd[sel] == 0)) if n else nan,
            "lat_p50_us": float(np.percentile(lat, 50)) if len(lat) else nan,
            "lat_p99_us": float(np.percentile(lat, 99)) if len(lat) else nan,
            "lat_max_us": float(lat.max()) if len(lat) else nan,
            "period_std_us": float(period.std()) if len(period) else nan}


def format_timing(t: dict) -> str:
    """One line: on-time fraction, latency p50 / p99 / max."""
    return (f"{t['ticks']} ticks, command before the next sample {100 * t['on_time']:.2f} %, "
            f"sample -> command p50 {t['lat_p50_us']:.0f} us, p99 {t['lat_p99_us']:.0f} us, "
            f"max {t['lat_max_us']:.0f} us")
