"""ament_python package eha_ftc_ros: `colcon build` and `pip install` both work from here."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "eha_ftc_ros"

# Every executable: `ros2 run eha_ftc_ros <name>` and a console script of the same name.
EXECUTABLES = {
    "synthesize_gains": "eha_ftc_ros.cli.synthesize_gains:main",
    "simulate": "eha_ftc_ros.cli.simulate:main",
    "plant": "eha_ftc_ros.nodes.plant_node:main",
    "fault_injector": "eha_ftc_ros.nodes.fault_injector_node:main",
    "estimator": "eha_ftc_ros.nodes.estimator_node:main",
    "controller": "eha_ftc_ros.nodes.controller_node:main",
    "graph": "eha_ftc_ros.nodes.graph:main",
    "run_scenario": "eha_ftc_ros.cli.run_scenario:main",
    "record": "eha_ftc_ros.bag.record_node:main",
    "replay": "eha_ftc_ros.cli.replay:main",
    "analyze": "eha_ftc_ros.cli.analyze:main",
    "bag": "eha_ftc_ros.bag.recover:main",  # bag info / bag recover (like ros2 bag info / reindex)
    "live_view": "eha_ftc_ros.bag.live_view:main",  # Foxglove WebSocket server (like foxglove_bridge)
    "campaign": "eha_ftc_ros.cli.campaign:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + PACKAGE + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + PACKAGE + "/config/campaigns", glob("config/campaigns/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.xml")),
        ("share/" + PACKAGE + "/foxglove", glob("foxglove/*.json")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "pyyaml", "matplotlib", "cvxpy", "clarabel",
                      "numba", "mcap>=1.6",  # 1.6: Writer.flush()
                      "foxglove-sdk>=0.30",  # live_view
                      "dask", "distributed", "pyarrow", "tqdm"],  # campaigns; tqdm: progress bars
    extras_require={
        # ROS 2 Jazzy from PyPI wheels, for machines without a system ROS 2 install.
        "ros-wheels": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces", "ros-jazzy-std-srvs"],
        "test": ["pytest", "hypothesis", "rosbags", "colcon-common-extensions",
                 "mcap-ros2-support",  # only the tests decode with mcap_ros2
                 "websockets"],  # the live_view test's Foxglove client
    },
    zip_safe=True,
    maintainer="eha_ftc_ros maintainers",
    maintainer_email="eha-ftc@example.com",
    description="Fault-tolerant EHA position control through pressure sensors (ROS 2 Jazzy, rclpy)",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
