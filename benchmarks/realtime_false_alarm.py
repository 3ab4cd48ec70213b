"""Realtime, no fault: does the estimator raise a false alarm?  (issue 9 item 7)

Runs the four nodes in one process (test/nodes/graph_util.Graph, EventsExecutor) in realtime
at --rate-hz for --seconds with NO fault injected, optionally with --busy N busy-loop processes
beside it, and prints: samples, fraction with alpha > 0, max |f-hat|, plant watchdog trips,
on-time commands.  --tree points at another checkout to compare (e.g. the code before a fix).

    PYTHONPATH=. python benchmarks/realtime_false_alarm.py [--seconds 20] [--rate-hz 1000] [--busy 0] [--tree DIR]
                                                           [--processes]

--processes: the four nodes as four processes (run_scenario.Graph of that tree) and a probe in
this process; the plant's per-tick log gives the on-time figure.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import struct
import sys
import tempfile
import time
from pathlib import Path

import yaml


def busy():
    while True:
        pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--busy", type=int, default=0, help="busy-loop processes running beside the graph")
    ap.add_argument("--tree", default=str(Path(__file__).resolve().parents[1]), help="source tree to run")
    ap.add_argument("--processes", action="store_true", help="four processes instead of one")
    args = ap.parse_args()
    if args.processes:
        return processes(args)
    tree = Path(args.tree).resolve()
    sys.path[:0] = [str(tree), str(tree / "test" / "nodes")]
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_rt_false_"))
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from graph_util import Graph
    import eha_ftc_ros
    tmp = Path(tempfile.mkdtemp(prefix="rt_false_"))
    doc = yaml.safe_load((tree / "config" / "scenarios" / "paper.yaml").read_text())
    doc.update(duration_s=3600.0, faults=[], windows_s=[[0.0, 3600.0]])
    sc = tmp / "nofault.yaml"
    sc.write_text(yaml.safe_dump(doc))
    rt = {"mode": "realtime"}
    loads = [mp.Process(target=busy, daemon=True) for _ in range(args.busy)]
    for p in loads:
        p.start()
    g = Graph(sc, extra_params={"plant": {**rt, "rate_hz": args.rate_hz}, "estimator": rt, "controller": rt,
                                "fault_injector": rt})
    alphas, fhats = [], []
    try:
        probe = Node("false_alarm_probe", context=g.ctx)
        g.ex.add_node(probe)
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

        def on_alpha(b):  # JointState [rod_pressure], position = [alpha], effort = [fhat] (our CDR layout)
            alphas.append(struct.unpack_from("<d", b, len(b) - 24 if len(b) >= 76 else 0)[0])
            fhats.append(struct.unpack_from("<d", b, len(b) - 8 if len(b) == 76 else 0)[0])
        probe.create_subscription(JointState, "/eha/estimate/alpha", on_alpha, q, raw=True)
        plant = g.nodes["plant"]
        g.spin_until(lambda: plant.closed and plant.k > 1000, 60.0)
        k0, t0 = plant.k, time.monotonic()
        S0 = len(plant.S["fresh"])
        n0 = len(alphas)
        g.spin_until(lambda: time.monotonic() - t0 > args.seconds, args.seconds + 30)
        fresh = plant.S["fresh"][S0:]
        wd = plant.watchdog.trips if hasattr(plant, "watchdog") else "n/a"
        est = g.nodes["estimator"]
        a, f = alphas[n0:], fhats[n0:]
        print(f"tree {tree} ({eha_ftc_ros.__file__})")
        print(f"realtime {args.rate_hz:g} Hz, no fault, {args.seconds:g} s, {args.busy} busy-loop process(es), "
              f"load {os.getloadavg()[0]:.2f}")
        print(f"  samples stepped             {plant.k - k0}")
        print(f"  estimates received          {len(a)}")
        print(f"  alpha > 0                   {sum(x > 0 for x in a)} ({100.0 * sum(x > 0 for x in a) / max(len(a), 1):.2f} %)")
        print(f"  max |f-hat|                 {max((abs(x) for x in f), default=float('nan')):.1f} Pa")
        print(f"  command on time             {100.0 * sum(fresh) / max(len(fresh), 1):.2f} %")
        print(f"  plant watchdog trips        {wd}")
        print(f"  rejected inputs per node    {({n: nd.guard.count for n, nd in g.nodes.items()})}")
        print(f"  controller 'estimator silent' trips {getattr(getattr(g.nodes['controller'], 'silent', None), 'trips', 'n/a')}")
        print(f"  estimator caught-up samples {getattr(est, 'caught_up', 'n/a')}, observer resets {getattr(est, 'resets', 'n/a')}")
    finally:
        g.close()
        for p in loads:
            p.terminate()
    return 0


def processes(args) -> int:
    tree = Path(args.tree).resolve()
    sys.path[:0] = [str(tree)]
    os.environ["PYTHONPATH"] = os.pathsep.join([str(tree)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_rt_false_"))
    from eha_ftc_ros.cli.domains import free_domain_id
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    import eha_ftc_ros.cli.run_scenario as R
    tmp = Path(tempfile.mkdtemp(prefix="rt_false_p_"))
    doc = yaml.safe_load((tree / "config" / "scenarios" / "paper.yaml").read_text())
    doc.update(duration_s=3600.0, faults=[], windows_s=[[0.0, 3600.0]])
    sc = tmp / "nofault.yaml"
    sc.write_text(yaml.safe_dump(doc))
    domain = free_domain_id()
    params = {n: {"scenario": str(sc), "mode": "realtime"} for n in R.NODES}
    params["plant"].update(rate_hz=args.rate_hz, log_path=str(tmp / "plant_rt.npz"))
    params["estimator"]["log_path"] = str(tmp / "estimator_rt.npz")
    loads = [mp.Process(target=busy, daemon=True) for _ in range(args.busy)]
    for p in loads:
        p.start()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("false_alarm_probe", context=ctx)
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    alphas, fhats = [], []

    def on_alpha(m):
        alphas.append(m.position[0]), fhats.append(m.effort[0])
    node.create_subscription(JointState, "/eha/estimate/alpha", on_alpha,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    g = R.Graph(params, domain, tmp / "logs")
    try:
        t_end = time.monotonic() + 60
        while len(alphas) < 1000 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        n0, t0 = len(alphas), time.monotonic()
        while time.monotonic() - t0 < args.seconds:
            ex.spin_once(timeout_sec=0.05)
        n1 = len(alphas)
    finally:
        g.stop(grace_s=5.0)
        for p in loads:
            p.terminate()
    S = np.load(tmp / "plant_rt.npz")
    a, f = alphas[n0:n1], fhats[n0:n1]
    fresh = S["fresh"][-int(args.seconds * args.rate_hz):]
    applied = S["applied"]
    logs = {n: (tmp / "logs" / f"{n}.log").read_text() for n in R.NODES}
    print(f"tree {tree}: four processes, realtime {args.rate_hz:g} Hz, no fault, {args.seconds:g} s, "
          f"{args.busy} busy-loop process(es), load {os.getloadavg()[0]:.2f}")
    print(f"  estimates received          {len(a)}")
    print(f"  alpha > 0                   {sum(x > 0 for x in a)} ({100.0 * sum(x > 0 for x in a) / max(len(a), 1):.2f} %)")
    print(f"  max |f-hat|                 {max((abs(x) for x in f), default=float('nan')):.1f} Pa")
    print(f"  command on time             {100.0 * fresh.mean():.2f} %")
    print(f"  watchdog zero commands      {int(np.sum(applied == 0.0))} ticks, "
          f"{logs['plant'].count('watchdog: no pump command')} trips")
    print(f"  'diverged' log lines        {logs['estimator'].count('diverged')}")
    if (tmp / "estimator_rt.npz").exists():
        E = np.load(tmp / "estimator_rt.npz")
        cu = E["caught_up"]
        print(f"  estimator: {len(E['k'])} samples corrected, {int(cu[-1]) if len(cu) else 0} skipped ones caught up, "
              f"alpha > 0 in {int(np.sum(E['alpha'][:, 0] > 0))}")
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return 0


if __name__ == "__main__":
    sys.exit(main())
