"""Node-side hardening (issue 9 items 5, 6): far-future stamps and absurd values never stop the
realtime loop and never move "newest"; a silent estimator makes the controller fall back to the
raw readings (alpha = 0) with WARN "estimator silent", and it recovers when estimates resume."""
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from eha_ftc_ros.nodes import common as c
from graph_util import Graph, next_domain, temp_scenario
from test_bad_inputs import joint, vec

FAR = 2_000_000_000_000  # sample index of a stamp ~ year 2033 at 1 ms (sec = 2e9)


def rt_graph(tmp_path, **more):
    sc = temp_scenario(tmp_path, duration_s=600.0, faults=[])
    rt = {"mode": "realtime"}
    return Graph(sc, extra_params={"plant": {**rt, "rate_hz": 250.0, "watchdog_samples": 50},
                                   "estimator": rt, "controller": {**rt, **more}, "fault_injector": rt})


def spin_for(g, seconds):
    t_end = time.monotonic() + seconds
    g.spin_until(lambda: time.monotonic() > t_end, seconds + 10)


def test_far_future_stamps_and_absurd_values_never_stop_the_loop(tmp_path):
    g = rt_graph(tmp_path)
    try:
        node = Node("stray_publisher", context=g.ctx)
        g.ex.add_node(node)
        P = lambda t, m: node.create_publisher(type(m), t, c.RT_QOS)  # noqa: E731
        bad = [(c.SENSORS_ALL, vec(FAR, 0.0, 1e5, 1e5)), (c.RAW_ALL, vec(FAR, 0.0, 1e5, 1e5)),
               ("/eha/pump/command", joint(FAR, ["pump"], velocity=[10.0])),
               (c.RAW_ALL, vec(1, 0.0, 1e308, 1e5)),                                   # beyond full scale
               ("/eha/estimate/alpha", joint(1, ["rod_pressure"], position=[1.0], effort=[1e308]))]
        pubs = [(P(t, m), m) for t, m in bad]
        plant, ctrl, est = g.nodes["plant"], g.nodes["controller"], g.nodes["estimator"]
        g.spin_until(lambda: plant.closed and plant.k > 100 and all(p.get_subscription_count() for p, _ in pubs), 30.0)
        for burst in (pubs[:3], pubs[3:]):  # a run of far-future stamps, then of absurd values (KEEP_LAST 1 readers:
            for i in range(100):            # one stray message on a topic can replace another before it is taken)
                for p, m in burst:
                    p.publish(m)
                g.ex.spin_once(timeout_sec=0.002)
        k0 = plant.k
        spin_for(g, 2.0)
        counts = {n: nd.guard.count for n, nd in g.nodes.items()}
        print(f"\nafter 100 x {len(bad)} stray messages: rejected {counts}, plant advanced {plant.k - k0} samples, "
              f"newest seen by controller {ctrl.join.newest}, estimator {est.join.newest}")
        assert plant.k - k0 > 50 and not plant.watchdog.tripped  # the loop goes on (how fast is load-dependent)
        assert ctrl.join.newest < plant.k + 5 and est.join.newest < plant.k + 5    # never moved "newest"
        assert all(n > 10 for n in counts.values()), counts   # (KEEP_LAST 1: not every stray one is delivered)
        assert ctrl.join.rejected_ahead > 0 and est.join.rejected_ahead > 0 and g.nodes["fault_injector"].join.rejected_ahead > 0
        assert np.all(np.abs(plant.plant.x[:1]) < 0.05) and abs(ctrl.last_u) < 1e4
    finally:
        g.close()


def test_silent_estimator_falls_back_and_recovers(tmp_path):
    g = rt_graph(tmp_path, estimate_timeout_samples=10)
    try:
        node = Node("diag_listener", context=g.ctx)
        g.ex.add_node(node)
        diags = []
        node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, c.DIAG_QOS)
        plant, ctrl, est = g.nodes["plant"], g.nodes["controller"], g.nodes["estimator"]
        g.spin_until(lambda: plant.closed and plant.k > 100, 30.0)
        assert not ctrl.silent.tripped
        g.ex.remove_node(est)                       # the estimator stops (as after kill -9)
        spin_for(g, 1.0)
        assert ctrl.silent.tripped, "controller did not notice the silent estimator"
        warn = [st.message for m in diags for st in m.status
                if st.name == "eha/controller" and st.level == DiagnosticStatus.WARN]
        assert any("estimator silent" in w for w in warn), warn
        assert not plant.watchdog.tripped   # the loop runs on raw readings
        g.ex.add_node(est)                          # estimates resume
        spin_for(g, 1.5)
        print(f"\nestimator silent trips {ctrl.silent.trips}, recovered: {not ctrl.silent.tripped}")
        assert not ctrl.silent.tripped and ctrl.silent.trips == 1
    finally:
        g.close()


