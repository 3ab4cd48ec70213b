"""Bad data never crashes a node: NaN / inf readings and commands, wrong array lengths and joint
names are rejected with a diagnostics WARN and a log line; the node keeps its last valid state."""
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from eha_ftc_ros.nodes import common as c
from graph_util import Graph, temp_scenario
from test_graph_inprocess import POS, offline, run_graph

NAN, INF = float("nan"), float("inf")


def vec(k, x, y, z, frame="eha", off_ns=0):
    m = Vector3Stamped()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000 + off_ns, 1_000_000_000)
    m.vector.x, m.vector.y, m.vector.z = x, y, z
    return m


def joint(k, names, frame="eha", off_ns=0, **fields):
    m = JointState(name=list(names), **fields)
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000 + off_ns, 1_000_000_000)
    return m


def bad_messages(k):
    """(topic, message) pairs every node must reject."""
    return [(c.RAW_ALL, vec(k, NAN, 1e5, 1e5)),
            (c.RAW_ALL, vec(k, 0.0, INF, 1e5, frame="")),           # other CDR layout: general path
            (c.SENSORS_ALL, vec(k, 0.0, 1e5, NAN)),
            (c.SENSORS_ALL, vec(-k - 5, 0.0, 1e5, 1e5)),             # negative stamp
            ("/eha/pump/command", joint(k, ["pump"], velocity=[NAN])),
            ("/eha/pump/command", joint(k, ["pump"], velocity=[1.0, 2.0])),   # wrong length
            ("/eha/pump/command", joint(k, ["motor"], velocity=[1.0])),       # wrong joint name
            ("/eha/pump/command", joint(k, ["pump"], velocity=[1e308])),      # finite, beyond any pump
            ("/eha/estimate/alpha", joint(k, ["rod_pressure"], position=[0.5])),  # effort missing
            ("/eha/estimate/alpha", joint(k, ["rod_pressure"], position=[NAN], effort=[1.0])),
            ("/eha/estimate/alpha", joint(k, ["head_pressure"], position=[0.0], effort=[0.0])),
            # well-formed values, but not ours: another frame_id, or a stamp off the sample grid
            (c.RAW_ALL, vec(k, 0.03, 2.4e7, 2.4e7, frame="WRONG")),
            (c.SENSORS_ALL, vec(k, 0.03, 2.4e7, 2.4e7, off_ns=400_000)),
            ("/eha/pump/command", joint(k, ["pump"], frame="WRONG", velocity=[100.0])),
            ("/eha/pump/command", joint(k, ["pump"], off_ns=-400_000, velocity=[100.0])),
            ("/eha/estimate/alpha", joint(k, ["rod_pressure"], frame="", position=[1.0], effort=[1e5]))]


def publish_bad(node, k, qos):
    pubs = {}
    for topic, msg in bad_messages(k):
        if topic not in pubs:
            pubs[topic] = node.create_publisher(type(msg), topic, qos)
    return pubs


def test_lockstep_rejects_bad_inputs_and_stays_exact(tmp_path):
    """Bad messages stamped for samples of the run are dropped; the run is still bit-exact."""
    sc = temp_scenario(tmp_path, duration_s=0.5)
    diags = []
    graph = {}

    def inject(g, node):
        graph["g"] = g
        pubs = publish_bad(node, 0, c.QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, c.DIAG_QOS)
        t_end = time.monotonic() + 10
        while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < t_end:
            g.ex.spin_once(timeout_sec=0.05)
        for k in (0, 3, 250, *range(10, 70)):
            for topic, msg in bad_messages(k):
                pubs[topic].publish(msg)
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            g.ex.spin_once(timeout_sec=0.05)
        counts = {n: node_.guard.count for n, node_ in g.nodes.items()}
        graph["counts"] = counts

    col, _ = run_graph(sc, ftc=True, topics=(POS,), before_start=inject)
    ref = offline(sc, True)
    np.testing.assert_array_equal(col.array(POS[0])[1], ref.x[:, 0])
    np.testing.assert_array_equal(graph["g"].nodes["estimator"].L["alpha"], ref.alpha)  # (the topic has our bad ones)
    # the observer too: a foreign 1e308 command stamped ahead was buffered and predicted with (alpha
    # stayed 0 only because the gate arms at 0.5 s)
    np.testing.assert_array_equal(graph["g"].nodes["estimator"].L["xhat"], ref.xhat)
    np.testing.assert_array_equal(graph["g"].nodes["estimator"].L["fhat"], ref.fhat)
    np.testing.assert_array_equal(graph["g"].nodes["controller"].L_u, ref.u)
    counts = graph["counts"]
    print(f"\nrejected inputs per node: {counts}")
    n = 63  # stamps; bad messages per stamp each node takes: fault injector 3, plant 6, estimator 3 + 6, controller 3 + 4
    assert counts == {"fault_injector": 3 * n, "plant": 6 * n, "estimator": 9 * n, "controller": 7 * n}, counts
    warn = {st.name for m in diags for st in m.status
            if st.level == DiagnosticStatus.WARN and "rejected" in st.message}
    assert {"eha/plant", "eha/fault_injector", "eha/estimator", "eha/controller"} <= warn, warn


