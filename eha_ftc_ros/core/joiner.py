"""Joining per-sample inputs by their stamp (sample index k), the one mechanism every node uses.

A node acts on sample k when every input that belongs to k is there.  An input ``name`` with
offset d belongs to sample k when it is stamped k - d (the estimator corrects y_k after it
predicted with the command u_{k-1}: offsets y: 0, u: 1); for k < d it is None.  An input with
offset None is not joined: its newest value is held (realtime controller: the newest estimate).

* lockstep: samples are acted on in order, each exactly once, from k = 0; nothing is skipped.
* realtime: newest wins -- a complete sample newer than the last one acted on is acted on at
  once, older ones are dropped; with ``redo_newest`` a repeated newest sample is acted on
  again (the realtime plant re-sends sample 0 until the loop is closed).

Stamps are checked against the receiver's notion of now:
* lockstep: the newest sample accepted so far, at least the sample it waits for; a stamp more
  than ``max_ahead`` samples ahead of it is refused with StampAhead.  A second message for a
  sample already taken or buffered is refused with DuplicateSample: one reliable writer never
  delivers a sample twice, so it comes from a second publisher on the topic.
* realtime with a clock (``period_s``, ``clock``): now = (clock - c) / period_s, where c is the
  smallest (arrival time - k period_s) of the samples accepted so far -- a sample cannot arrive
  before it was made, so a genuine stamp is never more than a sample or two ahead of that.  A
  stamp more than ``jump`` samples ahead (default max(5, 5 ms)) is taken only when the next
  message on that input confirms it (newer, and not further ahead than the wall time since
  allows) and comes at least half a sample period after the jump's first message (two foreign
  messages sent back to back no longer confirm each other); until then it is refused with StampAhead.
  A confirmed jump is undone (``refuted``) when, within ``resync`` samples of wall time, a message
  continues the stream from before it: that stream is alive, so the jump was a foreign one.  So one stray sample stamped ahead
  changes nothing, and a stream that really jumps (an upstream restarted later) is taken again
  from its second message.  A stream that resumes after a pause is behind now: taken at once.
  An upstream that restarted from sample 0 (a restarted realtime plant re-sends sample 0 until
  the loop closes) is behind the samples already acted on: when nothing was accepted for
  ``resync`` samples of wall time, such a message restarts the joiner (buffers, held values
  and the arrival bound forgotten, ``on_resync(old_next_k, k)`` called).  Without it the
  receivers dropped the restarted stream as stale, no command ever came and the loop stayed
  dead for good.
* realtime without a clock: the newest sample accepted, with ``max_ahead``.
A refused message changes nothing, so a run of far-future stamps never stops the loop.
Buffers are bounded (``depth`` samples per input; the oldest is forgotten).
"""
from __future__ import annotations

import math
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple, Union


class StampAhead(ValueError):
    """A stamp too far ahead of the newest accepted sample (a bad input: the message is dropped)."""


class DuplicateSample(ValueError):
    """Lockstep: a second message for a sample already taken or buffered (a second publisher)."""


