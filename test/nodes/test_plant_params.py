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
