"""Liveness of an input stream, counted in samples (the plant's command watchdog, the
controller's "estimator silent", the estimator's input watch)."""
from __future__ import annotations


class Watchdog:
    """Trips when more than ``limit_samples`` ticks passed without a ``feed``.

    ``tick()`` once per sample of the watching node: returns True when the state changed
    (tripped or recovered), so the node logs and reports only transitions; ``feed()`` when a
    fresh input arrived (the next tick then recovers).  ``limit_samples`` may be changed at
    any time (a dynamic parameter); it takes effect at the next tick.
    """

    def __init__(self, limit_samples: int):
        self.limit_samples = self._check(limit_samples)
        self.since = 0
        self.tripped = False
        self.trips = 0

    @staticmethod
    def _check(n) -> int:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"watchdog limit_samples must be an int >= 1, got {n!r}")
        return n

    def set_limit(self, limit_samples: int) -> None:
        self.limit_samples = self._check(limit_samples)

    def feed(self) -> None:
        self.since = 0

    def tick(self) -> bool:
        self.since += 1
        return self._update(self.since > self.limit_samples)

    def check_age(self, age_samples: int) -> bool:
        """Set the state from an input's age in samples (instead of tick/feed); True on a change."""
        self.since = int(age_samples)
        return self._update(self.since > self.limit_samples)

    def _update(self, stale: bool) -> bool:
        changed = stale != self.tripped
        if changed and stale:
            self.trips += 1
        self.tripped = stale
        return changed
