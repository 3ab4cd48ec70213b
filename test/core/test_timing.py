"""core.timing.RateMonitor: a wall-clock loop that falls below its rate is seen within a window."""
import math

import pytest

from eha_ftc_ros.core.timing import RateMonitor


def _feed(m, rate_hz, seconds, t0=0.0):
    """Ticks at ``rate_hz`` for ``seconds`` from ``t0``: the transitions tick() reported, and the end time."""
    changes, n = [], int(round(seconds * rate_hz))
    for i in range(n):
        t = t0 + i / rate_hz
        if m.tick(t):
            changes.append((round(t, 6), m.behind))
    return changes, t0 + n / rate_hz


def test_a_loop_on_rate_is_never_behind():
    m = RateMonitor(1000.0)
    changes, _ = _feed(m, 1000.0, 5.0)
    assert changes == [] and not m.behind
    assert m.achieved_hz == pytest.approx(1000.0, rel=1e-9) and m.missed == 0


def test_a_slow_loop_is_behind_after_one_window_and_back_when_it_recovers():
    # what the reviewer measured: 759 ticks/s for rate_hz 1000 beside a recorder process
    m = RateMonitor(1000.0)
    assert math.isnan(m.achieved_hz)
    changes, t = _feed(m, 759.0, 3.0)
    assert changes[0][1] is True and 1.0 <= changes[0][0] <= 1.002 and len(changes) == 1
    assert m.behind and m.achieved_hz == pytest.approx(759.0, rel=1e-3)
    assert m.missed == pytest.approx(3.0 * (1000 - 759), abs=3)   # 723 ticks the wall clock called for
    changes, _ = _feed(m, 1000.0, 2.5, t0=t)
    assert [b for _, b in changes] == [False] and not m.behind


def test_within_the_tolerance_is_on_rate():
    m = RateMonitor(1000.0, tolerance=0.01)
    assert _feed(m, 991.0, 3.0)[0] == []
    m = RateMonitor(1000.0, tolerance=0.01)
    assert [b for _, b in _feed(m, 989.0, 3.0)[0]] == [True]


@pytest.mark.parametrize("args", [(0.0,), (1000.0, 0.0), (1000.0, 1.0, 1.0), (math.nan,)])
def test_bad_arguments_are_refused(args):
    with pytest.raises(ValueError, match="RateMonitor needs"):
        RateMonitor(*args)
