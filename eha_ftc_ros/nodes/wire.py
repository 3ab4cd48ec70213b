"""Messages in and out of the EHA nodes: QoS per mode, sample stamps, the hot topics as
serialized CDR (interfaces.cdr) with validating subscriptions, and on-demand publishers.

Stamps carry the sample index: header.stamp = t_k = k T exactly (integer nanoseconds), and
every node recomputes t_k = k * T from k, so the graph uses the very floats of the offline loop.
"""
from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.faults import SENSOR_NAMES, SENSOR_RANGES, full_scale, in_range
from ..core.params import PUMP_COMMAND_LIMIT_RAD_S
from ..interfaces import cdr
from ..interfaces.topics import FRAME_ID
from .guard import BadInput, joint_values

DEPTH = 1000
#: a received stamp may differ from t_k = k T by this much (float-built stamps, e.g. Time(seconds=k*T))
GRID_TOL_NS = 1000
#: lockstep data topics: a writer keeps a whole run (30 s at 1 kHz), so a recorder that lags the composed
#: graph by many seconds still loses nothing (KEEP_LAST drops unread samples beyond the depth)
LOCKSTEP_DEPTH = 30_000
#: on-demand publishers re-check their subscriber count every this many samples
ON_DEMAND_REFRESH = 100

#: lockstep data topics: reliable, keep last LOCKSTEP_DEPTH (a reader may lag a whole run), transient local (a
#: late-matched subscriber of the pipeline still receives the sample it waits for, so start order does not matter)
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: realtime data topics: only the newest sample matters (no backlog of stale samples)
RT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
DIAG_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


#: realtime streams the estimator must see complete (/eha/sensors/raw/all -> fault_injector -> /eha/sensors/all,
#: /eha/pump/applied): the writer keeps
#: 100 samples, so a slow reader with a deep queue (the estimator) misses none, while a KEEP_LAST 1 reader
#: (controller) still takes only the newest.  Without it a loaded estimator skipped samples and was fed
#: the wrong reading or command for them: false alarms (issue 9 item 7).
RT_STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)


#: realtime: the plant's command reader keeps 10, so a burst of other messages on the topic (a
#: foreign publisher's junk) cannot push out the controller's command before the plant takes it
#: (with 1 a flood tripped the watchdog); stale commands are dropped by stamp, not by the queue
RT_COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)


def command_qos(mode: str) -> QoSProfile:
    """QoS of the plant's command subscription."""
    return QOS if mode == "lockstep" else RT_COMMAND_QOS


def data_qos(mode: str) -> QoSProfile:
    return QOS if mode == "lockstep" else RT_QOS


def stream_qos(mode: str) -> QoSProfile:
    """QoS of a stream that must reach the estimator complete (lockstep: the data QoS)."""
    return QOS if mode == "lockstep" else RT_STREAM_QOS


class Stamper:
    """k <-> header.stamp with t_k = k T in integer nanoseconds."""

    def __init__(self, period_s: float):
        self.T = float(period_s)
        self.T_ns = int(round(self.T * 1e9))
        self.half = self.T_ns // 2

    def set(self, header, k: int) -> None:
        self.set_time(header.stamp, k)

    def set_time(self, time_msg, k: int) -> None:
        time_msg.sec, time_msg.nanosec = divmod(k * self.T_ns, 1_000_000_000)

    def k_of(self, stamp) -> int:
        return self.k_of_ns(stamp.sec * 1_000_000_000 + stamp.nanosec)

    def k_of_ns(self, ns: int) -> int:
        return (ns + self.half) // self.T_ns

    def k_checked(self, ns: int) -> int:
        """k of a received stamp; BadInput unless it is t_k = k T (within GRID_TOL_NS) with k >= 0."""
        if ns < 0:
            raise BadInput(f"negative sample stamp {ns / 1e9:.9f} s")
        k = self.k_of_ns(ns)
        off = ns - k * self.T_ns
        if abs(off) > GRID_TOL_NS:
            raise BadInput(f"stamp {ns / 1e9:.9f} s is off the sample grid by {off / 1e3:+.1f} us "
                           f"(samples are stamped k x {self.T:g} s)")
        return k


