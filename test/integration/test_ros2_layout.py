"""colcon build into a temp prefix: every executable is where `ros2 run` looks, and the plant
started from the install publishes."""
import ast
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graph_util import next_domain, temp_scenario

REPO = Path(__file__).resolve().parents[2]


def executables():
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "EXECUTABLES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("no EXECUTABLES in setup.py")


@pytest.mark.skipif(shutil.which("colcon") is None, reason="colcon not installed")
def test_colcon_install_layout_and_plant_runs(tmp_path):
    env = os.environ.copy()
    r = subprocess.run(["colcon", "build", "--base-paths", str(REPO), "--build-base", str(tmp_path / "build"),
                        "--install-base", str(tmp_path / "install")], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    prefix = tmp_path / "install" / "eha_ftc_ros"
    venv = os.environ.get("VIRTUAL_ENV", sys.prefix)
    code = ("from ament_index_python.packages import get_package_prefix;"
            "print(get_package_prefix('eha_ftc_ros'))")
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), venv])
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()) == prefix
    for exe in executables():
        assert (prefix / "lib" / "eha_ftc_ros" / exe).is_file(), exe
    site = next(prefix.glob("lib/python3*/site-packages"))
    env["PYTHONPATH"] = str(site)
    env["ROS_DOMAIN_ID"] = str(next_domain())
    sc = temp_scenario(tmp_path, duration_s=1.0)
    plant = subprocess.Popen([str(prefix / "lib" / "eha_ftc_ros" / "plant"), "--ros-args", "-p", f"scenario:={sc}"],
                             env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    try:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from sensor_msgs.msg import FluidPressure
        from eha_ftc_ros.nodes import common as c
        ctx = Context()
        rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        node = Node("layout_probe", context=ctx)
        got = []
        node.create_subscription(FluidPressure, "/eha/sensors/raw/rod_pressure", got.append, c.QOS)
        # the plant publishes sample 0 once the fault injector / controller are there: stand in for them
        node.create_subscription(FluidPressure, "/eha/sensors/raw/head_pressure", lambda m: None, c.QOS)
        from sensor_msgs.msg import JointState
        node.create_subscription(JointState, "/eha/sensors/raw/position", lambda m: None, c.QOS)
        node.create_publisher(JointState, "/eha/pump/command", c.QOS)
        ex = c.make_executor(ctx)
        ex.add_node(node)
        t_end = time.monotonic() + 30
        while not got and time.monotonic() < t_end and plant.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert got, "plant from the install published nothing"
        assert got[0].header.stamp.sec == 0 and got[0].header.stamp.nanosec == 0
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    finally:
        if plant.poll() is None:
            os.killpg(plant.pid, signal.SIGTERM)
        try:
            plant.wait(5)
        except subprocess.TimeoutExpired:
            os.killpg(plant.pid, signal.SIGKILL)
            plant.wait()
        log = plant.stdout.read()
    assert "plant: scenario" in log, log
