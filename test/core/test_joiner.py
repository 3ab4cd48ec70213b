"""core.joiner.SampleJoiner: lockstep order and completeness, realtime newest-wins, offsets,
held inputs, bounded buffers and the stamp-ahead door."""
import pytest

from eha_ftc_ros.core.joiner import DuplicateSample, SampleJoiner, StampAhead


def _on_time_stream(t, T, n=100, **kw):
    """A realtime joiner on input y, clocked by t[0], fed samples 0..n-1 one period apart (each taken)."""
    j = SampleJoiner(["y"], lockstep=False, period_s=T, clock=lambda: t[0], **kw)
    for k in range(n):
        t[0] += T
        assert j.put("y", k, k) == [(k, {"y": k})]
    return j


def test_lockstep_acts_in_order_when_every_input_is_there():
    j = SampleJoiner(["y", "est"], lockstep=True)
    assert j.put("y", 1, "y1") == []            # sample 1 before sample 0: buffered
    assert j.put("est", 1, "e1") == []          # 1 is complete, but 0 is waited for
    assert j.put("y", 0, "y0") == []
    assert j.put("est", 0, "e0") == [(0, {"y": "y0", "est": "e0"}), (1, {"y": "y1", "est": "e1"})]
    assert j.next_k == 2
    with pytest.raises(DuplicateSample):        # sample 1 was acted on: a second publisher
        j.put("y", 1, "again")
    with pytest.raises(DuplicateSample):
        j.put("est", 0, "late")
    assert j.next_k == 2 and j.put("est", 2, "e2") == [] and j.put("y", 2, "y2") == [(2, {"y": "y2", "est": "e2"})]


def test_lockstep_second_message_for_a_buffered_sample_is_refused_and_the_first_kept():
    """A stray publisher that got in first is not silently overridden, nor silently obeyed
    later: its rival is refused with a reason (the node reports it)."""
    j = SampleJoiner(["y", "est"], lockstep=True)
    assert j.put("y", 0, "first") == []
    with pytest.raises(DuplicateSample, match="sample 0"):
        j.put("y", 0, "second")
    assert j.put("est", 0, "e0") == [(0, {"y": "first", "est": "e0"})]


def test_offset_input_belongs_to_the_next_sample():
    """Estimator: y_k joins with u_{k-1}; sample 0 has no command (None)."""
    j = SampleJoiner({"y": 0, "u": 1}, lockstep=True)
    assert j.put("y", 0, 10.0) == [(0, {"y": 10.0, "u": None})]
    assert j.put("y", 1, 11.0) == []
    assert j.put("u", 0, -3.0) == [(1, {"y": 11.0, "u": -3.0})]


def test_realtime_newest_wins_and_old_samples_are_dropped():
    j = SampleJoiner({"y": 0, "u": 1}, lockstep=False)
    assert j.put("y", 0, "y0") == [(0, {"y": "y0", "u": None})]
    assert j.put("u", 0, "u0") == []                                # sample 1 waits for y1
    assert j.put("y", 2, "y2") == []
    assert j.put("u", 1, "u1") == [(2, {"y": "y2", "u": "u1"})]   # y1 never came: sample 1 skipped
    assert j.put("y", 1, "y1") == []                                # stale now
    assert j.get("u", 0) == "u0"                                     # still there for a catch-up


def test_realtime_redo_of_a_resent_newest_sample():
    j = SampleJoiner(["raw"], lockstep=False, redo_newest=True)
    assert j.put("raw", 0, "a") == [(0, {"raw": "a"})]
    assert j.put("raw", 0, "a") == [(0, {"raw": "a"})]     # the plant re-sends sample 0 until the loop closes
    assert j.put("raw", 3, "b") == [(3, {"raw": "b"})]
    assert j.put("raw", 2, "c") == []


def test_held_input_is_the_newest_value_not_joined():
    j = SampleJoiner({"y": 0, "est": None}, lockstep=False, default="none")
    assert j.put("y", 0, 1) == [(0, {"y": 1, "est": "none"})]
    assert j.put("est", 0, "e0") == []
    assert j.put("est", 5, "e5") == []
    assert j.put("est", 3, "e3") == []          # older than the held one: ignored
    assert j.put("y", 6, 2) == [(6, {"y": 2, "est": "e5"})]
    assert j.held_age("est", 6) == 1


def test_far_future_stamps_are_refused_and_never_move_newest():
    j = SampleJoiner(["y"], lockstep=False, max_ahead=100)
    assert j.put("y", 10, "ok") == [(10, {"y": "ok"})]
    for _ in range(200):  # a run of them
        with pytest.raises(StampAhead):
            j.put("y", 2_000_000_000_000, "bogus")
    assert j.newest == 10 and j.rejected_ahead == 200
    assert j.put("y", 11, "next") == [(11, {"y": "next"})]   # the loop goes on