def test_realtime_nan_reading_keeps_loop_running(tmp_path):
    """Realtime (in-process, 250 Hz): a burst of NaN readings, commands and malformed estimates
    on the live topics; every node reports it, keeps its state finite, and the loop goes on."""
    sc = temp_scenario(tmp_path, duration_s=600.0, faults=[])
    rt = {"mode": "realtime"}
    g = Graph(sc, extra_params={"plant": {**rt, "rate_hz": 250.0, "watchdog_samples": 50},
                                "estimator": rt, "controller": rt, "fault_injector": rt})
    try:
        node = Node("bad_publisher", context=g.ctx)
        g.ex.add_node(node)
        diags = []
        node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, c.DIAG_QOS)
        pubs = publish_bad(node, 0, c.RT_QOS)
        plant, ctrl = g.nodes["plant"], g.nodes["controller"]
        g.spin_until(lambda: plant.closed and plant.k > 100 and all(p.get_subscription_count() for p in pubs.values()),
                     30.0)
        k0 = plant.k
        for i in range(20):
            for topic, msg in bad_messages(plant.k):
                pubs[topic].publish(msg)
            # and a well-formed sample stamped far ahead: it used to make the receivers drop
            # every genuine sample as stale until the stamps caught up (watchdog trip)
            pubs[c.RAW_ALL].publish(vec(plant.k + 900, 0.0, 1e5, 1e5))
            pubs[c.SENSORS_ALL].publish(vec(plant.k + 400 + 50 * i, 0.0, 1e5, 1e5))
            g.ex.spin_once(timeout_sec=0.01)
        t_end = time.monotonic() + 2.0
        g.spin_until(lambda: time.monotonic() > t_end, 5.0)
        counts = {n: nd.guard.count for n, nd in g.nodes.items()}
        print(f"\nrealtime: rejected inputs per node {counts}; plant advanced {plant.k - k0} samples, "
              f"watchdog {'tripped' if plant.watchdog.tripped else 'ok'}, last command {ctrl.last_u:.1f} rad/s")
        assert all(v > 0 for v in counts.values()), counts
        assert plant.k - k0 > 50 and not plant.watchdog.tripped  # the loop goes on (how fast is load-dependent)
        assert np.all(np.isfinite(plant.plant.x)) and math.isfinite(plant.u) and ctrl.k > k0
        assert np.all(np.isfinite(g.nodes["estimator"].fe.uio.xbar))
        warn = {st.name for m in diags for st in m.status if st.level >= DiagnosticStatus.WARN
                and "rejected" in st.message}
        assert {"eha/plant", "eha/fault_injector", "eha/estimator", "eha/controller"} <= warn, warn
    finally:
        g.close()


def test_realtime_flood_of_bad_commands_does_not_push_out_the_real_ones(tmp_path):
    """A foreign publisher flooding /eha/pump/command with malformed commands (~2000/s): the
    plant takes and rejects every one -- none is dropped by its reader's queue, so none can
    push out a command of the controller -- and the loop goes on without a watchdog trip.  With
    a KEEP_LAST 1 reader three in four were overwritten unseen (1302 of 5348 taken); across
    processes that junk overwrote the controller's commands and tripped the watchdog."""
    sc = temp_scenario(tmp_path, duration_s=600.0, faults=[])
    rt = {"mode": "realtime"}
    # the watchdog at 1 s: a loaded 2-core machine (load 4-5) once starved this process's loop for
    # over 250 ms (50 samples) while the flood thread held the GIL. A reader that drops commands fails
    # the first assertion below (it took 1302 of 5348), whatever the watchdog's length
    g = Graph(sc, extra_params={"plant": {**rt, "rate_hz": 200.0, "watchdog_samples": 200},
                                "estimator": rt, "controller": rt, "fault_injector": rt})
    try:
        node = Node("flooder", context=g.ctx)
        g.ex.add_node(node)
        pub = node.create_publisher(JointState, "/eha/pump/command", c.RT_QOS)
        plant = g.nodes["plant"]
        g.spin_until(lambda: plant.closed and plant.k > 100 and pub.get_subscription_count() >= 1, 30.0)
        import threading
        trips0, k0, sent = plant.watchdog.trips, plant.k, [0]
        stop = threading.Event()

        def flood():   # about 2000 messages/s from another thread, as a foreign process would
            while not stop.is_set():
                for _ in range(4):
                    pub.publish(joint(plant.k, ["pump"], velocity=[NAN]))
                    sent[0] += 1
                time.sleep(0.002)
        th = threading.Thread(target=flood, daemon=True)
        th.start()
        t_end = time.monotonic() + 3.0
        try:
            g.spin_until(lambda: time.monotonic() > t_end, 10.0)
        finally:
            stop.set()
            th.join()
        n = sent[0]
        print(f"\nflood: {n} bad commands, plant rejected {plant.guard.count}, advanced {plant.k - k0} samples, "
              f"watchdog trips {plant.watchdog.trips - trips0}")
        assert plant.guard.count > n // 2
        assert plant.watchdog.trips == trips0 and plant.k - k0 > 100
    finally:
        g.close()
