"""Speed of the node graph in both deployments side by side -- composed (the four nodes in one
``graph`` process, one EventsExecutor) and four processes: lockstep steps/s (with and without the
recorder, its own process) against the offline simulate.run(), and the real-time loop at 1 kHz
(on-time fraction, sample -> command latency, CPU, watchdog trips, observer resets).

    PYTHONPATH=. python benchmarks/graph_speed.py [--duration 5] [--rt-duration 25] [--quick]
                      [--deployments composed processes] [--record] [--in-process] [--no-lockstep] [--no-realtime]

Lockstep steps/s is measured by the plant from sample 0 to the last sample (start-up excluded).
Realtime: the plant logs, per tick, when it published sample k and when the command stamped k
arrived; "on time" = the command for k was there before the tick that produced k+1 (so it was
applied over [t_k, t_k+1)).  Figures are taken from 1 s after the first on-time command (start-up
and discovery excluded).  CPU per node = utime + stime from /proc/<pid>/stat over that window.
Printed, not asserted.  See docs/interfaces.md "Performance" for the measured numbers.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from eha_ftc_ros.cli.domains import free_domain_id  # noqa: E402


def scenario(tmp: Path, duration: float, name: str = "bench") -> Path:
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc["duration_s"], doc["windows_s"] = duration, [[0.0, duration]]
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def cpu_s(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def lockstep(sc, setup, tmp, n_ref, ref, deployment, record):
    from eha_ftc_ros.cli.run_scenario import run_graph
    work = tmp / f"ls_{deployment}_{record}"
    log, wall = run_graph(sc, setup, True, free_domain_id(), work, deployment=deployment,
                          bag_dir=(work / "bag") if record else None)
    loop = float(np.load(work / "plant.npz")["wall_s"])
    diff = float(np.max(np.abs(log.x - ref.x)))
    print(f"{deployment}, lockstep{' + recorder' if record else ''}: {n_ref / loop:8.0f} steps/s  ({n_ref} samples "
          f"in {loop:.2f} s; {wall:.1f} s with start-up), max |x - x_offline| = {diff:.3g}")
    return n_ref / loop


def realtime(sc, tmp, seconds, rate_hz=1000.0, deployment="composed"):
    """Run the graph in realtime for ``seconds`` of loop time; returns the figures."""
    from eha_ftc_ros.cli.run_scenario import NODES, Graph
    work = tmp / f"rt_{deployment}"
    params = {n: {"scenario": str(sc), "mode": "realtime"} for n in NODES}
    params["plant"].update(rate_hz=rate_hz, log_path=str(work / "plant_rt.npz"))
    params["estimator"]["log_path"] = str(work / "estimator_rt.npz")
    g = Graph(params, free_domain_id(), work, deployment=deployment)
    pids = {n: p.pid for n, (p, _) in g.procs.items()}
    try:
        time.sleep(6.0)  # imports + discovery (the late joiner can take ~3 s)
        c0, t0 = {n: cpu_s(p) for n, p in pids.items()}, time.monotonic()
        time.sleep(seconds)
        c1, t1 = {n: cpu_s(p) for n, p in pids.items()}, time.monotonic()
    finally:
        g.stop(grace_s=5.0)
    S = np.load(work / "plant_rt.npz")
    E = np.load(work / "estimator_rt.npz") if (work / "estimator_rt.npz").exists() else None
    plant_log = (work / ("graph.log" if deployment == "composed" else "plant.log")).read_text()
    from eha_ftc_ros.core.timing import realtime_timing
    # the window of the CPU measurement: ticks between t0 and t1 (perf_counter and monotonic share CLOCK_MONOTONIC)
    return {**realtime_timing(S, rate_hz, window_ns=(t0 * 1e9, t1 * 1e9)),
            "watchdog_trips": plant_log.count("watchdog: no pump command"),
            "resets": int(E["resets"]) if E is not None else -1,
            "alpha_pos": float(np.mean(E["alpha"][:, 0] > 0)) if E is not None and len(E["alpha"]) else float("nan"),
            "cpu": {k: 100.0 * (c1[k] - c0[k]) / (t1 - t0) for k in pids}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="lockstep: simulated seconds (1 kHz samples)")
    ap.add_argument("--rt-duration", type=float, default=25.0, help="realtime: seconds of the 1 kHz loop")
    ap.add_argument("--quick", action="store_true", help="short runs: 2 s lockstep, 5 s realtime")
    ap.add_argument("--in-process", action="store_true", help="also time the four nodes on one executor")
    ap.add_argument("--no-lockstep", action="store_true")
    ap.add_argument("--no-realtime", action="store_true")
    ap.add_argument("--deployments", nargs="+", default=["composed", "processes"], choices=["composed", "processes"])
    ap.add_argument("--record", action="store_true", help="lockstep also with the recorder (its own process)")
    args = ap.parse_args()
    if args.quick:
        args.duration, args.rt_duration = 2.0, 5.0
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_graph_speed_"))
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="graph_speed_"))
    sc = scenario(tmp, args.duration)
    setup = S.load_setup(S.Scenario.from_yaml(sc))
    t0 = time.perf_counter()
    ref = S.run(setup, True)
    off = time.perf_counter() - t0
    n = len(ref.t)
    print(f"offline simulate.run: {n / off:8.0f} steps/s")
    rows = [("offline simulate.run", f"{n / off:.0f} steps/s")]
    print(f"load before: {os.getloadavg()}")
    if not args.no_lockstep:
        for dep in args.deployments:
            rows.append((f"lockstep, {dep}", f"{lockstep(sc, setup, tmp, n, ref, dep, False):.0f} steps/s"))
            if args.record:
                rows.append((f"lockstep, {dep} + recorder", f"{lockstep(sc, setup, tmp, n, ref, dep, True):.0f} steps/s"))
    if args.in_process:
        sys.path.insert(0, str(REPO / "test" / "nodes"))
        from graph_util import Graph
        g = Graph(sc, ftc=True)
        try:
            g.spin_until(lambda: g.nodes["plant"].started, 30)
            t0 = time.perf_counter()
            g.spin_until(g.done, 600)
            dt = time.perf_counter() - t0
        finally:
            g.close()
        print(f"1 process, 1 executor : {n / dt:8.0f} steps/s")
        rows.append(("lockstep, 1 process", f"{n / dt:.0f} steps/s"))
    for dep in ([] if args.no_realtime else args.deployments):
        rt = realtime(scenario(tmp, 3600.0, "bench_rt"), tmp, args.rt_duration, deployment=dep)
        rows += [(f"realtime 1 kHz {dep}, {args.rt_duration:g} s: ticks", str(rt["ticks"])),
                 ("  command before next sample", f"{100 * rt['on_time']:.2f} %  (goal >= 99.9 %)"),
                 ("  no command for the sample", f"{100 * rt['cmd_missing']:.2f} %"),
                 ("  sample -> command latency p50", f"{rt['lat_p50_us']:.0f} us"),
                 ("  sample -> command latency p99", f"{rt['lat_p99_us']:.0f} us  (goal <= 500 us)"),
                 ("  sample -> command latency max", f"{rt['lat_max_us']:.0f} us"),
                 ("  tick period std", f"{rt['period_std_us']:.0f} us"),
                 ("  watchdog trips", str(rt["watchdog_trips"])),
                 ("  observer resets", str(rt["resets"])),
                 ("  samples with alpha > 0 (no fault)", f"{100 * rt['alpha_pos']:.2f} %")]
        rows += [(f"  CPU {k}", f"{v:.0f} %") for k, v in rt["cpu"].items()]
        rows.append(("  CPU total (of 200 % on 2 cores)", f"{sum(rt['cpu'].values()):.0f} %"))
    rows.append(("load after (1/5/15 min)", " ".join(f"{x:.2f}" for x in os.getloadavg())))
    w = max(len(a) for a, _ in rows)
    print("\n" + "\n".join(f"{a:<{w}}  {b}" for a, b in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