def test_lockstep_far_future_refused_relative_to_the_sample_waited_for():
    j = SampleJoiner(["y"], lockstep=True, max_ahead=1000)
    with pytest.raises(StampAhead):
        j.put("y", 1001, "bogus")
    assert j.put("y", 1000, "buffered") == []
    assert j.put("y", 0, "y0") == [(0, {"y": "y0"})]


def test_buffers_are_bounded():
    j = SampleJoiner(["y", "est"], lockstep=True, depth=8)
    for k in range(1, 50):
        j.put("y", k, k)  # est never comes, 0 never comes
    assert len(j.buf["y"]) == 8 and min(j.buf["y"]) == 42


def test_bad_construction():
    with pytest.raises(ValueError, match="offset"):
        SampleJoiner({"y": -1}, lockstep=True)
    with pytest.raises(ValueError, match="joined"):
        SampleJoiner({"y": None}, lockstep=True)
    with pytest.raises(ValueError):
        SampleJoiner([], lockstep=True)


def test_realtime_now_advances_with_the_wall_clock():
    """A stream that resumes after a pause (stamps far ahead of the last one) is taken again
    once the receiver's own clock says that much time has passed."""
    t = [0.0]
    j = SampleJoiner(["y"], lockstep=False, max_ahead=50, period_s=1e-3, clock=lambda: t[0])
    assert j.put("y", 100, "a") == [(100, {"y": "a"})]
    with pytest.raises(StampAhead):
        j.put("y", 5100, "b")        # 5 s ahead, but no time has passed: refused
    t[0] = 5.0
    assert j.put("y", 5100, "b") == [(5100, {"y": "b"})]
    with pytest.raises(StampAhead):
        j.put("y", 10 ** 12, "bogus")


def test_realtime_one_stray_sample_far_ahead_changes_nothing():
    """Issue: one valid-looking sample stamped 900 samples ahead made a realtime receiver drop
    every genuine sample as stale until the stamps caught up (the plant's watchdog stopped the
    pump).  Now it is refused, and so is every later one of its kind that nothing confirms."""
    t = [10.0]
    T = 1e-3
    j = _on_time_stream(t, T)
    k = 99
    for stray in (99 + 900, 99 + 9, 10 ** 9):
        with pytest.raises(StampAhead, match="ahead"):
            j.put("y", stray, "stray")
        t[0] += T
        k += 1
        assert j.put("y", k, k) == [(k, {"y": k})]     # the genuine stream goes on, not stale
    assert j.rejected_ahead == 3 and j.newest == k


def test_realtime_genuine_jump_is_taken_from_its_second_message():
    """An upstream restarted later (or a receiver whose first samples came late) jumps ahead
    for real: the next message confirms the jump and the stream is taken again."""
    t = [0.0]
    T = 1e-3
    j = SampleJoiner(["y"], lockstep=False, period_s=T, clock=lambda: t[0])
    t[0] = 0.050                      # sample 0 arrived 50 ms late (start-up under load) ...
    assert j.put("y", 0, 0) == [(0, {"y": 0})]
    t[0] = 0.0601                     # ... the next ones are on time: sample 60 is 50 ahead of now
    with pytest.raises(StampAhead):
        j.put("y", 60, 60)
    t[0] = 0.0611
    assert j.put("y", 61, 61) == [(61, {"y": 61})]   # confirmed
    t[0] = 0.0621
    assert j.put("y", 62, 62) == [(62, {"y": 62})]   # and the arrival bound is now tight
    assert j.now() == 62
    with pytest.raises(StampAhead):                   # so a stray 10 ahead is refused at once
        j.put("y", 72, "stray")


def test_realtime_jump_confirmation_needs_a_consistent_successor():
    """Two stray stamps far apart in the future do not confirm each other, nor does an older one."""
    t = [1.0]
    T = 1e-3
    j = SampleJoiner(["y"], lockstep=False, period_s=T, clock=lambda: t[0])
    assert j.put("y", 10, 10) == [(10, {"y": 10})]
    with pytest.raises(StampAhead):
        j.put("y", 1000, "a")
    t[0] += T
    with pytest.raises(StampAhead):
        j.put("y", 5000, "b")        # not within one sample (+ jump) of 1000
    t[0] += T
    with pytest.raises(StampAhead):
        j.put("y", 4000, "c")        # older than the candidate 5000
    assert j.newest == 10


def test_realtime_held_input_far_ahead_is_refused():
    t = [1.0]
    j = SampleJoiner({"y": 0, "est": None}, lockstep=False, period_s=1e-3, clock=lambda: t[0])
    assert j.put("y", 5, 5) == [(5, {"y": 5, "est": None})]
    with pytest.raises(StampAhead):
        j.put("est", 500, "stray")
    assert j.put("est", 5, "e5") == [] and j.held["est"] == "e5"


