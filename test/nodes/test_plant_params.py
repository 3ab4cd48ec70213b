"""Plant parameters are ROS parameters `plant.<name>` (description, range), defaulting to
config/eha_params.yaml; overrides change the simulated plant or the model, and the estimator
refuses gains that were not made for its model."""
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[2]


def _node(cls, overrides, domain):
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        return cls(context=ctx, parameter_overrides=overrides), ctx
    except Exception:
        rclpy.shutdown(context=ctx)
        raise


def test_plant_params_declared_with_ranges_and_overridable():
    from eha_ftc_ros.nodes.plant_node import PlantNode
    node, ctx = _node(PlantNode, [Parameter("plant.mass_kg", value=41.0)], 161)
    try:
        d = node.describe_parameter("plant.spring_stiffness_n_per_m")
        assert "spring" in d.description and d.read_only
        assert d.floating_point_range[0].to_value == 1e9
        assert node.get_parameter("plant.spring_stiffness_n_per_m").value == 5000.0  # from eha_params.yaml
        assert node.setup.true_plant.mass_kg == 41.0
        assert node.setup.plant_cfg.plant.mass_kg == 40.0   # the model is unchanged: a mismatch run
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_estimator_refuses_model_its_gains_were_not_made_for():
    from eha_ftc_ros.nodes.estimator_node import EstimatorNode
    with pytest.raises(Exception, match="another plant/estimator configuration"):
        _node(EstimatorNode, [Parameter("plant.mass_kg", value=41.0)], 162)


def test_out_of_range_plant_param_is_refused():
    from eha_ftc_ros.nodes.controller_node import ControllerNode
    with pytest.raises(ValueError, match=r"^parameter plant.mass_kg: -1.0 is outside \[0.001, 100000\]$"):
        _node(ControllerNode, [Parameter("plant.mass_kg", value=-1.0)], 163)


def test_a_realtime_plant_below_its_rate_says_so_and_its_held_sample_0_does_not_flood_diagnostics():
    """rate_hz 20000 in one Python process beside a reader: the timer cannot keep it, each late tick
    skips periods and the simulated time slows. Before, nothing said so (a reviewer measured 759
    samples/s for 1000 Hz); and while the plant held sample 0 (no command yet) it published
    /diagnostics at every tick, since k stayed 0."""
    import time

    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from graph_util import next_domain
    from eha_ftc_ros.nodes.plant_node import PlantNode
    node, ctx = _node(PlantNode, [Parameter("mode", value="realtime"), Parameter("rate_hz", value=20000.0)],
                      next_domain())
    probe = rclpy.create_node("rate_probe", context=ctx)
    got = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: got.extend(
        (st, time.monotonic()) for st in m.status if st.name == "eha/plant"), 1000)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - t0
        r = node.rate
        assert r.behind and r.achieved_hz < 0.99 * 20000.0 and r.missed > 0
        late = [(st, t) for st, t in got if dict((kv.key, kv.value) for kv in st.values)["achieved_rate_hz"] != "nan"]
        assert late, "no status after the first window"
        st = late[-1][0]
        vals = dict((kv.key, kv.value) for kv in st.values)
        assert st.level == st.WARN and "below rate_hz" in st.message, (st.level, st.message)
        assert vals["rate_hz"] == "20000.0" and 0 < float(vals["achieved_rate_hz"]) < 19800 and int(vals["missed_ticks"]) > 0
        ticks = r.ticks
        # one status per 100 re-sends of the held sample 0 (and one at the transition), not one per tick
        assert len(got) <= ticks / 100 + 5, (len(got), ticks)
        print(f"\n{ticks} ticks in {wall:.1f} s ({ticks / wall:.0f}/s, rate_hz 20000): {len(got)} plant statuses, "
              f"'{st.message}'")
    finally:
        ex.shutdown()
        probe.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
