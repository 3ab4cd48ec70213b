"""The four executables as separate processes: topic contract (names, types, stamps, counts),
run_scenario against simulate, and the real-time watchdog."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.context import Context
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from eha_ftc_ros.cli.run_scenario import NODES, Graph
from eha_ftc_ros.nodes import common as c
from graph_util import next_domain, temp_scenario

REPO = Path(__file__).resolve().parents[2]
JS, FP = "sensor_msgs/msg/JointState", "sensor_msgs/msg/FluidPressure"
V3 = "geometry_msgs/msg/Vector3Stamped"
CONTRACT = {
    "/eha/sensors/raw/all": V3, "/eha/sensors/all": V3,
    "/eha/pump/command": JS, "/eha/sensors/raw/position": JS, "/eha/sensors/raw/head_pressure": FP,
    "/eha/sensors/raw/rod_pressure": FP, "/eha/sensors/position": JS, "/eha/sensors/head_pressure": FP,
    "/eha/sensors/rod_pressure": FP, "/eha/fault/injected/position": JS, "/eha/fault/injected/head_pressure": FP,
    "/eha/fault/injected/rod_pressure": FP, "/eha/truth/joint_state": JS, "/eha/truth/head_pressure": FP,
    "/eha/truth/rod_pressure": FP, "/eha/reference": JS, "/eha/estimate/joint_state": JS,
    "/eha/estimate/head_pressure": FP, "/eha/estimate/rod_pressure": FP, "/eha/estimate/fault/rod_pressure": FP,
    "/eha/estimate/residual": JS, "/eha/estimate/alpha": JS,
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/clock": "rosgraph_msgs/msg/Clock",
}
TYPES = {JS: JointState, FP: FluidPressure, V3: Vector3Stamped}


class Probe:
    def __init__(self, domain, topics, qos=c.QOS):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node("probe", context=self.ctx)
        self.ex = c.make_executor(self.ctx)
        self.ex.add_node(self.node)
        self.stamps = {t: [] for t in topics}
        self.msgs = {t: [] for t in topics}
        self.arrival = {t: [] for t in topics}  # monotonic time each message was taken
        self.subs = []
        for t, typ in topics.items():
            q = c.DIAG_QOS if t == "/diagnostics" else qos  # diagnostics are volatile
            self.subs.append(self.node.create_subscription(typ, t, lambda m, t=t: self._on(t, m), q))

    def open_gate(self, timeout=30.0):
        """Once every subscription is matched, subscribe /test/go: the plant waits for it."""
        ok = self.spin(lambda: all(s.get_publisher_count() > 0 for s in self.subs), timeout)
        # on-demand topics are published only once the *writer* has matched us: give it time
        t_end = time.monotonic() + 1.5
        self.spin(lambda: time.monotonic() > t_end, 2.0)
        self.node.create_subscription(JointState, "/test/go", lambda m: None, 10)
        return ok

    def _on(self, t, m):
        st = m.clock if isinstance(m, Clock) else m.header.stamp
        self.stamps[t].append(st.sec * 1_000_000_000 + st.nanosec)
        self.msgs[t].append(m)
        self.arrival.setdefault(t, []).append(time.monotonic())

    def spin(self, cond, timeout):
        t_end = time.monotonic() + timeout
        while not cond() and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.05)
        return cond()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def start_graph(tmp_path, domain, scenario, mode="lockstep", extra=None):
    common = {"scenario": str(scenario), "mode": mode}
    params = {n: dict(common) for n in NODES}
    for n, more in (extra or {}).items():
        params[n].update(more)
    return Graph(params, domain, tmp_path / "logs")


def test_topic_contract_multiprocess(tmp_path):
    domain = next_domain()
    sc = temp_scenario(tmp_path, duration_s=1.0)
    n = 1001
    data_topics = {t: TYPES[v] for t, v in CONTRACT.items() if v in TYPES}
    probe = Probe(domain, {**data_topics, "/diagnostics": DiagnosticArray})
    probe.node.create_subscription(Clock, "/clock", lambda m: probe._on("/clock", m), c.CLOCK_QOS)
    probe.stamps["/clock"], probe.msgs["/clock"] = [], []
    wait = ["/test/go:1"]
    t0 = time.monotonic()
    g = start_graph(tmp_path, domain, sc, extra={"plant": {"wait_for_subscribers": "[" + ",".join(
        f"'{w}'" for w in wait) + "]"}})
    try:
        assert probe.open_gate(), "probe's subscriptions never matched"
        ok = probe.spin(lambda: all(len(probe.stamps[t]) >= n for t in list(data_topics) + ["/clock"]), 60.0)
        topics = dict(probe.node.get_topic_names_and_types())
        codes = g.wait(20.0)
    finally:
        g.stop()
    wall = time.monotonic() - t0
    try:
        short = {t: (len(v), sorted(set(range(0, n * 1_000_000, 1_000_000)) - set(v))[:3]) for t, v in probe.stamps.items() if len(v) < n and t in data_topics}
        assert ok, f"missing samples: {short}; logs: " + "".join(
            (tmp_path / "logs" / f"{x}.log").read_text()[-600:] for x in NODES)
        assert codes == {x: 0 for x in NODES}, codes
        for t, typ in CONTRACT.items():
            assert t in topics, f"{t} not in the graph"
            assert typ in topics[t], f"{t}: {topics[t]}"
        for t in data_topics:
            s = np.array(probe.stamps[t])
            assert len(s) == n, (t, len(s))
            np.testing.assert_array_equal(np.diff(s), 1_000_000, err_msg=t)
            assert s[0] == 0
            assert all(m.header.frame_id == "eha" for m in probe.msgs[t][:5])
        assert len(probe.stamps["/clock"]) == n
        diag = {st.name for m in probe.msgs["/diagnostics"] for st in m.status}
        assert {"eha/plant", "eha/estimator", "eha/controller", "eha/fault_injector"} <= diag
        js = probe.msgs["/eha/truth/joint_state"][10]
        assert list(js.name) == ["piston"] and len(js.position) == len(js.velocity) == len(js.effort) == 1
        res = probe.msgs["/eha/estimate/residual"][10]
        assert list(res.name) == ["head_pressure", "rod_pressure"] and len(res.effort) == 2
        print(f"\ncontract ok: {len(CONTRACT)} topics, {n} samples each, {wall:.1f} s incl. start-up")
    finally:
        probe.close()


def bag_counts(bag_dir: Path) -> dict:
    import yaml
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


@pytest.mark.parametrize("deployment", ["composed", "processes"])
def test_run_scenario_matches_simulate(tmp_path, deployment):
    """Both deployments: results.json identical to simulate's, and to analyze's of the bags, every
    topic recorded once per sample.  No --domain-id: the default, the two runs side by side on two
    domains of their own.  A sensor noise fault the observer cannot follow: it resets (the counts
    reach the results from the estimator's log and from the bag's /diagnostics); the scenario has
    no name: it is named after its file in all three."""
    sc = temp_scenario(tmp_path, duration_s=1.0, name=None, windows_s=[[0.0, 0.5], [0.5, 1.0]],
                       faults=[{"sensor": "rod_pressure", "kind": "noise", "onset_s": 0.5, "magnitude": 5.0e7,
                                "distribution": "gaussian"}])
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(tmp_path / "g"),
                        "--no-figures", "--deployment", deployment],
                       env=env, capture_output=True, text=True, timeout=300)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    assert "samples" in r.stdout and "steps/s" in r.stdout   # progress lines (not a TTY)
    assert "no_ftc + ftc:" in r.stdout and ", beside the ftc run)" in r.stdout, r.stdout  # both at once
    r2 = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.simulate", str(sc), "--out", str(tmp_path / "s"),
                         "--no-figures"], env=env, capture_output=True, text=True, timeout=120)
    assert r2.returncode == 0, r2.stderr
    a = json.loads((tmp_path / "g" / "results.json").read_text())
    b = json.loads((tmp_path / "s" / "results.json").read_text())
    assert a == b
    assert a["scenario"] == sc.stem and a["no_ftc"]["observer_resets"] > 0 and a["ftc"]["observer_resets"] > 0
    r3 = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.analyze", str(tmp_path / "g" / "bags"), "--out",
                         str(tmp_path / "a"), "--no-figures"], env=env, capture_output=True, text=True, timeout=120)
    assert r3.returncode == 0, r3.stderr
    assert json.loads((tmp_path / "a" / "results.json").read_text()) == b
    counts = bag_counts(tmp_path / "g" / "bags" / "ftc")
    assert "/eha/pump/applied" not in counts   # realtime only: lockstep has no such publisher (no empty channel)
    per_sample = {t: n for t, n in counts.items() if t != "/diagnostics"}
    assert per_sample and all(n == 1001 for n in per_sample.values()), per_sample
    assert "/eha/pump/command" in counts and "/eha/sensors/all" in counts
    print(f"\n{deployment}: run_scenario == simulate (results.json identical), {len(counts)} topics recorded, "
          f"{wall:.1f} s")


def test_run_scenario_realtime_is_recorded_whole_and_controls_like_lockstep(tmp_path):
    """Realtime 1 kHz, composed, recorded: every sample 0..n-1 on every recorded topic, the
    paper fault applied at its scenario time, FTC e_max within 20 % of the lockstep run and,
    before the fault, alpha 0 (no false alarm with the lockstep gate).  Loaded machine: late
    commands change the numbers a little, never the verdict."""
    sc = temp_scenario(tmp_path, duration_s=4.0, windows_s=[[0.0, 2.0], [2.0, 4.0]],
                       faults=[{"sensor": "rod_pressure", "kind": "bias", "onset_s": 2.0, "magnitude": 6000.0}])
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    runs = {}
    for mode in ("lockstep", "realtime"):
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out",
                            str(tmp_path / mode), "--domain-id", str(next_domain()), "--no-figures", "--mode", mode],
                           env=env, capture_output=True, text=True, timeout=400)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[mode] = json.loads((tmp_path / mode / "results.json").read_text())
    assert "realtime loop:" in r.stdout and "command before the next sample" in r.stdout
    from eha_ftc_ros.bag.reader import BagReader
    for tag in ("no_ftc", "ftc"):
        counts = bag_counts(tmp_path / "realtime" / "bags" / tag)
        assert counts["/eha/pump/applied"] >= 4001   # realtime: the applied command is recorded too
        stamps = {}
        with BagReader(tmp_path / "realtime" / "bags" / tag) as rd:
            for topic, _t, msg in rd.decoded(["/eha/sensors/all", "/eha/estimate/alpha", "/eha/pump/command"]):
                stamps.setdefault(topic, set()).add(round((msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec) / 1e6))
        for topic, ks in stamps.items():
            assert set(range(4001)) <= ks, f"{tag} {topic}: {4001 - len(set(range(4001)) & ks)} samples missing"
    lk, rt = runs["lockstep"], runs["realtime"]
    for w, (a, b) in enumerate(zip(lk["ftc"]["e_max_mm"], rt["ftc"]["e_max_mm"])):
        assert abs(b - a) <= 0.2 * a, f"window {w}: FTC e_max {b:.4f} mm realtime vs {a:.4f} mm lockstep"
    assert rt["ftc"]["false_alarm_rate"] == 0.0 and not rt["ftc"]["missed_detection"]


def restart_node(g, tmp_path, domain, name, params):
    """Start one node process again (same environment as run_scenario's Graph)."""
    from eha_ftc_ros.cli.run_scenario import node_command, node_env
    out = open(tmp_path / "logs" / f"{name}.restart.log", "w")
    g.procs[name + "_2"] = (subprocess.Popen(node_command(name, params), env=node_env(domain), stdout=out,
                                             stderr=subprocess.STDOUT, start_new_session=True), out)


def plant_levels(probe):
    return [(st.level, st.message) for m in probe.msgs["/diagnostics"] for st in m.status if st.name == "eha/plant"]


def test_realtime_watchdog(tmp_path):
    """Realtime at 500 Hz: closed loop runs, killing the controller stops the pump within
    watchdog_samples (+ slack) and reports ERROR; a restarted controller brings it back to OK."""
    domain = next_domain()
    sc = temp_scenario(tmp_path, duration_s=25.0, faults=[])
    W = 20
    probe = Probe(domain, {"/eha/pump/applied": JointState, "/eha/pump/command": JointState,
                           "/diagnostics": DiagnosticArray}, qos=c.DIAG_QOS)  # reliable volatile: matches realtime
    g = start_graph(tmp_path, domain, sc, mode="realtime",
                    extra={"plant": {"watchdog_samples": W, "rate_hz": 500.0}})
    try:
        def nonzero_run(since=0):
            v = [m.velocity[0] for m in probe.msgs["/eha/pump/applied"][since:][-200:]]
            return len(v) == 200 and all(x != 0.0 for x in v)
        assert probe.spin(lambda: all(s.get_publisher_count() > 0 for s in probe.subs), 30.0)
        assert probe.spin(lambda: nonzero_run() and len(probe.msgs["/eha/pump/command"]) > 50, 60.0), \
            "no closed-loop commands reached the plant"
        ctrl = g.procs["controller"][0]
        os.killpg(ctrl.pid, signal.SIGTERM)
        ctrl.wait(10)
        n_before = len(probe.msgs["/eha/pump/applied"])
        probe.spin(lambda: False, 0.05)   # take what had arrived: the plant's sample when the controller was gone
        st = probe.msgs["/eha/pump/applied"][-1].header.stamp if probe.msgs["/eha/pump/applied"] else None
        k_exit = (st.sec * 1_000_000_000 + st.nanosec) // 1_000_000 if st is not None else 0  # stamps k T, T = 1 ms

        def error_seen():
            return any(lvl == DiagnosticStatus.ERROR for lvl, _ in plant_levels(probe))
        assert probe.spin(lambda: error_seen() and len(probe.msgs["/eha/pump/applied"]) > n_before + 3 * W, 20.0)
        msgs = list(probe.msgs["/eha/pump/applied"])
        cmds = list(probe.msgs["/eha/pump/command"])
        t_applied, t_cmds = list(probe.arrival["/eha/pump/applied"]), list(probe.arrival["/eha/pump/command"])
        errs = [msg for lvl, msg in plant_levels(probe) if lvl == DiagnosticStatus.ERROR]
        # recovery: a new controller process joins, the plant reports OK and pumps again
        n_rec, n_diag = len(probe.msgs["/eha/pump/applied"]), len(probe.msgs["/diagnostics"])
        restart_node(g, tmp_path, domain, "controller", {"scenario": str(sc), "mode": "realtime"})
        recovered = probe.spin(lambda: nonzero_run(n_rec) and any(
            st.name == "eha/plant" and st.level == DiagnosticStatus.OK
            for m in probe.msgs["/diagnostics"][n_diag:] for st in m.status
            if st.values and dict((kv.key, kv.value) for kv in st.values).get("watchdog") == "ok"), 30.0)
    finally:
        g.stop()
    v = np.array([m.velocity[0] for m in msgs])
    last_nz = int(np.max(np.nonzero(v)[0]))
    assert np.all(v[last_nz + 1:] == 0.0) and len(v) - last_nz > W
    # samples from the controller's last command to the first zero
    k_of = lambda m: (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec) // 1_000_000  # noqa: E731 (stamps are k T, T = 1 ms)
    k_zero = k_of(msgs[last_nz + 1])
    k_cmd = max(k_of(m) for m in cmds)
    # the watchdog counts plant ticks since the last command ARRIVED (under load the controller lags, so
    # its last command may be for a sample well before the plant's): the plant's sample at that moment is
    # the newest applied stamp the probe had when it took the last command
    t_last = t_cmds[-1]
    k_arr = max([k_of(m) for m, t in zip(msgs, t_applied) if t <= t_last] or [k_cmd])
    print(f"\nwatchdog: last command for sample {k_cmd} (plant at about {k_arr} when it came), pump zeroed "
          f"from sample {k_zero} ({k_zero - k_arr} samples after, watchdog_samples = {W}); diagnostics: "
          f"{errs[0]}; recovered: {recovered}")
    assert "watchdog" in errs[0]
    # lower bound from the stamps alone: the plant zeroes no earlier than W - 1 ticks after the last
    # command's sample.  Upper bound against the controller's exit: the pump stops within W ticks of
    # the last command the plant received, which came before the controller was gone; k_exit (the
    # newest applied sample the probe had then) can only lag the plant, so the bound is W plus a
    # generous 250 ticks (0.5 s at 500 Hz) for that lag on a loaded machine.  (The probe's order of
    # arrival of two topics was tried as the reference and is not one: the probe can miss a dying
    # controller's last commands, seen twice in 25 loaded runs.)
    assert k_zero - k_cmd >= W - 1 and k_zero - k_exit <= W + 250, (k_zero, k_cmd, k_arr, k_exit)
    assert recovered, "plant did not report OK / pump again after the controller restarted"
