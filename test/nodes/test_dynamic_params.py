"""Issue 8 item 1: every parameter is either dynamic and takes effect (ftc_enabled,
watchdog_samples, diagnostics_period_samples, the liveness timeouts) or read-only and refused,
through the same set_parameters service `ros2 param set` uses."""
import time

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node

from graph_util import Graph, temp_scenario
from test_graph_inprocess import call, pval


def param_set(g, node, target, **params):
    req = SetParameters.Request(parameters=[ParameterMsg(name=k, value=pval(v)) for k, v in params.items()])
    return call(g, node, SetParameters, f"/{target}/set_parameters", req).results


def test_dynamic_parameters_take_effect_and_read_only_ones_are_refused(tmp_path):
    sc = temp_scenario(tmp_path, duration_s=600.0, faults=[])
    rt = {"mode": "realtime"}
    g = Graph(sc, extra_params={"plant": {**rt, "rate_hz": 250.0}, "estimator": rt, "controller": rt,
                                "fault_injector": rt})
    try:
        cli = Node("param_client", context=g.ctx)
        g.ex.add_node(cli)
        plant, ctrl, est = g.nodes["plant"], g.nodes["controller"], g.nodes["estimator"]
        g.spin_until(lambda: plant.closed and plant.k > 50, 30.0)
        r = param_set(g, cli, "controller", ftc_enabled=False, estimate_timeout_samples=33)
        assert all(x.successful for x in r), [x.reason for x in r]
        assert ctrl.ftc is False and ctrl.ctrl.ftc_enabled is False and ctrl.silent.limit_samples == 33
        r = param_set(g, cli, "plant", watchdog_samples=7, diagnostics_period_samples=10)
        assert all(x.successful for x in r), [x.reason for x in r]
        assert plant.watchdog.limit_samples == 7 and plant.p["diagnostics_period_samples"] == 10
        r = param_set(g, cli, "estimator", input_timeout_samples=99)
        assert r[0].successful and est.silent.limit_samples == 99
        for target, name, value in [("controller", "mode", "lockstep"), ("plant", "rate_hz", 10.0),
                                    ("estimator", "scenario", "x.yaml"), ("plant", "plant.mass_kg", 1.0)]:
            r = param_set(g, cli, target, **{name: value})
            assert not r[0].successful and "read-only" in r[0].reason, (target, name, r[0].reason)
        r = param_set(g, cli, "plant", watchdog_samples=0)      # outside its range: refused, unchanged
        assert not r[0].successful and plant.watchdog.limit_samples == 7
        r = param_set(g, cli, "controller", ftc_enabled=True)
        assert r[0].successful and ctrl.ctrl.ftc_enabled is True
        k = plant.k   # the plant publishes /clock: on sim time its timer waited for it (the loop froze)
        r = param_set(g, cli, "plant", use_sim_time=True)
        assert not r[0].successful and "source of /clock" in r[0].reason
        assert plant.get_parameter("use_sim_time").value is False and not plant.get_clock().ros_time_is_active
        assert param_set(g, cli, "estimator", use_sim_time=True)[0].successful   # a follower may
        g.spin_until(lambda: plant.k > k + 50, 10.0)
        t_end = time.monotonic() + 0.5
        g.spin_until(lambda: time.monotonic() > t_end, 5.0)
        assert not plant.watchdog.tripped
    finally:
        g.close()
