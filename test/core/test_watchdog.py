"""core.watchdog.Watchdog: trips after limit samples without input, reports transitions only."""
import pytest

from eha_ftc_ros.core.watchdog import Watchdog


def test_trips_after_limit_and_recovers_on_feed():
    w = Watchdog(3)
    changes = [w.tick() for _ in range(3)]
    assert changes == [False, False, False] and not w.tripped
    assert w.tick() is True and w.tripped and w.since == 4       # the 4th sample without input
    assert w.tick() is False and w.tripped                       # no repeated report
    w.feed()
    assert w.tick() is True and not w.tripped                    # recovered: since = 1 <= 3
    assert w.trips == 1


def test_limit_change_takes_effect_at_the_next_tick():
    w = Watchdog(100)
    for _ in range(10):
        w.tick()
    w.set_limit(5)
    assert w.tick() is True and w.tripped


def test_check_age():
    w = Watchdog(20)
    assert w.check_age(21) is True and w.tripped
    assert w.check_age(1) is True and not w.tripped


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "5"])
def test_bad_limit(bad):
    with pytest.raises(ValueError):
        Watchdog(bad)
