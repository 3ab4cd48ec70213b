"""nodes.bus: intra-process delivery in a graph process, with real rclpy nodes, publishers,
timers and an EventsExecutor (own context and domain)."""
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt32

from eha_ftc_ros.interfaces import topics as TP
from eha_ftc_ros.nodes import runtime
from eha_ftc_ros.nodes import wire as W
from eha_ftc_ros.nodes.bus import BATCH, REFRESH, LocalBus

from graph_util import next_domain

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100_000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


def u32(i: int) -> bytes:
    return b"\x00\x01\x00\x00" + int(i).to_bytes(4, "little")


def val(b: bytes) -> int:
    return int.from_bytes(b[4:8], "little")


@pytest.fixture
def ctx():
    c = Context()
    rclpy.init(context=c, domain_id=next_domain())
    yield c
    c.try_shutdown()


def make(ctx, name, bus, ns=None):
    n = Node(name, context=ctx, namespace=ns)
    n.bus = bus
    return n


def spin_until(ex, cond, timeout=30.0):
    t_end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < t_end, "timed out"
        ex.spin_once(timeout_sec=0.05)


def test_local_delivery_in_order_after_the_publishing_callback(ctx):
    bus = LocalBus()
    a, b = make(ctx, "a", bus), make(ctx, "b", bus)
    got, made = [], []
    in_cb = [False]

    def on(data):
        assert not in_cb[0], "delivered inside the publishing callback"
        got.append(val(data))
    sub = bus.subscription(b.resolve_topic_name("t"), on, lambda: made.append(1))
    pub = W.senders(a)(UInt32, "t", QOS)

    def tick():
        in_cb[0] = True
        for i in range(5):
            pub.publish(u32(i))
        in_cb[0] = False
        timer.cancel()
    timer = a.create_timer(0.01, tick)
    runtime.attach_bus(bus, [a, b])
    ex = runtime.make_executor(ctx)
    ex.add_node(a), ex.add_node(b)
    spin_until(ex, lambda: len(got) == 5)
    assert got == [0, 1, 2, 3, 4] and not made          # served by the bus, no DDS subscription
    assert sub.local and sub.get_publisher_count() == 1 and pub.get_subscription_count() == 1
    ex.shutdown()


def test_a_topic_without_a_hosted_publisher_is_a_dds_subscription(ctx):
    bus = LocalBus()
    b = make(ctx, "b", bus)
    other = Node("other", context=ctx)  # not on the bus: an ordinary DDS publisher
    got = []
    sub = W._subscribe(b, UInt32, "t", lambda data: got.append(val(data)), QOS)
    runtime.attach_bus(bus, [b])
    assert not sub.local and sub.dds is not None
    pub = other.create_publisher(UInt32, "t", QOS)
    ex = runtime.make_executor(ctx)
    ex.add_node(b), ex.add_node(other)
    spin_until(ex, lambda: sub.get_publisher_count() == 1)
    pub.publish(UInt32(data=7))
    spin_until(ex, lambda: got == [7])
    ex.shutdown()


def test_a_busy_chain_never_starves_the_executor(ctx):
    """A lockstep-like chain that keeps the queue busy (each delivery publishes the next) still
    lets the executor run other events between batches: a timer armed early in the chain fires
    long before the chain ends.  Every message arrives once, in order."""
    from rclpy.clock import Clock, ClockType
    bus = LocalBus()
    a, b = make(ctx, "a", bus), make(ctx, "b", bus)
    N = 100 * BATCH   # 2 N deliveries, 200 batches: ~0.2-2 s, the timer needs microseconds
    got, fired = [], []
    pa = W.senders(a)(UInt32, "ping", QOS)
    pb = W.senders(b)(UInt32, "pong", QOS)
    other = a.create_timer(1e-6, lambda: (fired.append(len(got)), other.cancel()),
                           clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=False)

    def on_ping(d):
        got.append(val(d))
        if len(got) == 5 * BATCH:
            other.reset()     # another event becomes ready while the chain is running
        pb.publish(d)
    bus.subscription("/ping", on_ping, None)
    bus.subscription("/pong", lambda d: val(d) + 1 < N and pa.publish(u32(val(d) + 1)), None)
    runtime.attach_bus(bus, [a, b])
    start = a.create_timer(0.01, lambda: (pa.publish(u32(0)), start.cancel()))
    ex = runtime.make_executor(ctx)
    ex.add_node(a), ex.add_node(b)
    spin_until(ex, lambda: bus.delivered == 2 * N, timeout=120)   # N pings, N pongs
    assert got == list(range(N)) and not bus.queue
    assert fired and fired[0] < N, f"the timer ran only after the {N}-message chain ({fired})"
    print(f"\nthe timer armed at message {5 * BATCH} fired at message {fired[0]} of {N}")
    ex.shutdown()


def test_dds_publication_follows_the_consumers(ctx):
    """A hot topic whose consumers are all hosted reaches DDS only while a DDS subscriber is
    there; one with a consumer elsewhere always does."""
    bus = LocalBus()
    plant, inj = make(ctx, "plant", bus), make(ctx, "fault_injector", bus)
    raw = W.senders(plant)(UInt32, TP.RAW_ALL, QOS)          # consumer: fault_injector (hosted)
    cmd = W.senders(plant)(UInt32, TP.PUMP_COMMAND, QOS)     # consumers: plant, estimator (not hosted)
    runtime.attach_bus(bus, [plant, inj])
    assert not raw.always_dds and cmd.always_dds
    outside = Context()
    rclpy.init(context=outside, domain_id=ctx.get_domain_id())
    raw.publish(u32(999))   # nobody outside the process listens: not published on DDS
    assert not raw.dds_on
    try:
        probe = Node("probe", context=outside)
        got = []
        probe.create_subscription(UInt32, TP.resolve(TP.RAW_ALL), lambda m: got.append(m.data), QOS)
        ex = runtime.make_executor(outside)
        ex.add_node(probe)
        t_end = time.monotonic() + 20
        while raw.pub.get_subscription_count() == 0:
            assert time.monotonic() < t_end
            time.sleep(0.05)
        for i in range(REFRESH + 50):
            raw.publish(u32(i))
        spin_until(ex, lambda: len(got) == REFRESH + 50)
        assert got == list(range(REFRESH + 50)) and raw.dds_on
        ex.shutdown()
    finally:
        outside.try_shutdown()
