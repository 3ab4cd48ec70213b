"""The estimator takes its gains from `--params-file config/uio_gains.yaml` and refuses gains that
do not belong to the configuration it runs with."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import rclpy
import yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"


def _env():
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(150 + os.getpid() % 50)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def test_estimator_uses_gains_from_params_file():
    from eha_ftc_ros.nodes.estimator_node import EstimatorNode
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=151, args=["--ros-args", "--params-file", str(CONFIG / "uio_gains.yaml")])
    try:
        node = EstimatorNode(context=ctx)
        want = yaml.safe_load((CONFIG / "uio_gains.yaml").read_text())["estimator"]["ros__parameters"]["gains"]
        assert np.array_equal(node.fe.uio.K.ravel(), np.array(want["K"]))
        assert node.get_parameter("certificate.rho_N").value > 0
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_estimator_refuses_gains_of_another_configuration(tmp_path):
    r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.nodes.estimator_node", "--ros-args",
                        "--params-file", str(CONFIG / "uio_gains_head.yaml")],
                       env=_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "another plant/estimator configuration" in r.stderr


def test_estimator_refuses_tampered_gains(tmp_path):
    doc = yaml.safe_load((CONFIG / "uio_gains.yaml").read_text())
    doc["estimator"]["ros__parameters"]["gains"]["K"][2] *= 1.01
    bad = tmp_path / "tampered.yaml"
    bad.write_text(yaml.safe_dump(doc))
    r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.nodes.estimator_node", "--ros-args",
                        "--params-file", str(bad)], env=_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "edited" in r.stderr
