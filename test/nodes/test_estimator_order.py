"""The lockstep estimator node gives the offline loop's numbers whichever of y_k and u_{k-1}
comes first: with the command first it predicts at once (off the loop's critical path), with
the reading first it predicts when the command completes the sample."""
import numpy as np
import pytest

from eha_ftc_ros.core import simulate as S
from eha_ftc_ros.interfaces import cdr

from graph_util import next_domain, temp_scenario


@pytest.fixture(scope="module")
def offline(tmp_path_factory):
    sc = temp_scenario(tmp_path_factory.mktemp("est_order"), duration_s=1.2, faults=[
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.7, "duration_s": 10.0, "magnitude": 6000.0}])
    setup = S.load_setup(S.Scenario.from_yaml(sc))
    return sc, S.run(setup, True)


def _estimator(sc):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from eha_ftc_ros.nodes.estimator_node import EstimatorNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    node = EstimatorNode(context=ctx, parameter_overrides=[Parameter("scenario", value=str(sc))])
    return ctx, node


@pytest.mark.parametrize("command_first", [True, False])
def test_lockstep_estimator_equals_offline_in_either_arrival_order(offline, command_first):
    sc, log = offline
    ctx, node = _estimator(sc)
    try:
        on_y, on_u = node.subs[0].callback, node.subs[1].callback
        T_ns = node.st.T_ns
        n = len(log.t)
        early = 0
        predicts, predict = [], node.fe.predict
        node.fe.predict = lambda u: (predicts.append(u), predict(u))[1]
        for k in range(n):
            y = cdr.encode_vec3(k * T_ns, *log.y[k])
            u = cdr.encode_pump((k - 1) * T_ns, float(log.u[k - 1])) if k else None
            if command_first and u is not None:
                on_u(u)
                early += node.predicted == k   # predicted before its reading came
                on_y(y)
            else:
                on_y(y)
                if u is not None:
                    on_u(u)
        assert node.done  # with its last correct: the end does not wait for the last command
        on_u(cdr.encode_pump((n - 1) * T_ns, float(log.u[n - 1])))  # the last command: no sample follows it
        assert node.guard.count == 0
        assert early == (n - 1 if command_first else 0)
        assert predicts == [float(v) for v in log.u[:n - 1]]  # one predict per sample, with its command
        L = node.L
        np.testing.assert_array_equal(L["xhat"], log.xhat)
        np.testing.assert_array_equal(L["fhat"], log.fhat)
        np.testing.assert_array_equal(L["alpha"], log.alpha)
        assert log.alpha.max() > 0.5  # the window holds the fault: the gate's path is compared too
    finally:
        node.destroy_node()
        ctx.try_shutdown()
