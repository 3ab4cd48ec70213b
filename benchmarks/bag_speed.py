"""Recording cost and bag figures: the recorder's sustained messages/s, its per-message cost,
lockstep throughput of the node graph without and with the recorder, bag size per simulated
second, and analyze time for a bag.

    PYTHONPATH=. python benchmarks/bag_speed.py [--duration 5] [--analyze-bag bags/paper_ftc]
    PYTHONPATH=. python benchmarks/bag_speed.py --sustained-only --rates 10000 23000 --topics 23

Sustained: this process publishes --topics topics (FluidPressure, the graph's realtime QoS:
RELIABLE, KEEP_LAST 1) in 1 kHz ticks for --seconds, the recorder records them in its own
process; printed per rate: messages published and recorded, lost (published - recorded), the
recorder's CPU (user + system, from /proc) per message and in % of one core. Writer: the
BagWriter alone, us per message (fast append and mcap's add_message).
Lockstep, per deployment (--deployments processes composed): run_scenario's run without and
with recording -- processes: the recorder is its own process, fed by DDS; composed: it is
hosted in the graph and taps the publishers (nodes/bus.py) -- the cost in throughput, in loop
time per message, and the messages/s recorded while keeping up.
steps/s is the plant's own measure (sample 0 to the last sample, start-up excluded).
Figures on this shared 2-core machine are noisy: the load average is printed with them.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from eha_ftc_ros.cli.domains import free_domain_id  # noqa: E402


def _cpu_s(pid: int) -> float:
    """user + system CPU seconds of process ``pid``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def writer_cost(n: int = 100_000) -> None:
    """BagWriter.write alone: us per message, fast append against mcap's add_message."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import FluidPressure

    from eha_ftc_ros.bag.writer import BagWriter
    data = serialize_message(FluidPressure(fluid_pressure=1e5))
    for fast in (True, False):
        w = BagWriter(Path(tempfile.mkdtemp(prefix="bag_speed_w_")) / "b", fast=fast)
        topics = [f"/eha/t{i}" for i in range(23)]
        for t in topics:
            w.add_topic(t, "sensor_msgs/msg/FluidPressure")
        t0 = time.perf_counter()
        for i in range(n):
            w.write(topics[i % 23], data, i, i, i)
        dt = time.perf_counter() - t0
        w.close()
        print(f"writer ({'fast append' if fast else 'mcap add_message'}): {dt / n * 1e6:5.2f} us/message "
              f"({n / dt:,.0f} messages/s), load {os.getloadavg()[0]:.1f}")


def sustained(rate: float, n_topics: int, seconds: float, profile: str = "") -> dict:
    """The recorder (own process) under ``rate`` messages/s on ``n_topics`` topics."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import FluidPressure

    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.cli.run_scenario import node_env
    from eha_ftc_ros.nodes.common import RT_QOS
    domain = free_domain_id()
    out = Path(tempfile.mkdtemp(prefix="bag_speed_s_")) / "bag"
    topics = [f"/eha/bench/t{i}" for i in range(n_topics)]
    prof = ["-m", "cProfile", "-o", profile] if profile else []
    proc = subprocess.Popen([sys.executable, *prof, "-m", "eha_ftc_ros.bag.record_node", "--ros-args",
                             "-p", f"output:={out}", "-p", f"topics:={topics!r}"],
                            env=node_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bag_speed_publisher", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        pubs = [node.create_publisher(FluidPressure, t, RT_QOS) for t in topics]
        t_end = time.monotonic() + 30
        while any(p.get_subscription_count() < 1 for p in pubs) and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        msg = FluidPressure()
        sent, credit = 0, 0.0
        cpu0, t0 = _cpu_s(proc.pid), time.monotonic()
        tick = t0
        while tick - t0 < seconds:
            credit += rate / 1000.0  # messages per 1 ms tick, round robin over the topics
            while credit >= 1.0:
                msg.fluid_pressure = float(sent)
                pubs[sent % n_topics].publish(msg)
                sent += 1
                credit -= 1.0
            tick += 0.001
            delay = tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        wall = time.monotonic() - t0
        time.sleep(0.3)
        cpu = _cpu_s(proc.pid) - cpu0
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
    recorded = sum(BagReader(out).counts().values())
    res = {"target": rate, "published": sent, "rate": sent / wall, "recorded": recorded,
           "lost": sent - recorded, "cpu_us": cpu / max(recorded, 1) * 1e6, "cpu_pct": 100 * cpu / wall}
    print(f"sustained {sent / wall:8,.0f} msg/s on {n_topics} topics for {wall:.1f} s: published {sent}, "
          f"recorded {recorded}, lost {sent - recorded} ({100 * (sent - recorded) / max(sent, 1):.2f} %); "
          f"recorder CPU {res['cpu_pct']:.0f} % of a core, {res['cpu_us']:.1f} us/message; "
          f"load {os.getloadavg()[0]:.1f}")
    return res


def lockstep_cost(sc: Path, setup, tmp: Path, deployment: str) -> dict:
    """run_scenario's lockstep run in ``deployment`` without and with recording: steps/s, the
    recorder's cost in throughput and per message, and what it sustained (messages/s)."""
    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.cli.run_scenario import run_graph
    rate, msgs = {}, 0
    for label, bag in (("without recorder", None), ("with recorder", tmp / f"bag_{deployment}")):
        work = tmp / f"{deployment}_{label.replace(' ', '_')}"
        log, wall = run_graph(sc, setup, True, free_domain_id(), work, bag_dir=bag, deployment=deployment)
        loop = float(np.load(work / "plant.npz")["wall_s"])
        rate[label] = len(log.t) / loop
        extra = ""
        if bag is not None:
            counts = BagReader(bag).counts()
            msgs = sum(counts.values())
            per = {t: c for t, c in counts.items() if t not in ("/diagnostics", "/eha/pump/applied")}
            extra = (f", {msgs} messages recorded ({min(per.values())}-{max(per.values())} per per-sample topic "
                     f"of {len(log.t)} samples)")
        print(f"{deployment}, lockstep {label:17s}: {rate[label]:7.0f} steps/s ({len(log.t)} samples in {loop:.2f} s, "
              f"{wall:.1f} s with start-up){extra}; load {os.getloadavg()[0]:.1f}")
    n = len(log.t)
    cost = 100.0 * (1.0 - rate["with recorder"] / rate["without recorder"])
    per_msg_us = (n / rate["with recorder"] - n / rate["without recorder"]) / max(msgs, 1) * 1e6
    sustained_rate = msgs / (n / rate["with recorder"])
    print(f"recorder, {deployment}: cost {cost:.1f} % of lockstep throughput, {per_msg_us:.1f} us of loop time per "
          f"message, {sustained_rate:,.0f} messages/s recorded while keeping up with the loop")
    return {"rate": rate, "cost_percent": cost, "per_message_us": per_msg_us, "messages_per_s": sustained_rate}


def _bench_scenario(tmp: Path, duration: float) -> Path:
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc["duration_s"], doc["windows_s"] = duration, [[0.0, duration]]
    sc = tmp / "bench.yaml"
    sc.write_text(yaml.safe_dump(doc))
    return sc


def _composed_only(duration: float) -> int:
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="bag_speed_"))
    sc = _bench_scenario(tmp, duration)
    lockstep_cost(sc, S.load_setup(S.Scenario.from_yaml(sc)), tmp, "composed")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--analyze-bag", default=str(REPO / "bags" / "paper_ftc"), help="bag to time analyze on")
    ap.add_argument("--rates", type=float, nargs="+", default=[5000, 10000, 23000],
                    help="sustained: total messages/s to publish")
    ap.add_argument("--topics", type=int, default=23, help="sustained: number of topics")
    ap.add_argument("--seconds", type=float, default=10.0, help="sustained: seconds per rate")
    ap.add_argument("--sustained-only", action="store_true", help="only the writer and sustained figures")
    ap.add_argument("--composed-only", action="store_true", help="only the composed (one process) figures")
    ap.add_argument("--deployments", nargs="+", default=["processes", "composed"], choices=["processes", "composed"],
                    help="lockstep cost: run_scenario deployments (processes: recorder process over DDS; composed: "
                         "recorder in the graph, by tap)")
    ap.add_argument("--profile", default="", metavar="FILE",
                    help="sustained: run the recorder under cProfile, stats to FILE (last rate)")
    args = ap.parse_args()
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_speed_"))
    if args.composed_only:
        return _composed_only(args.duration)
    writer_cost()
    for rate in args.rates:
        sustained(rate, args.topics, args.seconds, args.profile)
    if args.sustained_only:
        return 0
    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.cli.analyze import analyze
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="bag_speed_"))
    sc = _bench_scenario(tmp, args.duration)
    setup = S.load_setup(S.Scenario.from_yaml(sc))
    for dep in args.deployments:
        lockstep_cost(sc, setup, tmp, dep)
    bag_dir = tmp / f"bag_{args.deployments[-1]}"
    mcap = next(bag_dir.glob("*.mcap"))
    size = mcap.stat().st_size
    reader = BagReader(bag_dir)
    n_msgs = sum(reader.counts().values())
    print(f"bag: {size / 1e6:.2f} MB for {args.duration:g} s simulated = {size / 1e6 / args.duration:.2f} MB/s "
          f"({n_msgs} messages, {len(reader.topics())} topics, {size / max(n_msgs, 1):.1f} B/message, zstd)")
    ab = Path(args.analyze_bag)
    if ab.exists():
        r = BagReader(ab)
        s = next(ab.glob("*.mcap")).stat().st_size if ab.is_dir() else ab.stat().st_size
        t0 = time.perf_counter()
        analyze([str(ab)], tmp / "analyzed_nofig", figures=False, quiet=True)
        t1 = time.perf_counter()
        analyze([str(ab)], tmp / "analyzed", figures=True, quiet=True)
        t2 = time.perf_counter()
        print(f"analyze {ab} ({s / 1e6:.1f} MB, {sum(r.counts().values())} messages): {t1 - t0:.1f} s "
              f"without figures, {t2 - t1:.1f} s with figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