class SampleJoiner:
    """Join inputs by sample index.

    Parameters
    ----------
    inputs : mapping name -> offset (int >= 0, or None = newest value held), or a sequence of
        names (all offset 0).
    lockstep : True: in order, every sample; False: newest wins.
    max_ahead : largest accepted k - now (samples); now = the newest accepted sample
        (lockstep: max(that, the sample waited for)).
    depth : samples kept per input.
    redo_newest : realtime: a complete sample equal to the last one acted on is acted on again.
    default : value of a held (offset None) input before its first message.
    period_s, clock : realtime: sample period (s) and a monotonic clock (s): now() follows the
        clock (None: now() is the newest accepted sample).
    jump : realtime with a clock: samples ahead of now() beyond which a stamp needs confirmation
        (default max(5, 5 ms of samples)).
    resync : realtime with a clock: samples of wall time without an accepted message after which a
        message behind the samples acted on restarts the joiner (default max(50, 50 ms of samples)).
    on_resync : called as on_resync(old_next_k, k) when that happens.
    """

    def __init__(self, inputs: Union[Mapping[str, Optional[int]], Iterable[str]], *, lockstep: bool,
                 max_ahead: int = 1000, depth: int = 64, redo_newest: bool = False, default: Any = None,
                 period_s: Optional[float] = None, clock=None, jump: Optional[int] = None,
                 resync: Optional[int] = None, on_resync=None):
        self.offsets: Dict[str, Optional[int]] = dict(inputs) if isinstance(inputs, Mapping) else {n: 0 for n in inputs}
        if not self.offsets:
            raise ValueError("SampleJoiner needs at least one input")
        for n, d in self.offsets.items():
            if d is not None and (not isinstance(d, int) or d < 0):
                raise ValueError(f"offset of input {n!r} must be an int >= 0 or None, got {d!r}")
        if max_ahead < 1 or depth < 1:
            raise ValueError(f"max_ahead and depth must be >= 1, got {max_ahead}, {depth}")
        self.lockstep, self.max_ahead, self.depth, self.redo = lockstep, int(max_ahead), int(depth), redo_newest
        self.joined = [n for n, d in self.offsets.items() if d is not None]
        if not self.joined:
            raise ValueError("SampleJoiner needs at least one joined input (offset not None)")
        self.buf: Dict[str, Dict[int, Any]] = {n: {} for n in self.joined}
        # (name, offset, buffer) of every joined input: the buffers are only ever changed in place
        self._jb = [(n, self.offsets[n], self.buf[n]) for n in self.joined]
        self.held: Dict[str, Any] = {n: default for n, d in self.offsets.items() if d is None}
        self.held_k: Dict[str, int] = {n: -1 for n in self.held}
        self.next_k = 0          # lockstep: the sample waited for; realtime: last acted + 1
        self.newest = -1         # newest sample (k + offset) accepted on any joined input
        self.rejected_ahead = 0
        self.period_s, self.clock = period_s, clock
        self.timed = bool(period_s) and clock is not None and not lockstep
        self.jump = int(jump) if jump is not None else (max(5, math.ceil(0.005 / period_s)) if self.timed else 0)
        if self.timed and self.jump < 1:
            raise ValueError(f"jump must be >= 1, got {jump}")
        self.resync = int(resync) if resync is not None else (max(50, math.ceil(0.05 / period_s)) if self.timed else 0)
        if self.timed and self.resync < 1:
            raise ValueError(f"resync must be >= 1, got {resync}")
        self.on_resync, self.resyncs = on_resync, 0
        self._default = default
        self._t_acc: Optional[float] = None  # realtime with a clock: when a joined message was last accepted
        self._pre: Optional[Tuple[int, int, float, float]] = None  # the state before a confirmed jump
        self.refuted = 0
        self.single = len(self.offsets) == 1 and self.offsets[self.joined[0]] == 0
        self._c = math.inf       # realtime: min over accepted samples of (arrival - k period_s)
        self._cand: Dict[str, Tuple[int, float, float]] = {}  # realtime: an unconfirmed jump per input (k, t, t first)

    def now(self) -> int:
        """The receiver's notion of now: newest accepted sample (lockstep: at least the one waited for)."""
        if self.lockstep:
            return max(self.newest, self.next_k)
        if self.timed and self.newest >= 0:
            return self._now_at(self.clock())
        return self.newest

    def _now_at(self, t: float) -> int:
        """Realtime with a clock: now() at clock time ``t``."""
        return max(self.newest, math.floor((t - self._c) / self.period_s))

    def _check_timed(self, name: str, k: int) -> None:
        """Realtime with a clock: refuse (StampAhead) an unconfirmed jump of more than ``jump``
        samples ahead of now(); on acceptance, tighten the arrival-time bound."""
        t = self.clock()
        if self.newest >= 0:
            ref = self._now_at(t)
            if k > ref + self.jump:
                c = self._cand.get(name)
                follows = c is not None and c[0] < k <= c[0] + math.floor((t - c[1]) / self.period_s) + self.jump
                # confirmed only by a successor at least half a sample period after the jump's first
                # message: two foreign messages sent back to back (k, k + 1) confirmed each other, and a
                # pair stamped 100000 ahead froze the loop (every genuine sample stale) for 100 s
                if not (follows and t - c[2] >= 0.5 * self.period_s):
                    self._cand[name] = (k, t, c[2] if follows else t)
                    self.rejected_ahead += 1
                    raise StampAhead(f"stamp of sample {k} is {k - ref} samples ahead of now (sample {ref}); "
                                     "taken only when the next message confirms it")
            if k > ref + self.jump:  # a confirmed jump: undone if the stream it left goes on (_refuted)
                self._pre = (self.next_k, self.newest, self._c, t)
        self._cand.pop(name, None)
        self._c = min(self._c, t - k * self.period_s)
        self._t_acc = t

    def _refuted(self, k: int) -> bool:
        """Realtime with a clock, a message behind the samples acted on, less than ``resync`` samples
        of wall time after a confirmed jump: if it continues the stream from before the jump, that
        stream is alive and the jump was not one (a foreign pair of stamps ahead) -- back to it."""
        if self._pre is None:
            return False
        old_next, old_newest, old_c, t_jump = self._pre
        t = self.clock()
        if t - t_jump >= self.resync * self.period_s:
            self._pre = None
            return False
        old_ref = max(old_newest, math.floor((t - old_c) / self.period_s))
        if k < old_next - (1 if self.redo else 0) or k > old_ref + self.jump:
            return False
        for b in self.buf.values():
            for j in [j for j in b if j > old_ref + self.jump]:
                del b[j]
        self.next_k, self.newest, self._c, self._pre = old_next, old_newest, old_c, None
        self.refuted += 1
        return True

    def _restarted(self, k: int) -> bool:
        """Realtime with a clock, a message behind the samples acted on: after ``resync`` samples of
        wall time without an accepted one, the upstream restarted -- forget everything and take it."""
        if self._t_acc is None or self.clock() - self._t_acc < self.resync * self.period_s:
            return False
        if k >= self.next_k - 1:  # the sample acted on last, again (a plant re-sending sample 0 until the
            return False          # loop closes): a repeat, nothing to restart from (it warned 20 times a second)
        old = self.next_k
        for b in self.buf.values():  # in place: put() holds a reference
            b.clear()
        self.held = {n: self._default for n in self.held}
        self.held_k = {n: -1 for n in self.held}
        self.next_k, self.newest, self._c, self._cand, self._t_acc, self._pre = 0, -1, math.inf, {}, None, None
        self.resyncs += 1
        if self.on_resync is not None:
            self.on_resync(old, k)
        return True

    def put(self, name: str, stamp_k: int, value: Any) -> List[Tuple[int, Dict[str, Any]]]:
        """Accept input ``name`` stamped ``stamp_k``; return the samples to act on now, in
        order, as (k, {input: value}).  Raises StampAhead (nothing changed) for a stamp more
        than max_ahead samples ahead of now(), KeyError for an unknown input."""
        if self.single and stamp_k == self.next_k and self.lockstep:  # the common case, fast
            if stamp_k > self.newest:
                self.newest = stamp_k
            self.next_k = stamp_k + 1
            self.buf[name].pop(stamp_k, None)
            out = [(stamp_k, {name: value})]
            if self.buf[name]:
                out += self._ready()
            return out
        d = self.offsets[name]
        if self.lockstep and d is not None and stamp_k + d == self.next_k:
            # the sample waited for (the common case of several inputs): never ahead, never stale
            k, b = stamp_k + d, self.buf[name]
            if k in b:
                raise DuplicateSample(f"a second message for sample {k} (stamp of sample {stamp_k}): "
                                      "another publisher on this topic?")
            b[k] = value
            if len(b) > self.depth:
                del b[min(b)]
            if k > self.newest:
                self.newest = k
            return self._ready()
        if d is None:
            ahead = self.jump if self.timed else self.max_ahead
            ref = self.now()
            if stamp_k > ref + ahead and self.newest >= 0:
                self.rejected_ahead += 1
                raise StampAhead(f"stamp of sample {stamp_k} is more than {ahead} samples ahead "
                                 f"of the newest sample {ref}")
            if stamp_k >= self.held_k[name]:
                self.held[name], self.held_k[name] = value, stamp_k
            return []
        k = stamp_k + d
        b = self.buf[name]
        if self.timed:
            if k < self.next_k - (1 if self.redo else 0) and not (self._refuted(k) or self._restarted(k)):
                return []  # stale
            self._check_timed(name, k)
        else:
            ref = self.now()
            if (self.lockstep or self.newest >= 0) and k > ref + self.max_ahead:
                self.rejected_ahead += 1
                raise StampAhead(f"stamp of sample {stamp_k} is more than {self.max_ahead} samples ahead "
                                 f"of the newest sample {ref}")
            if self.lockstep and (k < self.next_k or k in b):
                raise DuplicateSample(f"a second message for sample {k} (stamp of sample {stamp_k}): "
                                      "another publisher on this topic?")
            if k < self.next_k - (1 if (self.redo and not self.lockstep) else 0):
                return []  # stale
        b[k] = value
        if len(b) > self.depth:
            del b[min(b)]
        if k > self.newest:
            self.newest = k
        return self._ready() if self.lockstep else self._newest(k)

    def _complete(self, k: int) -> bool:
        for _, d, b in self._jb:
            if k >= d and k not in b:
                return False
        return True

    def _take(self, k: int) -> Dict[str, Any]:
        out = {n: (None if k < d else b.pop(k)) for n, d, b in self._jb}
        if self.held:
            out.update(self.held)
        return out

    def _ready(self):
        out = []
        while self._complete(self.next_k):
            out.append((self.next_k, self._take(self.next_k)))
            self.next_k += 1
        return out

    def _newest(self, k: int):
        if not self._complete(k):
            return []
        vals = {n: (None if k < self.offsets[n] else self.buf[n][k]) for n in self.joined}
        vals.update(self.held)
        self.next_k = k + 1  # older samples are stale now; they stay buffered (bounded) for get()
        return [(k, vals)]

    def get(self, name: str, stamp_k: int, default: Any = None) -> Any:
        """A buffered value of ``name`` stamped ``stamp_k`` (realtime catch-up over skipped samples)."""
        d = self.offsets[name]
        return self.buf[name].get(stamp_k + d, default) if d is not None else self.held[name]

    def held_age(self, name: str, k: int) -> int:
        """Samples between ``k`` and the stamp of the held input ``name`` (large before the first one)."""
        hk = self.held_k[name]
        return k - hk if hk >= 0 else k + 1