def realtime_clock(node, on_restart=None) -> dict:
    """SampleJoiner keywords that make a realtime node's notion of now advance with its wall clock,
    and report (WARN) an upstream that restarted from an earlier sample (the joiner takes it again);
    ``on_restart()`` then restarts the node's own state (observer, control law) with it, before the
    restarted stream's first sample is acted on."""
    import time
    if node.p["mode"] == "lockstep":
        return {}

    def on_resync(old_k, k):
        node.get_logger().warning(f"inputs restarted: sample {k} after sample {old_k - 1} and a silence (an "
                                  "upstream node restarted, or a foreign publisher's stamps ran ahead); "
                                  "following the stream that goes on")
        if on_restart is not None:
            on_restart()
    return {"period_s": node.setup.plant_cfg.sample_period_s, "clock": time.monotonic, "on_resync": on_resync}


def type_name(msg_type) -> str:
    """'pkg/msg/Type' of a message class."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def senders(node):
    """``create_publisher`` for a node: plain rclpy publishers, or, on a node hosted with a
    LocalBus (``node.bus``), bus.Sender objects that also deliver in-process.  Same call:
    ``P(MsgType, topic, qos)``; publish serialized bytes (or, without a bus, messages)."""
    bus = getattr(node, "bus", None)
    if bus is None:
        return node.create_publisher
    from .bus import Sender

    def create(msg_type, topic, qos):
        pub = node.create_publisher(msg_type, topic, qos)
        return bus.add_sender(Sender(bus, pub, topic, type_name(msg_type), node.get_namespace(), node.get_name()))
    return create


def periodic_diag(node, publish, *args) -> None:
    """A node's periodic /diagnostics: at once, or, for a realtime node on a LocalBus, after the
    messages in flight (bus.defer), so the status never delays a sample on its way round the loop."""
    bus = getattr(node, "bus", None)
    if bus is None or node.lockstep:
        publish(*args)
    else:
        bus.defer(lambda: publish(*args))


def _subscribe(node, msg_type, topic, callback, qos):
    """A raw subscription; on a node with a LocalBus, served in-process when the topic has a
    hosted publisher (bus.LocalSubscription), else by DDS."""
    bus = getattr(node, "bus", None)
    if bus is None:
        return node.create_subscription(msg_type, topic, callback, qos, raw=True)
    return bus.subscription(node.resolve_topic_name(topic), callback,
                            lambda: node.create_subscription(msg_type, topic, callback, qos, raw=True))


def _check_frame(header):
    if header.frame_id != FRAME_ID:
        raise BadInput(f"frame_id {header.frame_id!r} (expected {FRAME_ID!r})")


class Vec3Out:
    """Publishes samples (k, x, y, z) on a Vector3Stamped topic as serialized bytes."""

    def __init__(self, pub, st: Stamper):
        self.pub, self.T_ns = pub, st.T_ns

    def publish(self, k: int, v) -> None:
        self.pub.publish(cdr.VEC3.encode(k * self.T_ns, v[0], v[1], v[2]))


def vec3_subscription(node, guard, st: Stamper, topic: str, cb, qos):
    """Raw subscription to a Vector3Stamped topic; ``cb(k, (x, y, z))`` with validated, finite values."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message
    decode = cdr.VEC3.decode

    def on_bytes(b):
        r = decode(b)
        if r is None:  # another layout (frame_id, endianness): the general path
            m = deserialize_message(b, Vector3Stamped)
            _check_frame(m.header)
            r = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.vector.x, m.vector.y, m.vector.z)
        ns, x, y, z = r
        k = st.k_checked(ns)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise BadInput(f"non-finite reading ({x!r}, {y!r}, {z!r})")
        cb(k, (x, y, z))
    return _subscribe(node, Vector3Stamped, topic, guard.wrap(topic, on_bytes), qos)


class PumpOut:
    """Publishes pump commands (k, u) on a JointState topic as serialized bytes."""

    def __init__(self, pub, st: Stamper):
        self.pub, self.T_ns = pub, st.T_ns
        self.topic_name = pub.topic_name

    def publish(self, k: int, u: float) -> None:
        self.pub.publish(cdr.encode_pump(k * self.T_ns, u))


