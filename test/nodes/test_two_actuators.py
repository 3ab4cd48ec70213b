"""Two actuators side by side in one process (graph's ``actuators`` = namespaces): a fault
injected on the left one appears on the left one only; each equals its offline run exactly."""
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from eha_ftc_ros.nodes import graph
from eha_ftc_ros.nodes.bus import LocalBus
from eha_ftc_ros.nodes.runtime import attach_bus
from eha_ftc_ros.nodes.runtime import make_executor
from graph_util import Collector, next_domain, temp_scenario
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParametersAtomically
from test_graph_inprocess import BIAS, call, offline, pval

SIDES = ("left_aileron", "right_aileron")


@pytest.mark.parametrize("intra", [False, True], ids=["dds", "bus"])
def test_fault_on_one_actuator_does_not_appear_on_the_other(tmp_path, intra):
    sc = temp_scenario(tmp_path, duration_s=1.0, faults=[])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    over = {n: {"scenario": str(sc)} for n in graph.DEFAULT_NODES}
    over["plant"]["wait_for_subscribers"] = ["/test/go:1"]
    bus = LocalBus() if intra else None   # as the graph executable hosts them (intra_process, default true)
    nodes = [f() for f in graph.factories(graph.DEFAULT_NODES, list(SIDES), over, context=ctx, bus=bus)]
    if bus is not None:
        attach_bus(bus, nodes)
    ex = make_executor(ctx)
    topics = []
    for s in SIDES:
        topics += [(f"/{s}/eha/truth/joint_state", JointState, lambda m: m.position[0]),
                   (f"/{s}/eha/fault/injected/rod_pressure", FluidPressure, lambda m: m.fluid_pressure)]
    col = Collector(ctx, topics)
    client = Node("test_client", context=ctx)
    from diagnostic_msgs.msg import DiagnosticArray
    diag = []   # (stamp s, status name, hardware_id, message) of every /diagnostics status
    client.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diag.extend(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, st.name, st.hardware_id, st.message)
        for st in m.status), 1000)
    for n in nodes + [col.node, client]:
        ex.add_node(n)

    class G:  # what test_graph_inprocess.call needs
        pass
    g = G()
    g.ex = ex
    try:
        assert sorted(n.get_namespace() for n in nodes) == sorted([f"/{s}" for s in SIDES] * 4)
        req = SetParametersAtomically.Request(parameters=[ParameterMsg(name=k.replace("__", "."), value=pval(v))
                                                          for k, v in BIAS.items()])
        r = call(g, client, SetParametersAtomically, "/left_aileron/fault_injector/set_parameters_atomically", req)
        assert r.result.successful, r.result.reason
        client.create_subscription(JointState, "/test/go", lambda m: None, 10)
        t_end = time.monotonic() + 120
        while not all(getattr(n, "done", False) for n in nodes) or any(len(v) < 1001 for v in col.data.values()):
            assert time.monotonic() < t_end, {t: len(v) for t, v in col.data.items()}
            ex.spin_once(timeout_sec=0.1)
    finally:
        for n in nodes + [col.node, client]:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
    t = np.arange(1001) * 1e-3
    inj_l = col.array("/left_aileron/eha/fault/injected/rod_pressure")[1]
    inj_r = col.array("/right_aileron/eha/fault/injected/rod_pressure")[1]
    np.testing.assert_array_equal(inj_l, np.where(t >= 0.5, 6000.0, 0.0))
    np.testing.assert_array_equal(inj_r, 0.0)
    # /diagnostics is one absolute topic: each status says which actuator it is (it used to be
    # 'eha/fault_injector: fault active on rod_pressure' for both, with hardware_id 'eha')
    names = {name for _, name, _, _ in diag}
    assert names == {f"{s}/eha/{n}" for s in SIDES for n in graph.DEFAULT_NODES}, names
    assert {hw for _, _, hw, _ in diag} == {f"{s}/eha" for s in SIDES}
    fi = {s: [(t, m) for t, name, _, m in diag if name == f"{s}/eha/fault_injector"] for s in SIDES}
    assert fi["right_aileron"] and all(m == "no active fault" for _, m in fi["right_aileron"])
    assert [m for t, m in fi["left_aileron"] if t >= 0.5] and \
        all(m == "fault active on rod_pressure" for t, m in fi["left_aileron"] if t >= 0.5)
    clean = offline(sc, True)
    faulty = offline(temp_scenario(tmp_path, duration_s=1.0, name="left", faults=[
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.5, "magnitude": 6000.0}]), True)
    np.testing.assert_array_equal(col.array("/right_aileron/eha/truth/joint_state")[1], clean.x[:, 0])
    np.testing.assert_array_equal(col.array("/left_aileron/eha/truth/joint_state")[1], faulty.x[:, 0])
    print(f"\nleft: fault 6000 Pa from 0.5 s, max |x_left - x_right| = "
          f"{np.max(np.abs(faulty.x[:, 0] - clean.x[:, 0])) * 1e3:.4f} mm; right: no fault, exact")


