"""Progress of a long job: done/total, rate and ETA -- a live bar on a TTY, a line every
``period_s`` otherwise (a log file, a pipe).  run_scenario, analyze and campaign show it.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """Prints the progress of one job (``label``, ``total`` units) to ``stream``.

    ``rate_digits``: decimals of the rate (0 for steps/s; a campaign's runs/s needs 2).
    ``last_line``: close() also prints the final count when the last line printed is older (a
    campaign into a log: its last line would otherwise show where it stood up to ``period_s`` ago).
    update()'s ``note`` ("3 failed") is kept and appended to every line from then on."""

    def __init__(self, label: str, total: int, stream=None, period_s: float = 5.0, clock=time.monotonic,
                 unit: str = "samples", rate_unit: str = "steps/s", rate_digits: int = 0,
                 last_line: bool = False):
        self.label, self.total, self.stream = label, int(total), stream or sys.stdout
        self.unit, self.rate_unit, self.rate_digits, self.last_line = unit, rate_unit, rate_digits, last_line
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period_s, self.clock = period_s, clock
        self.t_first = None
        self.k_first = 0
        self.t_print = -1e9
        self.k_print = None
        self.done = 0
        self.note = ""

    def line(self, k: int, now: float) -> str:
        """'label  k/total  pct  steps/s  ETA' for sample k at time now (rates from the first update)."""
        rate = (k - self.k_first) / (now - self.t_first) if self.t_first is not None and now > self.t_first else 0.0
        eta = (self.total - k) / rate if rate > 0 else float("nan")
        pct = 100.0 * k / self.total if self.total else 100.0
        eta_s = f"ETA {eta:5.1f} s" if eta == eta else "ETA   ?"
        return (f"{self.label}: {k:>7}/{self.total} {self.unit} {pct:5.1f} % {rate:6.{self.rate_digits}f} "
                f"{self.rate_unit} {eta_s}" + (f", {self.note}" if self.note else ""))

    def _write(self, text: str) -> None:
        """Write and flush; a closed reader (``... | head``) ends the progress output, not the job."""
        if self.stream is None:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (BrokenPipeError, ValueError):  # ValueError: the stream was closed
            self.stream = None

    def update(self, k: int, note: str | None = None) -> None:
        now = self.clock()
        if self.t_first is None:
            self.t_first, self.k_first = now, k
        self.done = k
        if note is not None:
            self.note = note
        if self.tty:
            bar_w = 24
            fill = int(bar_w * k / self.total) if self.total else bar_w
            self._write("\r[" + "#" * fill + "." * (bar_w - fill) + "] " + self.line(k, now))
        elif now - self.t_print >= self.period_s:
            self.t_print, self.k_print = now, k
            self._write(self.line(k, now) + "\n")

    def close(self) -> None:
        if self.tty:
            self._write("\n")
        elif self.last_line and self.t_first is not None and self.k_print != self.done:
            self.k_print = self.done
            self._write(self.line(self.done, self.clock()) + "\n")
