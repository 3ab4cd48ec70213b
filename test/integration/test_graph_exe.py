"""The composed `graph` executable: any subset of nodes per process, per-node -p overrides,
the nodes keep their names; a mixed deployment ("hardware" + "flight computer" as two graph
processes) runs the lockstep loop to the end with exactly the offline numbers."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from eha_ftc_ros.cli.run_scenario import ask_for_stacks, node_env
from eha_ftc_ros.core import simulate as S
from eha_ftc_ros.nodes.runtime import make_executor
from graph_util import next_domain, temp_scenario

GRAPH = [sys.executable, "-m", "eha_ftc_ros.nodes.graph", "--ros-args"]


def start(args, env, log):
    return subprocess.Popen(GRAPH + args, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(p):
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def stacks_of_the_living(*procs_logs) -> str:
    """The tails of the logs, each process still running first asked for its threads' Python
    stacks (SIGUSR1, runtime.dump_stacks_on_sigusr1): a run that does not end says where it waits."""
    ask_for_stacks([p for p, _ in procs_logs])
    return "\n".join(f"--- {log.name} ---\n" + log.read_text()[-4000:] for _, log in procs_logs)


@pytest.mark.parametrize("intra", ["true", "false"])
def test_mixed_deployment_two_graph_processes(tmp_path, intra):
    """Each process routes its topics: plant -> fault_injector in-process (bus) or by DDS
    (intra_process:=false); everything between the two processes by DDS; bit-exact either way."""
    domain = next_domain()
    sc = temp_scenario(tmp_path, duration_s=1.0)
    env = node_env(domain)
    hw = start(["-p", "nodes:=[plant,fault_injector]", "-p", f"intra_process:={intra}", "-p", f"scenario:={sc}",
                "-p", "plant.wait_for_subscribers:=['/test/go:1']", "-p", f"plant.log_path:={tmp_path / 'plant.npz'}"],
               env, tmp_path / "hw.log")
    fc = start(["-p", "nodes:=[estimator,controller]", "-p", f"intra_process:={intra}", "-p", f"scenario:={sc}", "-p", "controller.ftc_enabled:=false",
                "-p", f"controller.log_path:={tmp_path / 'ctrl.npz'}"], env, tmp_path / "fc.log")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("graph_probe", context=ctx)
    ex = make_executor(ctx)
    ex.add_node(node)
    try:
        want = {"plant", "fault_injector", "estimator", "controller"}
        t_end = time.monotonic() + 90
        names = set()
        # the container node reads its parameters and leaves: node list as with executables (under load
        # the probe's discovery once still listed "graph" beside the four: waited for, not sampled once)
        while not (want <= names and "graph" not in names) and time.monotonic() < t_end and hw.poll() is None \
                and fc.poll() is None:
            ex.spin_once(timeout_sec=0.1)
            names = {n for n, ns in node.get_node_names_and_namespaces() if ns == "/"}
        assert want <= names, (names, (tmp_path / "hw.log").read_text()[-800:], (tmp_path / "fc.log").read_text()[-800:])
        assert "graph" not in names, names
        node.create_subscription(JointState, "/test/go", lambda m: None, 10)
        t_end = time.monotonic() + 120
        while (hw.poll() is None or fc.poll() is None) and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        assert (hw.poll(), fc.poll()) == (0, 0), stacks_of_the_living((hw, tmp_path / "hw.log"), (fc, tmp_path / "fc.log"))
    finally:
        stop(hw)
        stop(fc)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    ref = S.run(S.load_setup(S.Scenario.from_yaml(sc)), False)   # controller.ftc_enabled:=false took effect
    np.testing.assert_array_equal(np.load(tmp_path / "ctrl.npz")["u"], ref.u)
    np.testing.assert_array_equal(np.load(tmp_path / "plant.npz")["x"], ref.x)


def test_services_and_parameters_answer_during_a_composed_lockstep_run(tmp_path):
    """A composed lockstep run keeps its executor busy for the whole run; parameter and node
    services are still answered promptly between batches of deliveries, and the run goes on.
    (With the bus driven by its re-armed kick timer alone, a get_parameters took 1.4 s to forever.)"""
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger
    domain = next_domain()
    sc = temp_scenario(tmp_path, duration_s=600.0)   # longer than the test: the loop runs throughout
    g = start(["-p", f"scenario:={sc}", "-p", "plant.wait_for_subscribers:=['/test/go:1']"], node_env(domain),
              tmp_path / "graph.log")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("service_probe", context=ctx)
    ex = make_executor(ctx)
    ex.add_node(node)
    newest = [-1]

    def on_diag(m):
        for st in m.status:
            if st.name == "eha/plant":
                newest[0] = max(newest[0], int(next(v.value for v in st.values if v.key == "sample")))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    calls = [(GetParameters, f"/{n}/get_parameters", GetParameters.Request(names=["mode"]))
             for n in ("plant", "fault_injector", "estimator", "controller")]
    calls += [(Trigger, "/fault_injector/clear", Trigger.Request())] * 2
    clients = [(node.create_client(t, name), name, req) for t, name, req in calls]
    try:
        for c, name, _ in clients:
            assert c.wait_for_service(timeout_sec=60), (name, (tmp_path / "graph.log").read_text()[-800:])
        node.create_subscription(JointState, "/test/go", lambda m: None, 10)   # the plant starts
        t_end = time.monotonic() + 60
        while newest[0] < 2000 and time.monotonic() < t_end and g.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert newest[0] >= 2000, (newest, (tmp_path / "graph.log").read_text()[-800:])
        waits = []
        for c, name, req in clients:
            k0, t0 = newest[0], time.monotonic()
            f = c.call_async(req)
            while not f.done() and time.monotonic() - t0 < 10:
                ex.spin_once(timeout_sec=0.01)
            waits.append(time.monotonic() - t0)
            assert f.done(), f"{name}: no answer in 10 s while the loop ran (sample {k0} -> {newest[0]})"
            assert waits[-1] < 3.0, f"{name}: answered after {waits[-1]:.2f} s"
        k_calls = newest[0]
        t_end = time.monotonic() + 30
        while newest[0] < k_calls + 2000 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        assert newest[0] >= k_calls + 2000, "the loop stopped after the service calls"
        assert g.poll() is None
        os.kill(g.pid, signal.SIGUSR1)  # where is it? the stack of each thread in its log, and the run goes on
        k_usr1, t_end = newest[0], time.monotonic() + 30
        while newest[0] < k_usr1 + 500 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        assert g.poll() is None and newest[0] >= k_usr1 + 500, (newest, k_usr1)
        dump = (tmp_path / "graph.log").read_text()
        assert "Current thread" in dump and "in spin" in dump and "runtime.py" in dump, dump[-2000:]
        print(f"\n{len(waits)} service calls during the run, answered in {min(waits) * 1e3:.0f}-{max(waits) * 1e3:.0f} ms")
    finally:
        stop(g)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_graph_bad_node_list_and_params_file_are_one_line(tmp_path):
    env = node_env(next_domain())
    r = subprocess.run(GRAPH + ["-p", "nodes:=[plant,wobbler]"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "wobbler" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = subprocess.run(GRAPH + ["-p", "intra_process:=maybe"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "intra_process" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant:\n  ros__parameters: {mode: [unclosed\n")
    for f in (bad, tmp_path / "missing.yaml"):
        r = subprocess.run(GRAPH + ["--params-file", str(f)], env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 1 and str(f) in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.parametrize("args, needle", [
    # both actuators landed in /wing, their loops mixed (watchdog trips, "another node named ...")
    (["-r", "__ns:=/wing", "-p", "actuators:=[left,right]"], "give the whole namespaces in actuators instead: "
                                                            "actuators:=[wing/left,wing/right]"),
    (["-r", "__node:=eha"], "would give every hosted node the name 'eha'"),           # four nodes named /eha
    (["-p", "estimator.mode:=realtime"], "the hosted nodes must run in one mode"),   # a run that never ended
    (["-p", "actuators:=[left_aileron,left_aileron]"], "lists a namespace twice"),   # two sets of nodes, one name
    (["-p", "nodes:=[]"], "parameter nodes is empty"),                               # 'NoneType' object is not iterable
    # ignored without the gains file, while `ros2 param get` showed the value
    (["-p", "estimator.residual_gate.threshold_low:=[-5.0]"], "gains parameter(s) residual_gate.threshold_low set "
                                                              "without gains.K"),
])
def test_graph_start_up_refusals_are_one_line_and_start_nothing(tmp_path, args, needle):
    r = subprocess.run(GRAPH + args, env=node_env(next_domain()), capture_output=True, text=True, timeout=90)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("[INFO]")]  # the nodes being built
    assert r.returncode == 1 and len(lines) == 1 and lines[0].startswith("graph: ") and needle in lines[0], r.stderr


def test_graph_remaps_it_can_give_are_taken():
    from eha_ftc_ros.nodes.graph import check_remaps, global_remaps
    # one node per actuator: /a/p and /b/p are distinct; a node's own remap is no global one
    check_remaps(["--ros-args", "-r", "__node:=p"], ["plant"], ["a", "b"])
    check_remaps(["--ros-args", "-r", "plant:__node:=p", "-r", "__ns:=/wing"], ["plant", "controller"], [])
    assert global_remaps(["--ros-args", "-r", "plant:__ns:=/x", "--remap", "__name:=n"]) == {"__node": "n"}


def test_node_executable_params_file_errors_are_one_line(tmp_path):
    """Issue 8 item 6 / issue 9 item 8: a missing, unreadable or invalid params file is one line."""
    env = node_env(next_domain())
    bad = tmp_path / "bad.yaml"
    bad.write_text("estimator:\n  ros__parameters:\n    gains: {K: [1, 2\n")
    unreadable = tmp_path / "dir.yaml"
    unreadable.mkdir()
    for f in (tmp_path / "missing.yaml", bad, unreadable):
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.nodes.estimator_node", "--ros-args", "--params-file",
                            str(f)], env=env, capture_output=True, text=True, timeout=60)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 1 and len(lines) == 1 and str(f) in lines[0], r.stderr
        print(f"\n{lines[0]}")


NODE_MODULES = {"plant": "eha_ftc_ros.nodes.plant_node", "fault_injector": "eha_ftc_ros.nodes.fault_injector_node",
                "estimator": "eha_ftc_ros.nodes.estimator_node", "controller": "eha_ftc_ros.nodes.controller_node",
                "graph": "eha_ftc_ros.nodes.graph", "live_view": "eha_ftc_ros.bag.live_view"}


def test_node_executables_help_prints_usage_and_starts_nothing(tmp_path):
    """`plant --help` (and -h, and every other node executable): the usage and the module's
    description on stdout, exit 0, at once -- rclpy ignores the flag, so the node used to start
    (the plant waiting for its readers, the graph running a whole lockstep run)."""
    env = node_env(next_domain())
    for name, module in NODE_MODULES.items():
        for flag in ("--help", "-h"):
            t0 = time.monotonic()
            r = subprocess.run([sys.executable, "-m", module, flag], cwd=str(tmp_path), env=env,
                               capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, (name, r.stdout, r.stderr)
            assert r.stdout.startswith(f"usage: {name} [--ros-args"), (name, r.stdout)
            assert "ready" not in r.stdout + r.stderr and r.stderr == "", (name, r.stderr)
            assert time.monotonic() - t0 < 30
    assert list(tmp_path.iterdir()) == []


def test_plant_that_never_ran_reports_no_nan_rate(tmp_path):
    """A plant stopped before its loop started (no readers: what a stalled run leaves) says that no
    sample was completed, instead of "1 samples in nan s: nan steps/s"."""
    env = node_env(next_domain())
    log = tmp_path / "plant.log"
    with open(log, "w") as out:
        p = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.nodes.plant_node", "--ros-args",
                              "-p", f"log_path:={tmp_path / 'plant.npz'}"], env=env, stdout=out,
                             stderr=subprocess.STDOUT, start_new_session=True)
    try:
        t_end = time.monotonic() + 60
        while "ready" not in log.read_text() and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.2)
        time.sleep(0.5)
        os.killpg(p.pid, signal.SIGINT)
        p.wait(30)
    finally:
        stop(p)
    text = log.read_text()
    assert "no sample was completed" in text, text
    assert "nan" not in text, text


READER = """
import sys, time, rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from eha_ftc_ros.nodes.wire import RT_QOS
rclpy.init()
n = Node("killed_reader")
got = []
n.create_subscription(JointState, "/eha/estimate/alpha", got.append, RT_QOS)
t_end = time.monotonic() + 60
while len(got) < 50 and time.monotonic() < t_end:
    rclpy.spin_once(n, timeout_sec=0.1)
