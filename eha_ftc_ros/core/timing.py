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


class RateMonitor:
    """Whether a wall-clock loop keeps its rate (the realtime plant's timer at rate_hz).  A timer
    callback that runs late makes the timer skip periods, not catch up, so each missed tick slows
    the simulated time against the wall clock: at 759 ticks/s for 1000 Hz the plant ran 24 %
    slow, and nothing said so.

    ``tick(now_s)`` once per tick, with a monotonic time in s: over each window of ``window_s``
    the rate is measured; True when the state changed (behind: below ``1 - tolerance`` of the
    rate; or back on rate), so the caller logs and reports only transitions.  ``achieved_hz``:
    the rate of the last complete window (NaN before one); ``missed``: ticks the wall clock
    called for and the loop did not take, since its first tick."""

    def __init__(self, rate_hz: float, window_s: float = 1.0, tolerance: float = 0.01):
        if not (rate_hz > 0 and window_s > 0 and 0 <= tolerance < 1):
            raise ValueError(f"RateMonitor needs rate_hz > 0, window_s > 0, 0 <= tolerance < 1; got "
                             f"{rate_hz!r}, {window_s!r}, {tolerance!r}")
        self.rate_hz, self.window_s, self.tolerance = float(rate_hz), float(window_s), float(tolerance)
        self.t0 = self.t_win = None
        self.ticks = self.n_win = 0
        self.achieved_hz = float("nan")
        self.behind = False

    @property
    def missed(self) -> int:
        if self.t0 is None:
            return 0
        return max(0, int(round((self.t_last - self.t0) * self.rate_hz)) + 1 - self.ticks)

    def tick(self, now_s: float) -> bool:
        if self.t0 is None:
            self.t0 = self.t_win = now_s
        self.t_last = now_s
        self.ticks += 1
        self.n_win += 1
        span = now_s - self.t_win
        if span < self.window_s:
            return False
        self.achieved_hz = (self.n_win - 1) / span  # the ticks after the window's first, over its span
        self.t_win, self.n_win = now_s, 1
        behind = self.achieved_hz < (1.0 - self.tolerance) * self.rate_hz
        changed = behind != self.behind
        self.behind = behind
        return changed
