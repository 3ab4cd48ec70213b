"""Playing a bag back onto the ROS graph: :class:`Player` and ``replay BAG`` (:func:`run_publish`).

Messages are published serialized, exactly the recorded CDR bytes, on publishers of the
recorded type with the recorded QoS; ``--fast`` is lossless (see :mod:`.replay`).
"""
from __future__ import annotations

import os
import signal
import sys
import tempfile
import time

__all__ = ["LOSSLESS_DEPTH", "Player", "parse_remaps", "remap_back",
           "run_publish"]


def _qos_from_profiles(profiles):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    p = profiles[0] if profiles else {}
    rel = ReliabilityPolicy.BEST_EFFORT if str(p.get("reliability", "reliable")) == "best_effort" \
        else ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.TRANSIENT_LOCAL if str(p.get("durability", "volatile")) == "transient_local" \
        else DurabilityPolicy.VOLATILE
    depth = int(p.get("depth", 10) or 10)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(depth, 1), reliability=rel, durability=dur)


def parse_remaps(items):
    out = {}
    for item in items or []:
        old, sep, new = item.partition(":=")
        if not sep or not old.startswith("/") or not new.startswith("/"):
            raise ValueError(f"--remap {item!r}: expected /old:=/new")
        out[old] = new
    return out


#: --fast publisher history: deeper than the --ack-every window, so nothing unacknowledged is dropped
LOSSLESS_DEPTH = 1000

class Player:
    """Publishes a bag's messages on a node (see the module docstring)."""

    def __init__(self, reader, node, topics=None, remap=None, clock=False, qos_override=None, lossless=False):
        """``lossless`` (--fast): RELIABLE + KEEP_ALL publishers, so a writer that runs ahead of a
        reader never drops an unacknowledged sample from its history (the recorded depth is often
        unknown, reported as 0 by rmw, and a small KEEP_LAST would be overrun between acks)."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        self.reader = reader
        self.node = node
        all_topics = reader.topics()
        wanted = list(topics) if topics else list(all_topics)
        reader.check_topics(wanted)  # BagError if a topic is not in the bag
        if clock and "/clock" in wanted:
            wanted.remove("/clock")
        self.topics = wanted
        self.remap = dict(remap or {})
        self.pubs = {}
        for t in wanted:
            cls = reader.message_class(all_topics[t])  # BagError for an unknown type
            qos = qos_override or _qos_from_profiles(reader.qos_profiles(t))
            if lossless:
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(qos.depth, LOSSLESS_DEPTH),
                                 reliability=ReliabilityPolicy.RELIABLE, durability=qos.durability)
            self.pubs[t] = node.create_publisher(cls, self.remap.get(t, t), qos)
        self.clock_pub = None
        if clock:
            self.clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(
                depth=max(1000, LOSSLESS_DEPTH), reliability=ReliabilityPolicy.RELIABLE))
            self._clock = Clock()
        self.published = {t: 0 for t in wanted}
        #: topic -> times a wait for every reader's acknowledgement timed out (a reader fell behind:
        #: what it had not acknowledged could be overwritten in the writer's history, i.e. lost)
        self.unacked = {}
        #: times --pace-topic's consumer stayed more than --window samples behind for 30 s
        self.pace_timeouts = 0

    def publish_clock(self, ns: int) -> None:
        if self.clock_pub is not None:
            self._clock.clock.sec, self._clock.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
            self.clock_pub.publish(self._clock)

    def wait_matched(self, wait_for, spin, timeout_s: float, stop=None) -> None:
        """Until every topic of ``wait_for`` (topic -> N) has N matched subscribers; TimeoutError
        after ``timeout_s``; KeyboardInterrupt as soon as ``stop()`` says so (Ctrl-C: the SIGINT
        handler only sets a flag, and the wait used to run on to its timeout and report it)."""
        t_end = time.monotonic() + timeout_s
        while True:
            if stop is not None and stop():
                raise KeyboardInterrupt
            pubs = {**self.pubs, "/clock": self.clock_pub} if self.clock_pub is not None else self.pubs
            pending = [f"{t} ({pubs[t].get_subscription_count()}/{n})" for t, n in wait_for.items()
                       if pubs[t].get_subscription_count() < n]
            if not pending:
                return
            if time.monotonic() > t_end:
                raise TimeoutError(f"no matched subscriber within {timeout_s:g} s on: {', '.join(pending)}")
            spin(0.02)

    def play(self, start_ns=None, rate=1.0, fast=False, spin=None, stop=None, ack_every=200,
             pace=None, window=100):
        """One pass over the bag. ``pace``: callable -> newest stamp (ns) of the consumer."""
        spin = spin or (lambda _t: None)
        first = None
        wall0 = time.monotonic()
        last_log = None
        distinct = 0
        for topic, _type, log_ns, data in self.reader.messages(self.topics, start_ns):
            if stop is not None and stop():
                return False
            if first is None:
                first = log_ns
            if log_ns != last_log:
                if fast:
                    distinct += 1
                    if ack_every and distinct % ack_every == 0:
                        self._wait_acked()
                    if pace is not None:
                        t_end = time.monotonic() + 30.0
                        while log_ns - pace() > window * 1_000_000:
                            if stop is not None and stop():
                                return False
                            if time.monotonic() >= t_end:
                                self.pace_timeouts += 1
                                break
                            spin(0.001)
                else:
                    target = wall0 + (log_ns - first) / 1e9 / rate
                    while True:  # until the message's time (a long gap, a slow --rate): still stoppable
                        if stop is not None and stop():
                            return False
                        dt = target - time.monotonic()
                        if dt <= 0:
                            break
                        spin(min(dt, 0.05))
                self.publish_clock(log_ns)
                last_log = log_ns
            self.pubs[topic].publish(data)
            self.published[topic] += 1
        self._wait_acked()
        return True

    def _wait_acked(self, timeout_s: float = 5.0) -> None:
        """Wait until every reader acknowledged every publisher's samples; count the timeouts."""
        from rclpy.duration import Duration
        for topic, pub in self.pubs.items():
            try:
                ok = pub.wait_for_all_acked(Duration(seconds=timeout_s))
            except Exception:  # noqa: BLE001 -- best effort publishers: nothing to wait for
                continue
            if not ok:
                self.unacked[topic] = self.unacked.get(topic, 0) + 1

    def warnings(self) -> list:
        """One line per way the subscribers may have missed messages (empty when none)."""
        out = []
        if self.unacked:
            out.append("not every reader acknowledged within 5 s on "
                       + ", ".join(f"{t} ({n}x)" for t, n in sorted(self.unacked.items()))
                       + ": a subscriber fell behind and may have lost messages")
        if self.pace_timeouts:
            out.append(f"--pace-topic's consumer stayed more than --window samples behind for 30 s "
                       f"{self.pace_timeouts}x: replay went on without it")
        return out


