"""What a node reports on /diagnostics before it has computed anything: no 'nan'."""
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from eha_ftc_ros.nodes import runtime as c
from eha_ftc_ros.nodes.wire import DIAG_QOS
from graph_util import next_domain, temp_scenario


def test_controller_status_before_its_first_step_says_n_a_not_nan(tmp_path):
    """A bad input before the controller's first step publishes its status at once (the guard): its
    reference and force values were 'nan' there (a NaN in a report); now 'n/a'."""
    from eha_ftc_ros.nodes.controller_node import ControllerNode
    sc = temp_scenario(tmp_path, duration_s=2.0, faults=[])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    try:
        ctrl = ControllerNode(context=ctx, parameter_overrides=[Parameter("scenario", value=str(sc))])
        lis = Node("diag_listener", context=ctx)
        got = []
        lis.create_subscription(DiagnosticArray, "/diagnostics", got.append, DIAG_QOS)
        ex = c.make_executor(ctx)
        ex.add_node(ctrl)
        ex.add_node(lis)
        t_end = time.monotonic() + 20
        while not got and time.monotonic() < t_end:
            ctrl.publish_diag(0, 0.0)          # what the guard does on a rejected input before any step
            ex.spin_once(timeout_sec=0.1)
        st = next(s for m in got for s in m.status if s.name == "eha/controller")
        vals = {kv.key: kv.value for kv in st.values}
        assert vals["x_ref_m"] == vals["force_ref_n"] == vals["force_meas_n"] == "n/a", vals
        assert not any(v.lower() == "nan" for v in vals.values()), vals
    finally:
        ctx.try_shutdown()
