"""The four nodes on one executor: lockstep exactness against simulate.run(), fault injection
through the real parameter service, bad requests."""
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from eha_ftc_ros.core import simulate as S
from graph_util import Collector, Graph, temp_scenario

POS = ("/eha/truth/joint_state", JointState, lambda m: m.position[0])
FHAT = ("/eha/estimate/fault/rod_pressure", FluidPressure, lambda m: m.fluid_pressure)
INJ = ("/eha/fault/injected/rod_pressure", FluidPressure, lambda m: m.fluid_pressure)
REF = ("/eha/reference", JointState, lambda m: m.position[0])
ALPHA = ("/eha/estimate/alpha", JointState, lambda m: m.position[0])


def offline(scenario, ftc):
    return S.run(S.load_setup(S.Scenario.from_yaml(scenario)), ftc)


def run_graph(scenario, ftc=True, topics=(POS,), before_start=None, timeout=60.0):
    """Run the in-process graph; ``before_start(graph, client_node)`` runs before sample 0."""
    gate = "/test/go"
    col = {}
    g = Graph(scenario, ftc=ftc, extra_params={"plant": {"wait_for_subscribers": [f"{gate}:1"]}},
              extra_nodes=[lambda ctx: col.setdefault("c", Collector(ctx, list(topics)))])
    try:
        client = Node("test_client", context=g.ctx)
        g.ex.add_node(client)
        if before_start is not None:
            before_start(g, client)
        client.create_subscription(JointState, gate, lambda m: None, 10)
        t0 = time.monotonic()
        g.spin_until(g.done, timeout)
        wall = time.monotonic() - t0
        n = g.nodes["plant"].n
        # the last samples may still be in flight to the collector
        g.spin_until(lambda: all(len(v) >= n for v in col["c"].data.values()), 10.0)
        return col["c"], wall
    finally:
        g.close()


def call(g, node, srv_type, name, req, timeout=10.0):
    cli = node.create_client(srv_type, name)
    t_end = time.monotonic() + timeout
    while not cli.service_is_ready():
        assert time.monotonic() < t_end, f"service {name} not available"
        g.ex.spin_once(timeout_sec=0.05)
    fut = cli.call_async(req)
    while not fut.done():
        assert time.monotonic() < t_end, f"service {name} did not answer"
        g.ex.spin_once(timeout_sec=0.05)
    node.destroy_client(cli)
    return fut.result()


def pval(v):
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


def set_atomically(g, node, **params):
    req = SetParametersAtomically.Request(parameters=[ParameterMsg(name=k.replace("__", "."), value=pval(v))
                                                      for k, v in params.items()])
    return call(g, node, SetParametersAtomically, "/fault_injector/set_parameters_atomically", req).result


