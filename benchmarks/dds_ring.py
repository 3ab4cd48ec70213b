"""The DDS floor of the four-process lockstep loop: four rclpy processes in a ring with the graph's
topology (plant -> fault_injector -> estimator -> controller -> plant), each taking one message and
publishing one, with no node work at all.  Raw CDR, the lockstep QoS (nodes/wire.QOS),
EventsExecutor, spin_once as the nodes spin.  ``--extra-readers`` adds the graph's second readers
(the controller also reads the fault injector's output, the estimator the controller's), idle
callbacks off the ring.  Prints steps/s (one step = once round the ring).

    PYTHONPATH=. python benchmarks/dds_ring.py [--samples 5000] [--extra-readers] [--rounds 2]

See docs/interfaces.md "Performance" (session 6) for the measured figures.  Printed, not asserted.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def member(i: int, extra: bool, n: int) -> None:
    import numpy as np
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    from eha_ftc_ros.interfaces import cdr
    from eha_ftc_ros.nodes import runtime
    from eha_ftc_ros.nodes.wire import QOS
    runtime.init([])
    node = rclpy.create_node(f"ring{i}")
    ex = runtime.make_executor()
    ex.add_node(node)
    pub = node.create_publisher(Vector3Stamped, f"ring{i}", QOS)
    st = {"k": 0, "t": []}

    def on(b):
        st["k"] += 1
        pub.publish(b if b is not None else cdr.VEC3.encode(0, 1.0, 2.0, 3.0))
        if i == 0:
            st["t"].append(time.perf_counter_ns())

    node.create_subscription(Vector3Stamped, f"ring{(i - 1) % 4}", on, QOS, raw=True)
    if extra and i in (2, 3):  # estimator <- command, controller <- sensors: idle second readers
        node.create_subscription(Vector3Stamped, f"ring{1 if i == 3 else 3}", lambda b: None, QOS, raw=True)
    want = 2 if (extra and i in (1, 3)) else 1
    t_end = time.monotonic() + 30
    while (pub.get_subscription_count() < want or node.count_publishers(f"ring{(i - 1) % 4}") < 1) \
            and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(1.5)
    if i == 0:
        on(None)
    t_end = time.monotonic() + 120
    while st["k"] < n and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.1)
    if i == 0:
        t = np.diff(np.array(st["t"][n // 10:])) / 1000
        print(f"extra readers {'yes' if extra else 'no '}: period p50 {np.median(t):.0f} us, mean {t.mean():.0f} us "
              f"-> {1e6 / t.mean():.0f} steps/s", flush=True)
    time.sleep(0.5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--extra-readers", action="store_true", help="only the graph's topology (default: both)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--member", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.member is not None:
        member(args.member, args.extra_readers, args.samples)
        return 0
    from eha_ftc_ros.cli.domains import free_domain_id
    print(f"load before (1/5/15 min)  {' '.join(open('/proc/loadavg').read().split()[:3])}")
    for _ in range(args.rounds):
        for extra in ([True] if args.extra_readers else [False, True]):
            env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id()), PYTHONPATH=str(REPO))
            cmd = [sys.executable, __file__, "--samples", str(args.samples), "--member"]
            flag = ["--extra-readers"] if extra else []
            procs = [subprocess.Popen(cmd + [str(i)] + flag, env=env) for i in (1, 2, 3, 0)]
            for p in procs:
                p.wait(timeout=200)
    print(f"load after (1/5/15 min)   {' '.join(open('/proc/loadavg').read().split()[:3])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
