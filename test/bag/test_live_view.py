"""``live_view``: a Foxglove WebSocket client (``websockets``) connects to the executable, sees
the graph's topics advertised as cdr channels with the recorder's ros2msg schemas, subscribes,
and decodes the binary message frames to the values that were published."""
import asyncio
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_"))

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from sensor_msgs.msg import FluidPressure, JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from eha_ftc_ros.bag.schema import message_definition  # noqa: E402

TOPICS = {"/eha/sensors/rod_pressure": ("sensor_msgs/msg/FluidPressure", FluidPressure),
          "/eha/estimate/alpha": ("sensor_msgs/msg/JointState", JointState),
          "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray)}


class Publisher(threading.Thread):
    """Publishes numbered messages on TOPICS (and on a topic live_view must not serve)."""

    def __init__(self, domain):
        super().__init__(daemon=True)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("live_view_test_publisher", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.pubs = {t: self.node.create_publisher(cls, t, 10) for t, (_, cls) in TOPICS.items()}
        self.other = self.node.create_publisher(String, "/not_eha", 10)
        self.stop = threading.Event()

    @staticmethod
    def message(topic, i):
        if topic == "/eha/sensors/rod_pressure":
            return FluidPressure(fluid_pressure=1e5 + i, variance=0.25)
        if topic == "/eha/estimate/alpha":
            return JointState(name=["rod_pressure"], position=[0.5], effort=[1000.0 + i])
        return DiagnosticArray(status=[DiagnosticStatus(name="live_view_test", message=f"n={i}")])

    def run(self):
        i = 0
        while not self.stop.is_set():
            for topic, pub in self.pubs.items():
                pub.publish(self.message(topic, i))
            self.other.publish(String(data="x"))
            i += 1
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        self.stop.set()
        self.join(5)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


async def _client(port, wanted, n_each, timeout_s):
    """Connect, collect the advertised channels, subscribe to ``wanted``, gather n_each frames."""
    uri = f"ws://127.0.0.1:{port}"
    async with websockets.connect(uri, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                  max_size=None) as ws:
        channels, got, subscribed = {}, {}, {}
        next_sid = [1]
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.1, t_end - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                elif msg.get("op") == "status" and "unknown channel" in msg.get("message", "").lower():
                    # foxglove-sdk 0.30.3 advertises a new channel before it accepts subscriptions
                    # to it: a client that subscribes at once is refused; subscribe again
                    cid = int(msg["message"].rsplit(":", 1)[1])
                    for topic, ch in channels.items():
                        if ch["id"] == cid:
                            subscribed.pop(topic, None)
                    await asyncio.sleep(0.05)
                new = [channels[t] for t in wanted if t in channels and t not in subscribed]
                if new:
                    subs = []
                    for ch in new:
                        sid = next_sid[0]
                        next_sid[0] += 1
                        subscribed[ch["topic"]] = sid
                        subs.append({"id": sid, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if frame[0] != 0x01:  # message data: opcode, subscription id, log time, payload
                continue
            sid, log_ns = struct.unpack_from("<IQ", frame, 1)
            topic = next(t for t, s in subscribed.items() if s == sid)
            got.setdefault(topic, []).append((log_ns, bytes(frame[13:])))
            if all(len(got.get(t, [])) >= n_each for t in wanted):
                break
        return channels, got


def test_live_view_serves_the_graph(tmp_path):
    domain = next_domain()
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    log_path = tmp_path / "live_view.log"
    log = open(log_path, "w")
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.bag.live_view", "--ros-args",
                             "-p", "port:=0", "-p", "discovery_period_s:=0.1"],
                            cwd=str(REPO), env=env, stdout=log, stderr=subprocess.STDOUT)
    pub = Publisher(domain)
    try:
        port = None
        t_end = time.monotonic() + 30
        while port is None and time.monotonic() < t_end and proc.poll() is None:
            m = re.search(r"ws://[\d.]+:(\d+)", log_path.read_text())
            port = int(m.group(1)) if m else None
            time.sleep(0.1)
        assert port, log_path.read_text()
        pub.start()
        channels, got = asyncio.run(_client(port, list(TOPICS), 5, timeout_s=60))
    finally:
        pub.close()
        proc.send_signal(2)
        try:
            code = proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            log.close()
    assert code == 0, log_path.read_text()
    assert "/not_eha" not in channels
    for topic, (type_name, cls) in TOPICS.items():
        ch = channels[topic]
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        assert ch["schemaName"] == type_name
        assert ch["schema"] == message_definition(type_name)[1]  # what the recorder writes
        frames = got.get(topic, [])
        assert len(frames) >= 5, (topic, len(frames), log_path.read_text()[-2000:])
        decoded = [deserialize_message(data, cls) for _, data in frames]
        assert all(log_ns > 0 for log_ns, _ in frames)
        # consecutive publications i, i+1, ... decode to exactly what was published
        if topic == "/eha/sensors/rod_pressure":
            idx = [round(m.fluid_pressure - 1e5) for m in decoded]
            assert all(m.variance == 0.25 for m in decoded)
        elif topic == "/eha/estimate/alpha":
            idx = [round(m.effort[0] - 1000.0) for m in decoded]
        else:
            idx = [int(m.status[0].message.split("=")[1]) for m in decoded]
        assert decoded == [pub.message(topic, i) for i in idx]
        assert idx == sorted(idx) and len(set(idx)) == len(idx)


@pytest.mark.parametrize("param, needle", [
    ("port:=abc", "parameter 'port': Trying to set parameter 'port' to 'abc' of type 'STRING', expecting type 'INTEGER'"),
    ("topics:=abc", "parameter 'topics': Trying to set parameter 'topics' to 'abc'"),
    ("discovery_period_s:=-1.0", "parameter 'discovery_period_s' must be a finite number > 0, got -1.0"),
    ("discovery_period_s:=0.0", "parameter 'discovery_period_s' must be a finite number > 0, got 0.0"),
    ("discovery_period_s:=.nan", "parameter 'discovery_period_s' must be a finite number > 0, got nan"),
    ("prot:=8766", "parameter prot (-p): no node here declares it (/live_view); did you mean port?")])
def test_live_view_bad_parameter_is_one_line_exit_2(param, needle):
    """A parameter of the wrong type or a discovery period <= 0 / NaN was a traceback (or, 0.0, a busy
    timer that served forever): one ERROR line and exit 2 before the server listens.  A name it does
    not declare (`-p prot:=8766`, a typo) was ignored: it served on the default port 8765."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    env["ROS_DOMAIN_ID"] = str(next_domain())
    try:
        any_port = [] if param.startswith("port") else ["-p", "port:=0"]  # should it listen: a free port
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.bag.live_view", "--ros-args", "-p", param] + any_port,
                           cwd=str(REPO), env=env, capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f"live_view -p {param} was still serving after 30 s")
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "[ERROR]" in lines[0] and needle in lines[0], (r.returncode, lines)


def test_live_view_parameters_are_read_only():
    """`ros2 param set /live_view port 1` answered "Set parameter successful" and changed nothing
    (the server listens on the port it was started with)."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from eha_ftc_ros.bag.live_view import LiveView
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    node = Node("live_view", context=ctx, parameter_overrides=[Parameter("port", value=0)])
    view = LiveView(node)
    try:
        for name, value in [("port", 1), ("host", "0.0.0.0"), ("topics", ["/x"]), ("discovery_period_s", 1.0)]:
            r = node.set_parameters([Parameter(name, value=value)])[0]
            assert not r.successful and "read-only" in r.reason, (name, r.reason)
        assert node.get_parameter("port").value == 0
    finally:
        view.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_live_view_follows_its_namespace():
    """The graph's topic names are relative: live_view -r __ns:=/left_aileron serves that actuator's
    /left_aileron/eha/* (it served only absolute /eha/* topics: another actuator's, or none)."""
    import rclpy
    from rclpy.context import Context

    from eha_ftc_ros.bag.live_view import LiveView
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    try:
        for ns, mine, other in (("/", "/eha/sensors/all", "/left_aileron/eha/sensors/all"),
                                ("/left_aileron", "/left_aileron/eha/sensors/all", "/eha/sensors/all")):
            node = rclpy.create_node("live_view", namespace=ns, context=ctx)
            lv = LiveView(node, port=0)
            try:
                assert lv.wants(mine) and not lv.wants(other) and lv.wants("/diagnostics"), ns
                assert not lv.wants("/left_aileron/eha_not/x") and not lv.wants("/not_eha/x")
            finally:
                lv.close()
                node.destroy_node()
    finally:
        ctx.try_shutdown()
