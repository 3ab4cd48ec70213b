"""Parameters given at start (``-p``, ``--params-file``) as a ROS user gives them: the fault
injector's ``faults.*`` are validated and applied from sample 0, and a file written by
``ros2 param dump`` (``null`` for a typed parameter without a value) starts the node again."""
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from eha_ftc_ros.core import simulate as S
from eha_ftc_ros.core.params import ConfigError
from eha_ftc_ros.nodes.fault_injector_node import FaultInjectorNode
from graph_util import REPO, Graph, next_domain, temp_scenario

BIAS = {"faults.rod_pressure.kind": "bias", "faults.rod_pressure.magnitude": 6000.0,
        "faults.rod_pressure.onset_s": 0.5}


def test_faults_given_at_start_are_applied_exactly_as_the_same_fault_in_the_scenario(tmp_path):
    """`-p faults.rod_pressure.kind:=bias -p ...magnitude:=6000.0` used to set the parameters
    (`ros2 param get` read 'bias') while no fault was injected at all."""
    sc = temp_scenario(tmp_path, duration_s=1.0, faults=[])
    g = Graph(sc, extra_params={"fault_injector": BIAS})
    try:
        fi = g.nodes["fault_injector"]
        assert fi.get_parameter("faults.rod_pressure.kind").value == "bias"
        g.spin_until(g.done, 120.0)
        injected = (fi.L_y - fi.L_h)[:, 2]
        x = g.nodes["plant"].L_x
    finally:
        g.close()
    sc_yaml = temp_scenario(tmp_path, duration_s=1.0, name="yaml_fault",
                            faults=[{"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.5, "magnitude": 6000.0}])
    ref = S.run(S.load_setup(S.Scenario.from_yaml(sc_yaml)), True)
    np.testing.assert_array_equal(injected, np.where(ref.t >= 0.5, 6000.0, 0.0))
    np.testing.assert_array_equal(x, ref.x)


def _start(overrides, args=None):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain(), args=args)
    node = None
    try:
        node = FaultInjectorNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        return {s: (f.spec if f is not None else None) for s, f in node.param_faults.items()}, \
            {n: node.get_parameter(n).value for n in ("faults.rod_pressure.magnitude", "faults.rod_pressure.name")}
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("overrides, words", [
    ({"faults.rod_pressure.kind": "bogus"}, ["faults.rod_pressure.kind", "unknown kind"]),
    ({"faults.flow.kind": "bias"}, ["unknown sensor 'flow'"]),
    ({"faults.rod_pressure.gainz": 2.0}, ["unknown fault field 'gainz'"]),
    ({"faults.rod_pressure.magnitude": "abc"}, ["expected a double, got a string"]),
    ({"faults.rod_pressure.kind": "bias"}, ["missing required field 'magnitude'"]),
    # a name left 'None' (as a dump writes an unset one) named the fault 'None' in the error
    ({"faults.rod_pressure.kind": "bias", "faults.rod_pressure.name": "None"},
     ["fault 'rod_pressure_bias': missing required field 'magnitude'"]),
    ({**BIAS, "faults.rod_pressure.magnitude": 1e12}, ["faults.rod_pressure.magnitude"]),
    ({**BIAS, "injection_enabled": False}, ["faults given at start", "injection_enabled is false"]),
])
def test_bad_faults_given_at_start_stop_the_node_with_the_reason(overrides, words):
    """They used to be accepted without a word (kind 'bogus' ran; an unknown sensor was ignored)."""
    with pytest.raises(ConfigError) as err:
        _start(overrides)
    for w in words:
        assert w in str(err.value), str(err.value)


def test_an_integer_for_a_double_field_at_start_is_taken_as_at_run_time():
    faults, vals = _start({"faults.rod_pressure.kind": "bias", "faults.rod_pressure.magnitude": 6000})
    assert faults["rod_pressure"]["magnitude"] == 6000.0 and vals["faults.rod_pressure.magnitude"] == 6000.0


def _dump(node) -> dict:
    """What `ros2 param dump /NODE` writes: every parameter nested by its dots, None (YAML null)
    for one without a value."""
    out = {}
    for name in sorted(node._parameters):
        *path, leaf = name.split(".")
        tgt = out
        for part in path:
            tgt = tgt.setdefault(part, {})
        v = node.get_parameter(name).value
        tgt[leaf] = list(v) if hasattr(v, "tolist") or isinstance(v, tuple) else v
    return {f"/{node.get_name()}": {"ros__parameters": out}}


@pytest.mark.parametrize("cls_path", ["eha_ftc_ros.nodes.fault_injector_node:FaultInjectorNode",
                                      "eha_ftc_ros.nodes.estimator_node:EstimatorNode"])
def test_a_params_file_written_by_param_dump_starts_the_node_again(tmp_path, cls_path):
    """`ros2 param dump /fault_injector > f.yaml` writes `null` for every unset field (the
    estimator: for every gains parameter when the gains came from config_dir); rcl reads it back
    as the string 'null', and `--params-file f.yaml` stopped the node ("Trying to set parameter
    'faults.position.onset_s' to 'null' of type 'STRING', expecting type 'DOUBLE'")."""
    import importlib

    import yaml
    mod, cls = cls_path.split(":")
    cls = getattr(importlib.import_module(mod), cls)

    def build(args=None):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=next_domain(), args=args)
        return ctx, cls(context=ctx)
    ctx, node = build()
    try:
        doc = _dump(node)
        before = {n: node.get_parameter(n).value for n in node._parameters}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    f = tmp_path / "dump.yaml"
    f.write_text(yaml.safe_dump(doc))
    assert ": null" in f.read_text()
    ctx, node = build(["--ros-args", "--params-file", str(f)])
    try:
        after = {n: node.get_parameter(n).value for n in node._parameters}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    norm = lambda d: {k: (list(v) if hasattr(v, "tolist") or isinstance(v, tuple) else v) for k, v in d.items()}  # noqa: E731
    assert norm(after) == norm(before)


@pytest.mark.parametrize("entry, words", [("foo:x", ["'foo:x' is not 'topic:count'"]),
                                          ("/a:-1", ["is not 'topic:count'"]), (":3", ["is not 'topic:count'"]),
                                          ("a b:1", ["'a b' is not a topic name"])])
def test_a_malformed_wait_for_subscribers_entry_stops_the_plant_at_start(tmp_path, entry, words):
    """`-p "wait_for_subscribers:=['foo:x']"` used to start a lockstep plant that waited for ever:
    the entry raised in its start timer at every tick, without a word."""
    msg = _plant_start_error(tmp_path, "wait_for_subscribers", [entry])
    for w in words:
        assert w in msg, msg


def _plant_start_error(tmp_path, name, value) -> str:
    """The ValueError a lockstep plant started with ``-p name:=value`` stops with (its text)."""
    from eha_ftc_ros.nodes.plant_node import PlantNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    try:
        with pytest.raises(ValueError) as err:
            PlantNode(context=ctx, parameter_overrides=[
                Parameter("scenario", value=str(temp_scenario(tmp_path, duration_s=0.1, faults=[]))),
                Parameter(name, value=value)])
        return str(err.value)
    finally:
        rclpy.try_shutdown(context=ctx)


def test_wait_for_subscribers_topic_alone_means_one_subscriber():
    from eha_ftc_ros.nodes.params import subscriber_counts
    assert subscriber_counts(["", "/a:2", "/b", "/c:0"]) == [("/a", 2), ("/b", 1), ("/c", 0)]


def test_a_refused_array_is_shown_as_the_user_wrote_it():
    """`ros2 param set /fault_injector faults.rod_pressure.points [1.0,2.0,3.0]` answered
    "faults.rod_pressure.points = array('d', [1.0, 2.0, 3.0]): ..." (rclpy's array type)."""
    import array

    from eha_ftc_ros.nodes import fault_params as FP
    with pytest.raises(ConfigError) as err:
        FP.parse_request([("faults.rod_pressure.points", array.array("d", [1.0, 2.0, 3.0]), False)], True)
    assert str(err.value).startswith("faults.rod_pressure.points = [1.0, 2.0, 3.0]: points must be a flat list"), \
        str(err.value)


def _run_exe(module, ros_args, timeout=120):
    import os
    import subprocess
    import sys
    env = {**os.environ, "ROS_DOMAIN_ID": str(next_domain()), "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", module, "--ros-args", *ros_args], env=env, cwd=str(REPO),
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("module, args, words", [
    ("eha_ftc_ros.nodes.graph", ["-p", "controller.ftc_enable:=false"],
     ["parameter controller.ftc_enable (-p): no node here declares it", "did you mean ftc_enabled?"]),
    ("eha_ftc_ros.nodes.graph", ["-p", "contrller.ftc_enabled:=false"], ["parameter contrller.ftc_enabled"]),
    ("eha_ftc_ros.nodes.graph", ["-p", "nodes:=[estimator,controller]", "-p", "plant.rate_hz:=100.0"],
     ["parameter plant.rate_hz", "(/controller, /estimator)"]),
    ("eha_ftc_ros.nodes.controller_node", ["-p", "ftc_enable:=false"], ["controller: parameter ftc_enable"]),
])
def test_a_parameter_no_node_declares_stops_the_start_with_one_line(tmp_path, module, args, words):
    """`graph --ros-args -p controller.ftc_enable:=false` (a typo) ran the paper scenario with FTC
    on: rcl hands an undeclared parameter to no node, without a word."""
    sc = temp_scenario(tmp_path, duration_s=0.05, faults=[])
    r = _run_exe(module, ["-p", f"scenario:={sc}", *args])
    prog = "graph" if module.endswith("graph") else "controller"
    err = [ln for ln in r.stderr.splitlines() if ln.startswith(prog + ": ")]   # (node logs follow it)
    print(f"\nexit {r.returncode}: {err}")
    assert r.returncode == 1 and len(err) == 1 and all(w in err[0] for w in words), (r.returncode, r.stderr[-2000:])


def test_a_start_up_error_of_the_graph_leaves_no_bag_and_no_log(tmp_path):
    """A graph with the recorder that stops at start (a -p typo) used to leave an empty bag
    (metadata.yaml + an .mcap of 0 messages) and every node's log_path .npz: the same command,
    fixed, was then refused ("refusing to overwrite existing path"), and the plant reported "the
    loop never started (its readers ... were never all matched)" for a run that never began."""
    sc = temp_scenario(tmp_path, duration_s=0.05, faults=[])
    out = tmp_path / "out"
    r = _run_exe("eha_ftc_ros.nodes.graph", [
        "-p", f"scenario:={sc}", "-p", "nodes:=[plant,fault_injector,estimator,controller,record]",
        "-p", f"recorder.output:={out / 'bags' / 'run1'}", "-p", f"log_path:={out / 'log.npz'}",
        "-p", "controller.ftc_enable:=false"])
    assert r.returncode == 1 and "did you mean ftc_enabled?" in r.stderr, r.stderr[-2000:]
    assert not out.exists(), sorted(str(p.relative_to(tmp_path)) for p in out.rglob("*"))
    assert "loop never started" not in r.stderr, r.stderr[-2000:]


def test_parameters_the_hosted_nodes_declare_start_the_graph(tmp_path):
    sc = temp_scenario(tmp_path, duration_s=0.05, faults=[])
    r = _run_exe("eha_ftc_ros.nodes.graph", [
        "-p", f"scenario:={sc}", "-p", "controller.ftc_enabled:=false", "-p", "plant.mass_kg:=40.0",
        "-p", "faults.rod_pressure.magnitude:=1.0", "-p", "diagnostics_period_samples:=10",
        "-p", "intra_process:=true", "-p", "use_sim_time:=false"])
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.parametrize("name, value, line", [
    ("rate_hz", 0.0, "parameter rate_hz: 0.0 is outside [1, 20000]"),
    ("rate_hz", "abc", "parameter rate_hz: 'abc' is a string, expected a double"),
    ("watchdog_samples", 0, "parameter watchdog_samples: 0 is outside [1, 100000]"),
    ("watchdog_samples", 2.5, "parameter watchdog_samples: '2.5' is a double, expected an integer")])
def test_a_start_value_its_descriptor_refuses_is_one_line_that_names_it(tmp_path, name, value, line):
    """`plant --ros-args -p rate_hz:=0.0` said "Invalid parameter value (0.0) for parameter.
    Reason: Parameter rate_hz out of range Min: 1.0, Max: 20000.0, value: 0.0: rate_hz"."""
    assert _plant_start_error(tmp_path, name, value) == line