def test_per_actuator_parameter_reaches_that_actuator_only():
    """graph -p right_aileron.controller.ftc_enabled:=false: the right controller only (it used
    to be ignored without a word); -p controller.ftc_enabled applies to both."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    argv = ["--ros-args", "-p", "right_aileron.controller.ftc_enabled:=false",
            "-p", "controller.estimate_timeout_samples:=33"]
    nodes = [f() for f in graph.factories(["controller"], list(SIDES), graph.node_overrides(argv, SIDES), context=ctx)]
    try:
        got = {n.get_namespace(): (n.get_parameter("ftc_enabled").value, n.get_parameter("estimate_timeout_samples").value)
               for n in nodes}
        assert got == {"/left_aileron": (True, 33), "/right_aileron": (False, 33)}, got
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=ctx)


def test_two_actuators_with_record_write_one_bag_each_with_their_own_topics(tmp_path, monkeypatch):
    """`graph -p actuators:=[left_aileron,right_aileron] -p nodes:=[...,record]` stopped at start:
    both recorders chose the same default bag directory ("refusing to overwrite existing path"),
    and the first recorded only /clock and /diagnostics (its default filter was the absolute /eha/)."""
    from eha_ftc_ros.bag.reader import BagReader
    monkeypatch.chdir(tmp_path)
    sc = temp_scenario(tmp_path, duration_s=0.5, faults=[])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    over = {n: {"scenario": str(sc)} for n in graph.DEFAULT_NODES}
    bus = LocalBus()
    nodes = [f() for f in graph.factories(graph.DEFAULT_NODES + ("record",), list(SIDES), over, context=ctx, bus=bus)]
    attach_bus(bus, nodes)
    ex = make_executor(ctx)
    for n in nodes:
        ex.add_node(n)
    try:
        t_end = time.monotonic() + 120
        while not all(getattr(n, "done", False) for n in nodes if n.get_name() != "recorder"):
            assert time.monotonic() < t_end
            ex.spin_once(timeout_sec=0.1)
    finally:
        for n in nodes:
            getattr(n, "finish", lambda: None)()
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
    bags = sorted((tmp_path / "bags").iterdir())
    assert [b.name.rsplit("_", 2)[-2:] for b in bags] == [["left", "aileron"], ["right", "aileron"]], bags
    for side, b in zip(SIDES, bags):
        counts = BagReader(b).counts()
        own = {t: c for t, c in counts.items() if t.startswith(f"/{side}/eha/")}
        assert own.get(f"/{side}/eha/sensors/all") == 501 and own.get(f"/{side}/eha/pump/command") == 501, counts
        assert not [t for t in counts if t.startswith("/eha/") or (t.endswith("aileron") and side not in t)]
        other = SIDES[1 - SIDES.index(side)]
        assert not [t for t in counts if t.startswith(f"/{other}/")], counts