def test_lockstep_matches_simulate_exactly(tmp_path):
    sc = temp_scenario(tmp_path, duration_s=2.0)
    col, wall = run_graph(sc, ftc=True, topics=(POS, FHAT, REF, ALPHA))
    ref = offline(sc, True)
    n = len(ref.t)
    stamps, x = col.array(POS[0])
    assert len(x) == n
    np.testing.assert_array_equal(stamps, np.arange(n) * 1_000_000)
    rel = np.max(np.abs(x - ref.x[:, 0]) / np.maximum(np.abs(ref.x[:, 0]), 1e-12))
    print(f"\n{n} samples in {wall:.2f} s ({n / wall:.0f} steps/s in-process), max rel diff x = {rel:.3g}")
    assert rel <= 1e-12
    np.testing.assert_allclose(col.array(FHAT[0])[1], ref.fhat[:, 0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(col.array(REF[0])[1], ref.x_ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(col.array(ALPHA[0])[1], ref.alpha[:, 0], rtol=1e-12, atol=0)


BIAS = dict(faults__rod_pressure__kind="bias", faults__rod_pressure__magnitude=6000.0,
            faults__rod_pressure__onset_s=0.5)


@pytest.mark.parametrize("ftc", [False, True])
def test_injected_fault_equals_scenario_fault(tmp_path, ftc):
    """A bias injected by a parameter-service call gives exactly the run of the same fault in YAML."""
    sc = temp_scenario(tmp_path, duration_s=2.0, faults=[])

    def inject(g, node):
        r = set_atomically(g, node, **BIAS)
        assert r.successful, r.reason
    col, _ = run_graph(sc, ftc=ftc, topics=(POS, FHAT, INJ, REF), before_start=inject)
    sc_yaml = temp_scenario(tmp_path, duration_s=2.0, name="yaml_fault",
                            faults=[{"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.5, "magnitude": 6000.0}])
    ref = offline(sc_yaml, ftc)
    t = ref.t
    x = col.array(POS[0])[1]
    inj = col.array(INJ[0])[1]
    fhat = col.array(FHAT[0])[1]
    np.testing.assert_array_equal(inj, np.where(t >= 0.5, 6000.0, 0.0))
    np.testing.assert_allclose(x, ref.x[:, 0], rtol=1e-12, atol=0)
    after = t >= 0.7
    track = float(np.max(np.abs(fhat[after] - 6000.0)))
    err = x - col.array(REF[0])[1]
    rms = float(np.sqrt(np.mean(err[t >= 0.5] ** 2)))
    print(f"\nftc={ftc}: fault estimate within {track:.1f} Pa of 6000 Pa after 0.2 s; rms position error "
          f"during the fault {rms * 1e3:.4f} mm")
    assert track < 600.0
    if ftc:
        # the no-FTC number offline (the graph is exact): it came from pytest's cache, which fails
        # under -p no:cacheprovider ('Config' object has no attribute 'cache') and could be stale
        r0 = offline(sc_yaml, False)
        rms_off = float(np.sqrt(np.mean((r0.x[:, 0] - r0.x_ref)[t >= 0.5] ** 2)))
        print(f"compensation: rms {rms_off * 1e3:.4f} mm -> {rms * 1e3:.4f} mm")
        assert rms < 0.5 * rms_off


def test_bad_requests_rejected_and_change_nothing(tmp_path):
    sc = temp_scenario(tmp_path, duration_s=0.3, faults=[])
    seen = {}

    def bad(g, node):
        cases = {
            "unknown sensor": dict(faults__pitot__kind="bias", faults__pitot__magnitude=1.0),
            "unknown kind": dict(faults__rod_pressure__kind="wobble"),
            "nan": dict(faults__rod_pressure__kind="bias", faults__rod_pressure__magnitude=float("nan")),
            "inf": dict(faults__rod_pressure__kind="bias", faults__rod_pressure__magnitude=float("inf")),
            "negative duration": dict(faults__rod_pressure__kind="bias", faults__rod_pressure__magnitude=1.0,
                                      faults__rod_pressure__duration_s=-1.0),
            "missing field": dict(faults__rod_pressure__kind="gain"),
            "wrong type": dict(faults__rod_pressure__kind="bias", faults__rod_pressure__magnitude="lots"),
        }
        for what, params in cases.items():
            r = set_atomically(g, node, **params)
            seen[what] = r.reason
            assert not r.successful, what
            assert r.reason, what
        r = set_atomically(g, node, injection_enabled=False)
        assert r.successful, r.reason
        r = set_atomically(g, node, **BIAS)
        assert not r.successful and "disabled" in r.reason
        seen["injection disabled"] = r.reason
        res = call(g, node, Trigger, "/fault_injector/clear", Trigger.Request())
        assert res.success, res.message          # removing faults is always possible (#8 item 4)
        res = call(g, node, Trigger, "/fault_injector/start_scenario", Trigger.Request())
        assert not res.success
        got = call(g, node, GetParameters, "/fault_injector/get_parameters", GetParameters.Request(
            names=["faults.rod_pressure.kind", "faults.rod_pressure.magnitude", "faults.rod_pressure.duration_s"]))
        assert got.values[0].string_value == ""
        assert got.values[1].type == ParameterType.PARAMETER_NOT_SET
        assert got.values[2].type == ParameterType.PARAMETER_NOT_SET
        inj = g.nodes["fault_injector"]   # disabling and ~/clear only ever schedule removals
        assert len(inj.faults) == 0 and all(f is None for f in inj.pending.values())

    col, _ = run_graph(sc, ftc=True, topics=(POS, INJ), before_start=bad)
    print("\n" + "\n".join(f"{k}: {v}" for k, v in seen.items()))
    assert "pitot" in seen["unknown sensor"]
    assert "nan" in seen["nan"].lower()
    assert "duration_s" in seen["negative duration"]
    assert np.all(col.array(INJ[0])[1] == 0.0)
    np.testing.assert_array_equal(col.array(POS[0])[1], offline(sc, True).x[:, 0])


def test_scenario_faults_is_checked_when_set_and_never_blocks(tmp_path):
    """scenario_faults is checked when set: a missing file, a directory, a FIFO (its read blocked
    the node's only thread: every node of the process fell silent), a file too big to be a
    faults file and a malformed one are refused with one line and change nothing; a file
    swapped for a FIFO after it was accepted is refused by ~/start_scenario at once."""
    import os
    sc = temp_scenario(tmp_path, duration_s=0.3)
    good = tmp_path / "good.yaml"
    good.write_text("faults:\n  - {kind: bias, sensor: rod_pressure, onset_s: 0.0, magnitude: 1000.0}\n")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * 100_000 + "\n")   # 100 kB: more than 64 KiB (1 MB used to be accepted)
    bad = tmp_path / "bad.yaml"
    bad.write_text("faults: [unclosed\n")
    deep = tmp_path / "deep.yaml"     # 40 kB nested 20000 deep: RecursionError out of the parameter
    deep.write_text("faults: " + "[" * 20000 + "]" * 20000 + "\n")   # callback stopped the process
    seen = {}

    def check(g, node):
        for label, path in (("missing", tmp_path / "nope.yaml"), ("directory", tmp_path), ("fifo", fifo),
                            ("big", big), ("malformed", bad), ("deep", deep)):
            t0 = time.monotonic()
            r = set_atomically(g, node, scenario_faults=str(path))
            seen[label] = (r.successful, r.reason, time.monotonic() - t0)
        got = call(g, node, GetParameters, "/fault_injector/get_parameters",
                   GetParameters.Request(names=["scenario_faults"]))
        seen["value after"] = got.values[0].string_value
        assert set_atomically(g, node, scenario_faults=str(good)).successful
        good.rename(tmp_path / "moved.yaml")
        os.mkfifo(good)
        t0 = time.monotonic()
        res = call(g, node, Trigger, "/fault_injector/start_scenario", Trigger.Request())
        seen["swapped"] = (res.success, res.message, time.monotonic() - t0)
        good.unlink()
        good.write_text(deep.read_text())
        res = call(g, node, Trigger, "/fault_injector/start_scenario", Trigger.Request())
        seen["swapped deep"] = (res.success, res.message, 0.0)

    run_graph(sc, before_start=check)
    print("\n" + "\n".join(f"{k}: {v}" for k, v in seen.items()))
    for label in ("missing", "directory", "fifo", "big", "malformed", "swapped", "deep", "swapped deep"):
        ok, why, dt = seen[label]
        assert not ok and why and "\n" not in why and dt < 5.0, (label, why, dt)
    assert "not found" in seen["missing"][1] and "not a regular file" in seen["fifo"][1]
    assert "not a regular file" in seen["directory"][1] and "bytes" in seen["big"][1]
    assert "YAML" in seen["malformed"][1] and "not a regular file" in seen["swapped"][1]
    assert "nested too deeply" in seen["deep"][1] and "nested too deeply" in seen["swapped deep"][1]
    assert seen["value after"] == ""


def test_clear_and_start_scenario(tmp_path):
    """~/start_scenario starts the scenario's faults now (onsets relative), ~/clear removes them."""
    sc = temp_scenario(tmp_path, duration_s=0.4, faults=[{"kind": "bias", "sensor": "rod_pressure",
                                                          "onset_s": 0.1, "magnitude": 1000.0}])

    def start(g, node):
        inj = g.nodes["fault_injector"]
        inj.scenario_list, inj.faults = [], type(inj.faults)()   # as in realtime: no faults at start
        res = call(g, node, Trigger, "/fault_injector/start_scenario", Trigger.Request())
        assert res.success, res.message
        r = set_atomically(g, node, faults__head_pressure__kind="ramp", faults__head_pressure__rate=100.0,
                           faults__head_pressure__onset_s=0.2)
        assert r.successful, r.reason

    col, _ = run_graph(sc, topics=(INJ, ("/eha/fault/injected/head_pressure", FluidPressure,
                                         lambda m: m.fluid_pressure)), before_start=start)
    inj = col.array(INJ[0])[1]
    t = np.arange(len(inj)) * 1e-3
    np.testing.assert_array_equal(inj, np.where(t >= 0.1, 1000.0, 0.0))
    head = col.array("/eha/fault/injected/head_pressure")[1]
    assert head[t < 0.2].max() == 0.0 and head[-1] == pytest.approx(100.0 * 0.2, rel=1e-6)