def test_estimator_counts_silence_from_the_loop_not_from_its_construction(tmp_path):
    """The estimator's input watch (input_timeout_samples, 250 ms here) started at its
    construction, so the nodes a graph builds after it counted as silence: under load every realtime
    start-up logged "inputs silent: no new reading for 270 samples".  Built, then 0.4 s before
    the loop: not silent in its first 0.12 s; still silent a while later (no reading comes)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from eha_ftc_ros.nodes.estimator_node import EstimatorNode
    sc = temp_scenario(tmp_path, duration_s=600.0, faults=[])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    try:
        est = EstimatorNode(context=ctx, parameter_overrides=[Parameter("scenario", value=str(sc)),
                                                               Parameter("mode", value="realtime")])
        ex = c.make_executor(ctx)
        ex.add_node(est)
        time.sleep(0.4)                       # the other nodes of a graph being built

        def spin(seconds):
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.01)
        spin(0.12)
        assert not est.silent.tripped, est.silent.since
        spin(0.6)
        assert est.silent.tripped             # a silence that is one is still reported
        est.destroy_node()
        ex.shutdown()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_realtime_loop_follows_a_restarted_plant(tmp_path):
    """The plant restarted (crash, new process) while the other nodes run: it starts again at
    sample 0, which every receiver had already passed.  They dropped it as stale for good, no
    command ever came, the new plant held sample 0 for ever: the loop was dead.  Now each
    receiver follows the new stream after a silence (WARN "inputs restarted"), the fault
    injector, observer and control law start over with it, and the loop closes again."""
    from rclpy.parameter import Parameter

    from eha_ftc_ros.nodes.plant_node import PlantNode
    g = rt_graph(tmp_path)
    try:
        plant, ctrl, est, fi = (g.nodes[n] for n in ("plant", "controller", "estimator", "fault_injector"))
        g.spin_until(lambda: plant.closed and plant.k > 200, 30.0)
        g.ex.remove_node(plant)
        plant.destroy_node()
        spin_for(g, 0.2)
        sc = est.p["scenario"]
        p2 = PlantNode(context=g.ctx, parameter_overrides=[Parameter("scenario", value=sc),
                                                           Parameter("mode", value="realtime"),
                                                           Parameter("rate_hz", value=250.0),
                                                           Parameter("watchdog_samples", value=50)])
        g.nodes["plant"] = p2
        g.ex.add_node(p2)
        g.spin_until(lambda: p2.closed and p2.k > 100, 30.0)
        spin_for(g, 0.5)
        print(f"\nrestarted plant at sample {p2.k}, watchdog {'tripped' if p2.watchdog.tripped else 'ok'}; "
              f"resyncs fi {fi.join.resyncs}, estimator {est.join.resyncs}, controller {ctrl.join.resyncs}; "
              f"observer resets {est.fe.resets}")
        assert (fi.join.resyncs, est.join.resyncs, ctrl.join.resyncs) == (1, 1, 1)
        assert not p2.watchdog.tripped and ctrl.k > 100 and fi.next_k > 100
        assert est.fe.resets == 0 and np.all(np.isfinite(est.fe.uio.xbar)) and abs(p2.plant.x[0]) < 0.05
    finally:
        g.close()


def test_realtime_a_pair_of_foreign_samples_far_ahead_does_not_freeze_the_loop(tmp_path):
    """Two well-formed readings stamped 100000 samples ahead, published back to back on
    /eha/sensors/raw/all: the second confirmed the first as a genuine jump, the fault injector
    then dropped every real sample as stale (newest 100101), the plant's watchdog stopped the pump
    and the loop stood still for 100000 samples (400 s at 250 Hz).  Now the pair is refused, or,
    when its second message is taken later than half a sample period after the first (a loaded
    executor), undone by the next genuine sample."""
    g = rt_graph(tmp_path)
    try:
        node = Node("stray_pair", context=g.ctx)
        g.ex.add_node(node)
        pub = node.create_publisher(type(vec(0, 0.0, 0.0, 0.0)), c.RAW_ALL, c.RT_QOS)
        plant, fi = g.nodes["plant"], g.nodes["fault_injector"]
        g.spin_until(lambda: plant.closed and plant.k > 100 and pub.get_subscription_count(), 30.0)
        trips0 = plant.watchdog.trips
        for i in range(5):
            k0 = plant.k
            pub.publish(vec(k0 + 100_000, 0.0, 1e5, 1e5))
            pub.publish(vec(k0 + 100_001, 0.0, 1e5, 1e5))
            spin_for(g, 0.4)
        k1 = plant.k
        spin_for(g, 1.0)
        print(f"\n5 stray pairs: fault injector newest {fi.join.newest}, next {fi.next_k}, plant at {plant.k}, "
              f"rejected ahead {fi.join.rejected_ahead}, refuted {fi.join.refuted}, watchdog trips {plant.watchdog.trips - trips0}")
        assert fi.join.newest < plant.k + 5 and fi.join.rejected_ahead >= 5 and fi.join.resyncs == 0
        assert plant.watchdog.trips == trips0 and plant.k - k1 > 100
    finally:
        g.close()