def pump_subscription(node, guard, st: Stamper, topic: str, cb, qos):
    """Raw subscription to a pump JointState topic; ``cb(k, u)`` with name == ["pump"] and one finite velocity."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    decode = cdr.decode_pump

    def on_bytes(b):
        r = decode(b)
        if r is None:  # another layout (frame_id, more joints, ...): the general path with full validation
            m = deserialize_message(b, JointState)
            _check_frame(m.header)
            r = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                 joint_values(m, ("pump",), "velocity")[0])
        ns, u = r
        k = st.k_checked(ns)
        if not math.isfinite(u):
            raise BadInput(f"non-finite pump velocity {u!r}")
        if not abs(u) <= PUMP_COMMAND_LIMIT_RAD_S:  # (a foreign 1e308 was applied and fed to the observer)
            raise BadInput(f"pump velocity {u!r} rad/s beyond any pump (|u| <= {PUMP_COMMAND_LIMIT_RAD_S:g})")
        cb(k, u)
    return _subscribe(node, JointState, topic, guard.wrap(topic, on_bytes), qos)


class FluidOut:
    """Publishes pressures (k, p) on a FluidPressure topic as serialized bytes (variance 0)."""

    def __init__(self, pub, st: Stamper):
        self.pub, self.T_ns = pub, st.T_ns
        self.topic_name = pub.topic_name

    def publish(self, k: int, pressure_pa: float) -> None:
        self.pub.publish(cdr.encode_fluid(k * self.T_ns, pressure_pa))


class JointOut:
    """Publishes a JointState with fixed names and field lengths as serialized bytes."""

    def __init__(self, pub, st: Stamper, names, position=0, velocity=0, effort=0):
        self.pub, self.T_ns = pub, st.T_ns
        self.codec = cdr.JointCodec(names, position, velocity, effort)
        self.topic_name = pub.topic_name

    def publish(self, k: int, position=(), velocity=(), effort=()) -> None:
        self.pub.publish(self.codec.encode(k * self.T_ns, position, velocity, effort))


def joint_subscription(node, guard, st: Stamper, topic: str, names, fields, cb, qos):
    """Raw subscription to a JointState topic with exactly ``names``; ``cb(k, [values of each field])``,
    every field of len(names) finite values (the fast path decodes the bytes the JointOut layout gives)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    n = len(names)
    codec = cdr.JointCodec(names, *(n if f in fields else 0 for f in ("position", "velocity", "effort")))
    order = [1 + ("position", "velocity", "effort").index(f) for f in fields]

    def on_bytes(b):
        r = codec.decode(b)
        if r is not None:
            ns = r[0]
            vals = [list(r[i]) for i in order]
            for x in vals:
                for y in x:
                    if not math.isfinite(y):
                        raise BadInput(f"non-finite values {vals}")
        else:  # another layout: the general path with full validation
            m = deserialize_message(b, JointState)
            _check_frame(m.header)
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            vals = [joint_values(m, names, f) for f in fields]
        cb(st.k_checked(ns), vals)
    return _subscribe(node, JointState, topic, guard.wrap(topic, on_bytes), qos)


class OnDemand:
    """Publishers that only publish while they have subscribers (count refreshed every ON_DEMAND_REFRESH samples)."""

    def __init__(self, pubs):
        self.pubs = list(pubs)
        self.on = [False] * len(self.pubs)

    def refresh(self):
        self.on = [getattr(p, "pub", p).get_subscription_count() > 0 for p in self.pubs]
        return self.on

    def due(self, k: int) -> bool:
        """Refresh at sample k? (every sample of the first ON_DEMAND_REFRESH, then every ON_DEMAND_REFRESH)."""
        return k < ON_DEMAND_REFRESH or k % ON_DEMAND_REFRESH == 0


#: |f-hat| beyond this (Pa) is outside any pressure sensor's full scale
FAULT_FULL_SCALE = full_scale("rod_pressure")


def check_reading(v) -> None:
    """Raise BadInput when a reading (x m, P_h Pa, P_r Pa) is outside its sensor's measurement range
    (core.faults.SENSOR_RANGES: a real transducer cannot report it)."""
    for val, name in zip(v, SENSOR_NAMES):
        if not in_range(name, val):
            lo, hi = SENSOR_RANGES[name]
            raise BadInput(f"{name} reading {val!r} outside the sensor range [{lo:g}, {hi:g}]")