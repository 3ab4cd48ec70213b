"""A second node with a hosted node's name in the same domain (ROS 2 does not refuse it: the two
then mix their messages and split the parameter requests) is reported: an ERROR log line once and
ERROR diagnostics while it lasts; cleared when it is gone."""
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from eha_ftc_ros.nodes.runtime import name_clash
from graph_util import Graph, temp_scenario


def wait(g, nodes, want, timeout=15.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        got = name_clash(nodes)
        if got == want:
            return got
        g.ex.spin_once(timeout_sec=0.1)
    return name_clash(nodes)


def test_second_node_with_the_same_name_is_reported_and_cleared(tmp_path):
    g = Graph(temp_scenario(tmp_path, duration_s=0.2))
    try:
        nodes = list(g.nodes.values())
        inj = g.nodes["fault_injector"]
        assert wait(g, nodes, []) == []
        imposter = Node("fault_injector", context=g.ctx)     # e.g. a second `ros2 run ... fault_injector`
        assert wait(g, nodes, ["/fault_injector"]) == ["/fault_injector"]
        assert "another node named /fault_injector" in inj.guard.name_clash
        assert "ROS_DOMAIN_ID=" in inj.guard.name_clash and not g.nodes["plant"].guard.name_clash
        level, message, _ = inj.guard.status(DiagnosticStatus.OK, "running", {})
        assert level == DiagnosticStatus.ERROR and message.startswith("another node named /fault_injector")
        imposter.destroy_node()
        assert wait(g, nodes, []) == [] and inj.guard.name_clash == ""
        assert inj.guard.status(DiagnosticStatus.OK, "running", {})[0] == DiagnosticStatus.OK
    finally:
        g.close()