def test_realtime_upstream_restarted_from_sample_0_is_followed_after_a_silence():
    """A restarted realtime plant starts again at sample 0 (re-sent until the loop closes): behind
    every sample acted on, so it was dropped as stale for ever and the loop stayed dead.  After
    ``resync`` samples of wall time with nothing accepted it restarts the joiner; before that a
    message behind is still stale."""
    t = [1.0]
    T = 1e-3
    seen = []
    j = SampleJoiner({"y": 0, "est": None}, lockstep=False, redo_newest=True, period_s=T, clock=lambda: t[0],
                     default="none", on_resync=lambda old, k: seen.append((old, k)))
    assert j.resync == 50
    for k in range(300):
        t[0] += T
        j.put("est", k, f"e{k}")
        assert j.put("y", k, k) == [(k, {"y": k, "est": f"e{k}"})]
    t[0] += 0.010
    assert j.put("y", 5, "old") == []            # behind, 10 ms after the last one: stale
    assert j.put("y", 0, "restart") == [] and j.resyncs == 0
    t[0] += 0.045                                # 55 ms without an accepted message
    assert j.put("y", 0, "restart") == [(0, {"y": "restart", "est": "none"})]   # held values forgotten
    assert j.resyncs == 1 and seen == [(300, 0)]
    assert j.put("est", 0, "new") == [] and j.held["est"] == "new"
    t[0] += T
    assert j.put("y", 1, 1) == [(1, {"y": 1, "est": "new"})]
    t[0] += T
    assert j.put("y", 0, "late") == []           # the new stream is live: stale again
    assert j.resyncs == 1


def test_the_held_sample_0_of_a_plant_waiting_for_its_first_command_is_no_restart():
    """A realtime plant re-sends sample 0 at every tick until the first command arrives: a node that
    acted on sample 0 (the estimator, which redoes no sample) saw each re-send after 50 ms as an
    upstream restart, and warned 'inputs restarted: sample 0 after sample 0' 20 times a second."""
    t = [1.0]
    T = 1e-3
    seen = []
    j = SampleJoiner({"y": 0, "u": 1}, lockstep=False, period_s=T, clock=lambda: t[0], default=None,
                     on_resync=lambda old, k: seen.append((old, k)))
    assert j.put("y", 0, "y0") == [(0, {"y": "y0", "u": None})]
    for _ in range(3000):                        # 3 s of re-sends of sample 0, no command
        t[0] += T
        assert j.put("y", 0, "y0") == []
    assert j.resyncs == 0 and seen == []
    j.put("u", 0, "u0")                          # the loop closes: sample 1 with the command of sample 0
    t[0] += T
    assert j.put("y", 1, "y1") == [(1, {"y": "y1", "u": "u0"})]
    t[0] += 0.2                                  # a real restart (behind the sample acted on) is still one
    assert j.put("y", 0, "again") == [(0, {"y": "again", "u": None})] and seen == [(2, 0)]


def test_resync_is_realtime_with_a_clock_only():
    j = SampleJoiner(["y"], lockstep=True)
    assert j.resync == 0
    with pytest.raises(ValueError):
        SampleJoiner(["y"], lockstep=False, period_s=1e-3, clock=lambda: 0.0, resync=0)


def test_realtime_two_foreign_messages_back_to_back_do_not_confirm_a_jump():
    """Two well-formed foreign samples stamped 100000 ahead, sent back to back, confirmed each
    other: every genuine sample was then stale, and the loop stood still for 100000 samples.
    A confirmation must come half a sample period after the jump's first message."""
    t = [1.0]
    T = 1e-3
    j = _on_time_stream(t, T, redo_newest=True)
    t[0] += 1e-5
    for stray in (100_100, 100_101, 100_102):       # back to back (10 us apart)
        with pytest.raises(StampAhead):
            j.put("y", stray, "stray")
        t[0] += 1e-5
    t[0] += T
    assert j.put("y", 100, 100) == [(100, {"y": 100})]   # the genuine stream goes on
    assert j.rejected_ahead == 3 and j.newest == 100


def test_realtime_a_false_jump_that_got_through_is_undone_by_the_stream_it_left():
    """A foreign jump spaced like a real one (a pair 1 ms apart with no genuine sample between)
    is taken; the genuine stream that goes on behind it shows the jump was not one: its next
    sample undoes it (refuted) and is taken.  A real jump leaves no stream behind and stays."""
    t = [1.0]
    T = 1e-3
    j = _on_time_stream(t, T, redo_newest=True)
    with pytest.raises(StampAhead):
        j.put("y", 100_100, "a")
    t[0] += T
    assert j.put("y", 100_101, "b") == [(100_101, {"y": "b"})]
    t[0] += T
    assert j.put("y", 100, 100) == [(100, {"y": 100})] and j.refuted == 1 and j.newest == 100
    for k in range(101, 160):
        t[0] += T
        assert j.put("y", k, k) == [(k, {"y": k})]
    assert j.refuted == 1 and j.resyncs == 0
    # a real jump (the upstream's first samples were late): nothing behind it, it stays
    with pytest.raises(StampAhead):
        j.put("y", 300, 300)
    for k in range(301, 320):
        t[0] += T
        assert j.put("y", k, k) == [(k, {"y": k})]
    assert j.refuted == 1 and j.newest == 319