def run_publish(args) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ..bag.reader import BagReader
    reader = BagReader(args.bag)
    remap = parse_remaps(args.remap)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_replay_"))
    from ..nodes import runtime
    # before rclpy.init creates the DDS participant.  --fast: a 5-ms heartbeat paces its waits for
    # acknowledgements; otherwise the nodes' profile, so the final wait is short
    runtime.apply_dds_profile(name=runtime.DDS_PROFILE_FAST_REPLAY if args.fast else runtime.DDS_PROFILE)
    stop = {"flag": False, "signal": signal.SIGINT}

    def on_signal(signum, _f):
        if not stop["flag"]:
            stop["signal"] = signum  # the exit code: 130 for SIGINT, 143 for SIGTERM
        stop["flag"] = True
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    ctx = Context()
    rclpy.init(args=args.ros_args or [], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    ex = SingleThreadedExecutor(context=ctx)
    node = rclpy.create_node("replay", context=ctx)
    ex.add_node(node)
    try:
        player = Player(reader, node, args.topics, remap, args.clock, lossless=args.fast)
        start_ns = None
        if args.start_offset:
            meta = reader.metadata or {}
            t0 = (meta.get("starting_time") or {}).get("nanoseconds_since_epoch")
            if t0 is None:
                t0 = next(iter(reader.messages(player.topics)))[2]
            start_ns = int(t0) + int(round(args.start_offset * 1e9))
            if next(iter(reader.messages(player.topics, start_ns)), None) is None:  # it published nothing, exit 0
                raise ValueError(f"--start-offset {args.start_offset:g} s is past the end of the bag "
                                 f"(no message of the replayed topics at or after it)")

        def spin(t):
            ex.spin_once(timeout_sec=t)
        newest = {"ns": -1}
        pace = None
        if args.pace_topic:
            types = reader.topics()
            pace_type = types.get(args.pace_topic)
            if pace_type is None:
                # not in the bag: assume a stamped sensor_msgs/JointState (e.g. /eha/estimate/alpha)
                pace_type = "sensor_msgs/msg/JointState"
            cls = reader.message_class(pace_type)
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            node.create_subscription(cls, args.pace_topic, lambda m: newest.__setitem__(
                "ns", max(newest["ns"], m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)),
                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
            pace = lambda: newest["ns"]  # noqa: E731
        if args.fast or args.wait_for:
            wait_for = {}
            for item in args.wait_for or []:
                t, _, n = item.rpartition(":")
                if not (n.isdigit() and t):
                    t, n = item, "1"
                wait_for[remap_back(t, remap)] = int(n)
            if not wait_for:
                wait_for = {t: 1 for t in player.topics}
            unknown = [t for t in wait_for if t not in player.pubs and not (t == "/clock" and player.clock_pub)]
            if unknown:
                raise ValueError(f"--wait-for topic(s) {unknown} are not replayed")
            player.wait_matched(wait_for, spin, args.wait_timeout, lambda: stop["flag"])
        loops = 0
        t_begin = time.monotonic()
        while True:
            done = player.play(start_ns, args.rate, args.fast, spin, lambda: stop["flag"],
                               args.ack_every, pace, args.window)
            loops += 1
            if not done or not args.loop or (args.loop_count and loops >= args.loop_count):
                break
        wall = time.monotonic() - t_begin
        total = sum(player.published.values())
        print(f"replay: published {total} messages on {len(player.pubs)} topics in {wall:.2f} s "
              f"({loops} pass{'es' if loops != 1 else ''}{', interrupted' if stop['flag'] else ''})")
        for w in player.warnings():
            print(f"replay: warning: {w}", file=sys.stderr)
        return 128 + int(stop["signal"]) if stop["flag"] else 0
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)


def remap_back(topic, remap):
    for old, new in remap.items():
        if new == topic:
            return old
    return topic
