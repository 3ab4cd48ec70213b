"""Per-sample Python cost of each node's lockstep callbacks, without DDS: where the four-process
loop's own time goes, apart from the transport.

Each node is built alone in its own context and domain (its publishers have no reader, so a
publish costs only rclpy's call), and its subscription callbacks are called directly with the
bytes of the offline paper run, in the order the graph delivers them.  Printed per node: the
whole sample (every callback of the sample) and the part up to its hot publish, measured from
the callback that completes the sample: that part is on the loop's critical path (plant ->
fault_injector -> estimator -> controller -> plant), the rest runs while the others work.

    PYTHONPATH=. python benchmarks/node_cost.py [--samples 5000] [--rounds 3] [--profile NODE]

The figures are the median over samples, best of ``--rounds`` (the VM's speed varies by 2x
from minute to minute).  ``--profile NODE`` prints a cProfile of that node's samples instead.
See docs/interfaces.md "Performance" (session 10).  Printed, not asserted.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

NODES = ("plant", "fault_injector", "estimator", "controller")
HOT = ("eha/sensors/raw/all", "eha/sensors/all", "eha/estimate/alpha", "eha/pump/command")


def build(name: str, scenario: Path, log, domain: int):
    """The node ``name`` alone, and sample(k, mark) that feeds it sample k (``mark()`` is called
    right before the callback that completes the sample)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from eha_ftc_ros.interfaces import cdr
    from eha_ftc_ros.interfaces.cdr import JointCodec
    ctx = Context()
    rclpy.init(args=["--ros-args", "--log-level", "warn"], context=ctx, domain_id=domain)  # no INFO lines
    params = [Parameter("scenario", value=str(scenario))]
    T_ns = round(log.t[1] * 1e9)
    n = len(log.t)
    if name == "plant":
        from eha_ftc_ros.nodes.plant_node import PlantNode
        node = PlantNode(context=ctx, parameter_overrides=params)
        node.started, node.t_start = True, time.monotonic()  # as try_start does once its readers match
        on_u = node.sub_cmd.callback
        U = [cdr.encode_pump(k * T_ns, float(log.u[k])) for k in range(n)]

        def sample(k, mark):
            mark()
            on_u(U[k])
    elif name == "fault_injector":
        from eha_ftc_ros.nodes.fault_injector_node import FaultInjectorNode
        node = FaultInjectorNode(context=ctx, parameter_overrides=params)
        on_h = node.sub.callback
        H = [cdr.encode_vec3(k * T_ns, *log.healthy[k]) for k in range(n)]

        def sample(k, mark):
            mark()
            on_h(H[k])
    elif name == "estimator":
        from eha_ftc_ros.nodes.estimator_node import EstimatorNode
        node = EstimatorNode(context=ctx, parameter_overrides=params)
        on_y, on_u = node.subs[0].callback, node.subs[1].callback
        Y = [cdr.encode_vec3(k * T_ns, *log.y[k]) for k in range(n)]
        U = [cdr.encode_pump(k * T_ns, float(log.u[k])) for k in range(n)]

        def sample(k, mark):  # the command comes first (a plant and a fault-injector hop earlier)
            if k:
                on_u(U[k - 1])
            mark()
            on_y(Y[k])
    else:
        from eha_ftc_ros.nodes.controller_node import ControllerNode
        node = ControllerNode(context=ctx, parameter_overrides=params + [Parameter("ftc_enabled", value=True)])
        on_y, on_a = node.subs[0].callback, node.subs[1].callback
        q = len(log.faulty_sensors)
        jc = JointCodec(tuple(log.faulty_sensors), position=q, effort=q)
        Y = [cdr.encode_vec3(k * T_ns, *log.y[k]) for k in range(n)]
        A = [jc.encode(k * T_ns, log.alpha[k].tolist(), (), log.fhat[k].tolist()) for k in range(n)]

        def sample(k, mark):  # the readings come first (the estimator needs them too)
            on_y(Y[k])
            mark()
            on_a(A[k])
    return ctx, node, sample


def measure(name, scenario, log, samples, domain, profile=False):
    """(median whole sample us, median up to the hot publish us, bad inputs) over samples 200..samples."""
    import rclpy.publisher as rp
    ctx, node, sample = build(name, scenario, log, domain)
    hot = {"/" + t for t in HOT}
    first, t0 = [None], [0]
    orig = rp.Publisher.publish
    pc = time.perf_counter_ns

    def publish(self, msg):
        if first[0] is None and self.topic_name in hot:
            first[0] = pc()
        return orig(self, msg)

    def mark():
        t0[0] = pc()
    rp.Publisher.publish = publish
    whole, pre = [], []
    try:
        for k in range(200):
            sample(k, mark)
        if profile:
            import cProfile
            import pstats
            pr = cProfile.Profile()
            pr.enable()
        for k in range(200, samples):
            first[0] = None
            s0 = pc()
            sample(k, mark)
            whole.append(pc() - s0)
            if first[0] is not None:
                pre.append(first[0] - t0[0])
        if profile:
            pr.disable()
            pstats.Stats(pr).sort_stats("tottime").print_stats(25)
    finally:
        rp.Publisher.publish = orig
        bad = node.guard.count
        node.destroy_node()
        ctx.try_shutdown()
    return statistics.median(whole) / 1e3, statistics.median(pre) / 1e3, bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=5000, help="samples per node (1 kHz: 5000 = 5 s)")
    ap.add_argument("--rounds", type=int, default=3, help="best of this many rounds")
    ap.add_argument("--profile", choices=NODES, help="cProfile this node's samples instead")
    a = ap.parse_args(argv)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_node_cost_"))
    import yaml

    from eha_ftc_ros.cli.domains import free_domain_id
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="node_cost_"))
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc["duration_s"] = (a.samples + 1) / 1000.0
    doc["windows_s"] = [[0.0, doc["duration_s"]]]
    sc = tmp / "paper.yaml"
    sc.write_text(yaml.safe_dump(doc))
    log = S.run(S.load_setup(S.Scenario.from_yaml(sc)), True)
    n = min(a.samples, len(log.t) - 1)
    if a.profile:
        measure(a.profile, sc, log, n, free_domain_id(), profile=True)
        return 0
    print(f"load before (1/5/15 min)  {' '.join(open('/proc/loadavg').read().split()[:3])}")
    print(f"{'node':16s} {'whole sample':>14s} {'to hot publish':>16s}   (median us, best of {a.rounds})")
    crit = 0.0
    for name in NODES:
        best = [min(v) for v in zip(*[measure(name, sc, log, n, free_domain_id())[:2] for _ in range(a.rounds)])]
        crit += best[1]
        print(f"{name:16s} {best[0]:14.1f} {best[1]:16.1f}")
    print(f"{'critical path':16s} {'':14s} {crit:16.1f}   (the four parts up to the hot publish)")
    print(f"load after (1/5/15 min)   {' '.join(open('/proc/loadavg').read().split()[:3])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
