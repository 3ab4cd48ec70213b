"""The recorder node: in-process with a publisher, late topics, QoS matching, SIGTERM."""
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_"))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import FluidPressure, JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from eha_ftc_ros.bag.record_node import Recorder  # noqa: E402
from eha_ftc_ros.bag.reader import BagReader  # noqa: E402

def _domain():
    return next_domain()


class Graph:
    """One context on its own domain, with a single-threaded executor."""

    def __init__(self, domain_id):
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def node(self, name):
        n = rclpy.create_node(name, context=self.context)
        self.add(n)
        return n

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)

    def spin_until(self, cond, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return cond()

    def shutdown(self):
        self.executor.shutdown(timeout_sec=1.0)
        for n in self.nodes:
            try:
                n.destroy_node()
            except Exception:
                pass
        self.context.try_shutdown()


@pytest.fixture
def graph():
    g = Graph(_domain())
    yield g
    g.shutdown()


def joint(i):
    # ends in an empty float64[]: rclpy's serialize_message pads such messages with 8 extra
    # bytes; what comes over the wire (and is recorded) is exact
    return JointState(name=["rod"], position=[0.001 * i], velocity=[float(i)])


def test_recorder_in_process(graph, tmp_path):
    pub_node = graph.node("publisher")
    rec = Recorder(context=graph.context, output=str(tmp_path / "rec"),
                   discovery_period_s=0.1, flush_period_s=0.5)
    graph.add(rec.node)
    assert rec.node.get_name() == "recorder"

    qos = QoSProfile(depth=100)
    js_pub = pub_node.create_publisher(JointState, "/eha/joint_states", qos)
    other_pub = pub_node.create_publisher(String, "/not_recorded", 10)
    assert graph.spin_until(lambda: js_pub.get_subscription_count() >= 1), "no match"
    n = 50
    for i in range(n):
        js_pub.publish(joint(i))
        other_pub.publish(String(data="x"))
    assert graph.spin_until(lambda: rec.counts.get("/eha/joint_states", 0) == n)

    # topics that appear later are picked up; a best-effort publisher gets a best-effort sub
    late_pub = pub_node.create_publisher(FluidPressure, "/eha/late_pressure", 10)
    be = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    be_pub = pub_node.create_publisher(FluidPressure, "/eha/best_effort", be)
    assert graph.spin_until(lambda: late_pub.get_subscription_count() >= 1
                            and be_pub.get_subscription_count() >= 1)
    for i in range(10):
        late_pub.publish(FluidPressure(fluid_pressure=1e5 + i))
    be_received = lambda: rec.counts.get("/eha/best_effort", 0) >= 1  # noqa: E731
    for _ in range(50):
        be_pub.publish(FluidPressure(fluid_pressure=2.0))
        if graph.spin_until(be_received, timeout=0.05):
            break
    assert graph.spin_until(lambda: rec.counts.get("/eha/late_pressure", 0) == 10)
    assert be_received()
    diag = rec.diagnostics().status[0]
    assert diag.name == "recorder"
    values = {kv.key: kv.value for kv in diag.values}
    assert int(values["messages_written"]) == rec.message_count >= n + 11
    assert int(values["bytes_written"]) == rec.bytes_written > 0
    assert int(values["topics"]) >= 3
    path = rec.close()
    assert rec.close() == path  # idempotent

    reader = BagReader(path)
    assert reader.complete
    topics = reader.topics()
    assert topics["/eha/joint_states"] == "sensor_msgs/msg/JointState"
    assert "/not_recorded" not in topics
    assert reader.counts()["/eha/joint_states"] == n
    got = [m for _, _, m in reader.decoded("/eha/joint_states")]
    assert got == [joint(i) for i in range(n)]
    assert [m.fluid_pressure for _, _, m in reader.decoded("/eha/late_pressure")] == \
        [1e5 + i for i in range(10)]
    assert reader.qos_profiles("/eha/joint_states")[0]["reliability"] == "reliable"
    assert reader.qos_profiles("/eha/best_effort")[0]["reliability"] == "best_effort"
    stamps = list(reader.messages_with_publish_time("/eha/joint_states"))
    assert all(0 < pub <= log for _, _, log, pub, _ in stamps)  # DDS source time <= receive
    # the independent reader agrees, type hashes from the publishers included
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as ar:
        conns = {c.topic: c for c in ar.connections}
        assert conns["/eha/joint_states"].digest.startswith("RIHS01_")
        values = [ar.deserialize(raw, c.msgtype).position[0]
                  for c, _, raw in ar.messages([conns["/eha/joint_states"]])]
    assert values == pytest.approx([0.001 * i for i in range(n)])


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_recorder_subprocess_signal(graph, tmp_path, signum):
    out = tmp_path / "sub_bag"
    env = os.environ.copy()  # keeps LD_LIBRARY_PATH & co.
    env["ROS_DOMAIN_ID"] = str(graph.domain_id)
    extra = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + extra)
    log = open(tmp_path / "recorder.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "eha_ftc_ros.bag.record_node", "--ros-args",
         "-p", f"output:={out}", "-p", "topics:=['/eha/pressure']",
         "-p", "discovery_period_s:=0.1", "-p", "diagnostics_period_s:=0.2"],
        cwd=str(REPO), env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        node = graph.node("sigterm_publisher")
        pub = node.create_publisher(FluidPressure, "/eha/pressure", QoSProfile(depth=100))
        written = {}

        def on_diag(msg):
            for status in msg.status:
                if status.name == "recorder":
                    written.update({kv.key: kv.value for kv in status.values})
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        assert graph.spin_until(lambda: pub.get_subscription_count() >= 1, timeout=20), \
            (tmp_path / "recorder.log").read_text()
        m = 30
        for i in range(m):
            pub.publish(FluidPressure(fluid_pressure=float(i), variance=0.5))
        assert graph.spin_until(lambda: written.get("messages_written") == str(m), timeout=10)
        assert written["topics"] == "1"
        proc.send_signal(signum)
        assert proc.wait(timeout=15) == 0, (tmp_path / "recorder.log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    assert (out / "metadata.yaml").is_file()
    reader = BagReader(out)
    assert reader.complete
    assert reader.topics() == {"/eha/pressure": "sensor_msgs/msg/FluidPressure"}
    assert reader.counts() == {"/eha/pressure": m}
    assert [msg.fluid_pressure for _, _, msg in reader.decoded()] == [float(i) for i in range(m)]
    assert reader.metadata["message_count"] == m


def test_recorder_stops_fast_while_graph_publishes(graph, tmp_path):
    """SIGINT while a publisher keeps going at ~1 kHz: the recorder exits within about a
    second (it used to wait ~11 s for a silence that never came), and the bag holds a gapless
    prefix of the stream at least as long as what it had reported written before the signal,
    with metadata counts equal to the messages in the file."""
    out = tmp_path / "busy_bag"
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(graph.domain_id)
    extra = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + extra)
    log = open(tmp_path / "recorder.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "eha_ftc_ros.bag.record_node", "--ros-args",
         "-p", f"output:={out}", "-p", "topics:=['/eha/pressure']",
         "-p", "discovery_period_s:=0.1", "-p", "diagnostics_period_s:=0.2"],
        cwd=str(REPO), env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        node = graph.node("busy_publisher")
        pub = node.create_publisher(FluidPressure, "/eha/pressure", QoSProfile(depth=1000))
        written = {}

        def on_diag(msg):
            for status in msg.status:
                if status.name == "recorder":
                    written.update({kv.key: kv.value for kv in status.values})
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        assert graph.spin_until(lambda: pub.get_subscription_count() >= 1, timeout=20), \
            (tmp_path / "recorder.log").read_text()
        i = 0

        def publish_for(seconds, until=lambda: False):
            nonlocal i
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end and not until():
                pub.publish(FluidPressure(fluid_pressure=float(i)))
                i += 1
                graph.executor.spin_once(timeout_sec=0.001)
        publish_for(20.0, until=lambda: int(written.get("messages_written", 0)) >= 500)
        reported = int(written["messages_written"])
        assert reported >= 500
        proc.send_signal(signal.SIGINT)
        t_sig = time.monotonic()
        publish_for(10.0, until=lambda: proc.poll() is not None)  # the graph keeps going
        stop_s = time.monotonic() - t_sig
        assert proc.wait(timeout=15) == 0, (tmp_path / "recorder.log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    print(f"recorder stop after SIGINT: {stop_s:.2f} s, {i} published, load {os.getloadavg()}")
    assert stop_s < 3.0, f"recorder took {stop_s:.2f} s to exit after SIGINT (goal: 1 s)"
    reader = BagReader(out)
    assert reader.complete
    values = [msg.fluid_pressure for _, _, msg in reader.decoded("/eha/pressure")]
    assert values == [float(k) for k in range(len(values))], "a gap: a held message was lost"
    assert reported <= len(values) < i
    assert reader.metadata["message_count"] == reader.counts()["/eha/pressure"] == len(values)
    print(f"bag: {len(values)} messages (gapless from 0), metadata.yaml {reader.metadata['message_count']}, "
          f"{reported} reported written before the signal")


def _lockstep_qos():
    """The data QoS of a lockstep run (nodes.wire): reliable, keep last 30000, transient local."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30_000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_recorder_stop_waits_for_expected_samples(graph, tmp_path):
    """The end of a processes run, in one process: publishers (another participant, the real
    transport) publish N samples on four topics while the recorder does not spin (it is
    behind), wait for their readers' acknowledgements (the nodes' end of run,
    runtime.wait_acked) and are destroyed; only then comes the stop.  With expect_samples the
    stop records until every topic has N, from what the DDS readers still hold: the bag has
    exactly N of each, gapless."""
    from eha_ftc_ros.bag.record_node import finish
    from eha_ftc_ros.nodes.runtime import wait_acked
    topics = [f"/eha/stop_test/{k}" for k in "abcd"]
    n = 4000  # a DDS reader holds at most 5000 unread samples (Fast DDS default resource limit)
    rec = Recorder(context=graph.context, output=str(tmp_path / "stop_bag"), topics=topics,
                   discovery_period_s=0.1, expect_samples=n, stop_timeout_s=30.0)
    graph.add(rec.node)
    assert sorted(rec.sample_topics) == sorted(topics)
    ctx = Context()  # the publishers' own participant, as a node process has
    rclpy.init(context=ctx, domain_id=graph.domain_id)
    pub_node = rclpy.create_node("stop_test_publisher", context=ctx)
    try:
        pubs = [pub_node.create_publisher(JointState, t, _lockstep_qos()) for t in topics]
        assert graph.spin_until(lambda: sorted(rec.subscribed_topics) == sorted(topics)
                                and all(p.get_subscription_count() >= 1 for p in pubs), 20.0)
        t0 = time.monotonic()
        for i in range(n):
            for p in pubs:
                p.publish(joint(i))
        t_pub = time.monotonic() - t0
        assert wait_acked([pub_node], 15.0) == []
        written_before = sum(rec.counts.get(t, 0) for t in topics)
    finally:
        pub_node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert written_before == 0  # the recorder has not run: everything is still to be taken
    t_stop = time.monotonic()
    short = finish(rec, lambda s: graph.executor.spin_once(timeout_sec=s))
    stop_s = time.monotonic() - t_stop
    assert short == {}
    path = rec.close()
    reader = BagReader(path)
    assert reader.complete
    assert reader.counts() == {t: n for t in topics}
    for t in topics:
        assert [m.velocity[0] for _, _, m in reader.decoded(t)] == [float(i) for i in range(n)], t
    print(f"\n{len(topics) * n} messages published in {t_pub:.2f} s, 0 recorded before the stop, "
          f"all after it ({stop_s:.2f} s), publishers already gone")


def test_recorder_behind_publisher_waits_and_stop_waits(graph, tmp_path):
    """A recorder more than 5000 samples behind (what one DDS reader holds unread) and still
    not spinning 2.5 s after the publisher's last sample: the rest reaches it only while the
    publisher lives (re-sent after the writer's next heartbeat, every 3 s in Fast DDS).  The
    publisher (a process, _bag_publish_child.py) ends as a node does (runtime.wait_acked with
    END_ACK_TIMEOUT_S) and waits for it; the stop, signalled while the recorder is behind,
    records until it has all N: exactly N in the bag.  Measured with either old end instead:
    5975 and 7233 of 8000 with the 2-s wait (the publisher went first), 7247 with the stop's
    0.5-s drain of what the reader held."""
    from eha_ftc_ros.bag.record_node import finish
    topic, n = "/eha/behind_test", 8000
    rec = Recorder(context=graph.context, output=str(tmp_path / "behind_bag"), topics=[topic],
                   discovery_period_s=0.1, expect_samples=n, stop_timeout_s=30.0)
    graph.add(rec.node)
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(graph.domain_id)
    child = subprocess.Popen([sys.executable, str(Path(__file__).with_name("_bag_publish_child.py")),
                              topic, str(n)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    try:
        assert graph.spin_until(lambda: rec.publisher_count(topic) >= 1, 30.0), "no publisher"
        t_match = time.monotonic()
        while time.monotonic() - t_match < 0.5:  # let the child's writer see the match
            graph.executor.spin_once(timeout_sec=0.05)
        lines = []
        for line in child.stdout:  # the recorder does not spin while the child publishes
            lines.append(line.strip())
            if line.startswith("PUBLISHED"):
                break
        assert lines and lines[-1] == "PUBLISHED", lines
        time.sleep(2.5)  # the recorder is behind: it gets no time yet
        t_stop = time.monotonic()
        short = finish(rec, lambda s: graph.executor.spin_once(timeout_sec=s))
        stop_s = time.monotonic() - t_stop
        child.wait(timeout=60)
        # the rest through the same text stream the loop above read from: communicate(timeout=...)
        # reads the pipe's descriptor, and lost an "ACKED" line that the loop had already buffered
        # (the child printed it 0.01 s after "PUBLISHED")
        out = child.stdout.read()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    acked = [ln for ln in out.splitlines() if ln.startswith("ACKED")]
    assert acked and acked[0].endswith(" -"), out  # every sample acknowledged before it exited
    assert short == {}
    reader = BagReader(rec.close())
    assert reader.counts() == {topic: n}
    assert [m.velocity[0] for _, _, m in reader.decoded(topic)] == [float(i) for i in range(n)]
    print(f"\npublisher: {acked[0]} (seconds after its last sample); stop took {stop_s:.2f} s; "
          f"{n} of {n} in the bag")


def test_recorder_stop_short_bag_is_bounded_and_said(graph, tmp_path):
    """expect_samples more than will ever come: the stop ends (early, once the publishers are
    gone and nothing comes; at stop_timeout_s while one is still there), the bag is closed
    with what came and missing() names the short topics with their counts."""
    from eha_ftc_ros.bag.record_node import STOP_QUIET_S, finish
    topics = ["/eha/short/a", "/eha/short/b"]
    m = 20
    rec = Recorder(context=graph.context, output=str(tmp_path / "short_bag"), topics=topics,
                   discovery_period_s=0.1, expect_samples=m + 5, stop_timeout_s=1.0)
    graph.add(rec.node)
    node = graph.node("short_publisher")
    pubs = [node.create_publisher(JointState, t, _lockstep_qos()) for t in topics]
    assert graph.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 20.0)
    for i in range(m):
        for p in pubs:
            p.publish(joint(i))
    spin = lambda s: graph.executor.spin_once(timeout_sec=s)  # noqa: E731
    t0 = time.monotonic()
    short = finish(rec, spin)  # publishers alive: the timeout ends the wait
    took = time.monotonic() - t0
    assert short == {t: m for t in topics}
    assert 1.0 <= took < 3.0, took
    node.destroy_publisher(pubs[0])
    node.destroy_publisher(pubs[1])
    t0 = time.monotonic()
    short = finish(rec, spin, timeout_s=30.0)  # publishers gone, nothing comes: ends early
    took = time.monotonic() - t0
    assert short == {t: m for t in topics}
    assert STOP_QUIET_S <= took < STOP_QUIET_S + 3.0, took
    assert BagReader(rec.close()).counts() == {t: m for t in topics}


def test_recorder_says_which_expected_topics_keep_it_from_ready(graph, tmp_path, monkeypatch, capfd):
    """ready_topic waits until every expect_topics is matched.  A topic that never comes (the
    launch file's /eha/estimate/fault/rod_pressure with head-side gains) held the lockstep plant at
    sample 0 without a word; now the recorder names what it waits for, and is ready once it comes."""
    from eha_ftc_ros.bag import record_node
    monkeypatch.setattr(record_node, "READY_REPORT_S", 0.3)
    a, never = "/eha/ready_test/a", "/eha/ready_test/never"
    rec = Recorder(context=graph.context, output=str(tmp_path / "ready_bag"), topics=[a, never],
                   discovery_period_s=0.1, expect_topics=[a, never], ready_topic="/eha_test/ready")
    graph.add(rec.node)
    pub_node = graph.node("ready_test_publisher")
    pub_node.create_publisher(JointState, a, 10)
    assert graph.spin_until(lambda: rec.unmatched() == [(never, 0, 1)], 20.0), rec.unmatched()
    graph.spin_until(lambda: False, 1.0)
    assert not rec.ready
    err = capfd.readouterr().err
    assert f"expected topic(s) without their publishers: {never} (0 of 1)" in err, err[-2000:]
    assert f"{a} (" not in err
    pub_node.create_publisher(JointState, never, 10)
    assert graph.spin_until(lambda: rec.ready, 20.0), rec.unmatched()
    assert rec.unmatched() == []
    rec.close()


def test_foreign_publishers_of_another_type_or_best_effort_do_not_take_a_graph_topic(tmp_path):
    """A foreign node (its own participant) publishing builtin_interfaces/msg/Time on
    /eha/pump/command: the topic had types [Time, JointState] and the recorder recorded Time (the
    first), none of the controller's commands -- a realtime run's results are read from its bags.
    A foreign best-effort JointState publisher then made it resubscribe best effort.  A topic of
    the graph is recorded with the graph's type and reliably; the foreign type is said once."""
    from builtin_interfaces.msg import Time
    dom = _domain()
    genuine, foreign, foreign2, recg = Graph(dom), Graph(dom), Graph(dom), Graph(dom)
    try:
        fn = foreign.node("foreign")
        f_time = fn.create_publisher(Time, "/eha/pump/command", 10)
        assert foreign.spin_until(lambda: False, timeout=0.5) is False  # let it be discovered first
        rec = Recorder(context=recg.context, output=str(tmp_path / "rec"), topics=["/eha/pump/command"],
                       discovery_period_s=0.1, flush_period_s=0.5)
        recg.add(rec.node)
        gn = genuine.node("controller_like")
        cmd = gn.create_publisher(JointState, "/eha/pump/command", QoSProfile(depth=100))

        def spin_all(cond, timeout=10.0):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not cond():
                for g in (genuine, foreign, foreign2, recg):
                    g.executor.spin_once(timeout_sec=0.01)
            return cond()
        assert spin_all(lambda: cmd.get_subscription_count() >= 1), "the recorder never subscribed JointState"
        be = foreign2.node("foreign_best_effort").create_publisher(JointState, "/eha/pump/command",
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        spin_all(lambda: False, timeout=1.0)           # discovery of the best-effort one
        for i in range(20):
            cmd.publish(JointState(name=["pump"], velocity=[float(i)]))
            f_time.publish(Time(sec=i))
        assert spin_all(lambda: rec.counts.get("/eha/pump/command", 0) >= 20)
        assert rec._sub_reliability["/eha/pump/command"] == ReliabilityPolicy.RELIABLE
        path = rec.close()
        reader = BagReader(path)
        assert reader.topics()["/eha/pump/command"] == "sensor_msgs/msg/JointState"
        assert [m.velocity[0] for _, _, m in reader.decoded("/eha/pump/command")] == [float(i) for i in range(20)]
        del be
    finally:
        for g in (genuine, foreign, foreign2, recg):
            g.shutdown()
