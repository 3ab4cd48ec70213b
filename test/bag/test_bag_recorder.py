"""The recorder node: in-process with a publisher, late topics, QoS matching, SIGTERM."""
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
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

_DOMAINS = random.sample(range(100, 200), 10)


def _domain():
    return _DOMAINS.pop()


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
