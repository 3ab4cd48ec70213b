"""Lockstep speed of the node graph: steps/s of the four nodes as four processes (and, with
--in-process, on one executor in this process), against the offline simulate.run().

    PYTHONPATH=. python benchmarks/graph_speed.py [--duration 5] [--in-process]

steps/s is measured by the plant from sample 0 to the last sample (start-up excluded).
"""
from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def scenario(tmp: Path, duration: float) -> Path:
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc["duration_s"], doc["windows_s"] = duration, [[0.0, duration]]
    p = tmp / "bench.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds (1 kHz samples)")
    ap.add_argument("--in-process", action="store_true", help="also time the four nodes on one executor")
    args = ap.parse_args()
    from eha_ftc_ros.cli.run_scenario import run_graph
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="graph_speed_"))
    sc = scenario(tmp, args.duration)
    setup = S.load_setup(S.Scenario.from_yaml(sc))
    t0 = time.perf_counter()
    ref = S.run(setup, True)
    off = time.perf_counter() - t0
    n = len(ref.t)
    print(f"offline simulate.run: {n / off:8.0f} steps/s")
    log, wall = run_graph(sc, setup, True, random.randint(100, 230), tmp / "mp")
    loop = float(np.load(tmp / "mp" / "plant.npz")["wall_s"])
    diff = float(np.max(np.abs(log.x - ref.x)))
    print(f"4 processes, lockstep : {n / loop:8.0f} steps/s  ({n} samples in {loop:.2f} s; "
          f"{wall:.1f} s with start-up), max |x - x_offline| = {diff:.3g}")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
