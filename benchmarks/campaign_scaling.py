"""Campaign scaling: the same 200-run campaign on a LocalCluster with 1 and 2 worker processes.

Prints runs/s and the speed-up side by side, the per-run cost, the per-worker start-up cost, the
Dask task overhead (measured with empty tasks and inferred from the campaign), and the
extrapolation to 1e4 runs on 64 cores.  The machine is shared: report `uptime` with the figures.

    python benchmarks/campaign_scaling.py [--runs 200] [--duration 5.0] [--workers 1 2]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from eha_ftc_ros.core.campaign.execute import dask_client, run_campaign  # noqa: E402
from eha_ftc_ros.core.campaign.spec import CampaignSpec  # noqa: E402


def spec_doc(runs: int, duration_s: float) -> dict:
    return {"name": "scaling", "seed": 11,
            "base": {"duration_s": duration_s, "windows_s": [[0.0, 2.0], [2.0, duration_s]],
                     "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
                     "faults": [{"kind": "bias", "sensor": "rod_pressure", "onset_s": 2.0, "magnitude": 3000.0}]},
            "sampling": {"method": "lhs", "runs": runs},
            "axes": {"fault.kind": {"values": ["none", "bias", "ramp", "stuck", "gain", "noise"]},
                     "fault.magnitude": {"range": [100.0, 8000.0]},
                     "noise.pressures.amplitude": {"range": [0.0, 100.0]},
                     "reference.amplitude_m": {"range": [0.01, 0.022]}},
            "uncertainty": {"pump_displacement_m3_per_rad": {"scale": [0.99, 1.01]}}}


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def _noop(x):
    return x


def task_overhead_ms(n_workers: int, n_tasks: int = 400) -> float:
    """Wall time per empty task, x n_workers (the scheduling cost a worker pays per task), ms."""
    from distributed import wait
    with dask_client(None, n_workers) as client:
        client.submit(_noop, 0).result()
        t0 = time.perf_counter()
        futs = [client.submit(_noop, i, pure=False) for i in range(n_tasks)]
        wait(futs)
        dt = time.perf_counter() - t0
    return dt / n_tasks * n_workers * 1e3


def worker_startup_s() -> tuple[float, float]:
    """(cost of a fresh process's first run incl. imports + load_setup, cost of a second run) in s."""
    code = ("import time; t0=time.perf_counter();"
            "from eha_ftc_ros.core.campaign.spec import CampaignSpec;"
            "from eha_ftc_ros.core.campaign.run import run_one;"
            f"import benchmarks.campaign_scaling as b; s=CampaignSpec(b.spec_doc(10, {ARGS.duration}));"
            "run_one(s,1); t1=time.perf_counter(); run_one(s,2); t2=time.perf_counter(); print(t1-t0, t2-t1)")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT).stdout.split()
    return float(out[0]), float(out[1])


def main() -> int:
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ARGS = ap.parse_args()
    spec = CampaignSpec(spec_doc(ARGS.runs, ARGS.duration))
    print(f"campaign: {spec.runs} runs of {ARGS.duration} s simulated (each: without + with FTC); cores: {os.cpu_count()}")
    print(f"load before: {uptime()}")
    res = {}
    for w in ARGS.workers:
        with tempfile.TemporaryDirectory() as d:
            st = run_campaign(spec, Path(d) / "out", workers=w, progress=False)
        res[w] = st
        print(f"  {w} worker(s): {st.runs_run / st.compute_s:6.2f} runs/s  (compute {st.compute_s:6.1f} s, "
              f"cluster start {st.startup_s:4.1f} s, {st.tasks} tasks of <= {st.batch_size} runs, "
              f"{st.failures} failed)   load: {uptime().split('load average:')[-1].strip()}")
    base = res[ARGS.workers[0]]
    print("\nworkers  runs/s  speed-up  efficiency")
    for w, st in res.items():
        r = st.runs_run / st.compute_s
        s = r / (base.runs_run / base.compute_s)
        print(f"{w:7d}  {r:6.2f}  {s:8.2f}  {s / (w / ARGS.workers[0]) * 100:9.1f} %")
    per_run = statistics.fmean(st.run_wall_sum_s / st.runs_run for st in res.values())
    first, second = worker_startup_s()
    ovh = {w: task_overhead_ms(w) for w in ARGS.workers}
    print(f"\nper-run cost (inside the worker, mean over both campaigns): {per_run * 1e3:.0f} ms")
    print(f"fresh worker: first run {first:.2f} s (imports + load_setup + JIT), next run {second:.2f} s")
    for w, st in res.items():
        idle = (w * st.compute_s - st.run_wall_sum_s) / st.tasks
        print(f"{w} worker(s): empty-task overhead {ovh[w]:.2f} ms/task = {ovh[w] / 1e3 / (per_run * st.batch_size) * 100:.2f} % "
              f"of a {st.batch_size}-run task; worker time not in runs: {idle * 1e3:.0f} ms/task "
              f"({idle / (per_run * st.batch_size) * 100:.1f} %, incl. start-up, tail and machine load)")
    # extrapolation: 1e4 runs on 64 cores, batches of 4 runs (the default for that size)
    n, cores, b = 10_000, 64, 4
    tasks = n / b
    t = (first - second) + tasks / cores * (b * per_run + max(ovh.values()) / 1e3)
    print(f"\nextrapolation: {n} runs on {cores} cores, {b} runs/task: {t:.0f} s "
          f"= worker start-up {first - second:.1f} s + {tasks / cores:.1f} tasks/core x "
          f"({b} x {per_run * 1e3:.0f} ms + {max(ovh.values()):.1f} ms); plus cluster start "
          f"(here {base.startup_s:.1f} s for a LocalCluster)")
    print(f"load after: {uptime()}")
    return 0


ARGS = None

if __name__ == "__main__":
    sys.exit(main())
