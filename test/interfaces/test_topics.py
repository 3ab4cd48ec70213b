"""interfaces.topics: relative names resolve into a namespace; /diagnostics and /clock stay absolute."""
from eha_ftc_ros.interfaces import topics as TP


def test_resolve_relative_and_absolute():
    assert TP.resolve(TP.SENSORS_ALL) == "/eha/sensors/all"
    assert TP.resolve(TP.SENSORS_ALL, "/left_aileron") == "/left_aileron/eha/sensors/all"
    assert TP.resolve(TP.DIAGNOSTICS, "/left_aileron") == "/diagnostics"
    assert TP.resolve(TP.CLOCK, "left_aileron/") == "/clock"


def test_graph_topics_unique_and_typed():
    T = TP.graph_topics(("rod_pressure",))
    names = [t.name for t in T]
    assert len(names) == len(set(names))
    assert all(not t.name.startswith("/") for t in T if t.role in ("hot", "on_demand"))
    assert {t.name for t in T if t.role == "hot"} == {TP.RAW_ALL, TP.SENSORS_ALL, TP.PUMP_COMMAND, TP.ESTIMATE_ALPHA}
    assert all(t.type.count("/") == 2 for t in T)


def test_graph_per_node_overrides():
    """graph's -p NODE.param:=value: to that node only; plant.<physical field> stays global."""
    from eha_ftc_ros.nodes.graph import node_overrides
    o = node_overrides(["--ros-args", "-p", "controller.ftc_enabled:=false", "-p", "plant.mass_kg:=41.0",
                        "-p", "plant.rate_hz:=500", "-p", "mode:=realtime", "-p", "recorder.output:=b",
                        "-p", "plant.wait_for_subscribers:=['/go:1']", "--params-file", "x.yaml"])
    assert o == {"controller": {"ftc_enabled": False}, "plant": {"rate_hz": 500, "wait_for_subscribers": ["/go:1"]},
                 "record": {"output": "b"}}


def test_graph_per_actuator_overrides():
    """-p ACTUATOR.NODE.param:=value: that node of one actuator (it used to be ignored without a
    word); a prefix that is not an actuator is an error, not silence."""
    import pytest

    from eha_ftc_ros.nodes.graph import node_overrides
    argv = ["--ros-args", "-p", "right_aileron.controller.ftc_enabled:=false", "-p", "controller.ftc_enabled:=true",
            "-p", "left_aileron.plant.rate_hz:=250.0", "-p", "faults.rod_pressure.kind:=bias"]
    o = node_overrides(argv, ["left_aileron", "right_aileron"])
    assert o == {("right_aileron", "controller"): {"ftc_enabled": False}, "controller": {"ftc_enabled": True},
                 ("left_aileron", "plant"): {"rate_hz": 250.0}}
    with pytest.raises(ValueError, match="'righ_aileron' is not one of the actuators"):
        node_overrides(["-p", "righ_aileron.controller.ftc_enabled:=false"], ["left_aileron", "right_aileron"])
    with pytest.raises(ValueError, match="none"):
        node_overrides(["-p", "right_aileron.controller.ftc_enabled:=false"])