print("got", len(got), flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("signals", [1, 2])
def test_ctrl_c_on_a_realtime_graph_with_a_killed_reader_is_a_quiet_end(tmp_path, signals):
    """A reader SIGKILLed (a recorder killed with -9), then Ctrl-C on the realtime graph: rclpy's
    own signal handler used to shut the context down at once, while a timer or a delivery was still
    publishing -- "[FATAL] Exception in 'timers' callback: ... publisher's context is invalid", a
    traceback, a "rejected input", and "Failed to publish log message to rosout" after every later
    line (2 of 3 tries by a reviewer).  Now the loop ends first, on a valid context.  A second
    signal (Ctrl-C twice, or ros2 launch's SIGTERM after its SIGINT) ends the wait for the dead
    reader's acknowledgements at once (it took its whole 2 s)."""
    env = node_env(next_domain())
    log = tmp_path / "graph.log"
    g = start(["-p", "mode:=realtime", "-p", "rate_hz:=500.0"], env, log)
    r = None
    try:
        t_end = time.monotonic() + 60
        while log.read_text().count("ready (") < 4 and time.monotonic() < t_end and g.poll() is None:
            time.sleep(0.2)
        rlog = tmp_path / "reader.log"
        r = subprocess.Popen([sys.executable, "-c", READER], env=env, stdout=open(rlog, "w"),
                             stderr=subprocess.STDOUT, start_new_session=True)
        while "got" not in rlog.read_text() and time.monotonic() < t_end and r.poll() is None:
            time.sleep(0.2)
        assert "got 50" in rlog.read_text(), rlog.read_text()
        os.killpg(r.pid, signal.SIGKILL)
        r.wait()
        time.sleep(0.3)
        os.killpg(g.pid, signal.SIGINT)
        if signals == 2:
            time.sleep(0.2)
            os.killpg(g.pid, signal.SIGTERM)
        assert g.wait(60) == 0
    finally:
        stop(g)
        if r is not None and r.poll() is None:
            os.killpg(r.pid, signal.SIGKILL)
    text = log.read_text()
    for bad in ("FATAL", "Traceback", "context is invalid", "Failed to publish", "rejected input"):
        assert bad not in text, text[-3000:]
    # the killed reader is named, on a valid context, with how long the shutdown waited for it
    waited = float(text.split("not acknowledged by every reader after ")[1].split(" s")[0])
    assert (waited < 1.5) if signals == 2 else (waited >= 1.9), text[-2000:]
