"""Recording cost and bag figures: lockstep throughput of the node graph without and with the
recorder, bag size per simulated second, and analyze time for a bag.

    PYTHONPATH=. python benchmarks/bag_speed.py [--duration 5] [--analyze-bag bags/paper_ftc]

steps/s is the plant's own measure (sample 0 to the last sample, start-up excluded).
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--analyze-bag", default=str(REPO / "bags" / "paper_ftc"), help="bag to time analyze on")
    args = ap.parse_args()
    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.cli.analyze import analyze
    from eha_ftc_ros.cli.run_scenario import run_graph
    from eha_ftc_ros.core import simulate as S
    tmp = Path(tempfile.mkdtemp(prefix="bag_speed_"))
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc["duration_s"], doc["windows_s"] = args.duration, [[0.0, args.duration]]
    sc = tmp / "bench.yaml"
    sc.write_text(yaml.safe_dump(doc))
    setup = S.load_setup(S.Scenario.from_yaml(sc))
    rate = {}
    for label, bag in (("without recorder", None), ("with recorder", tmp / "bag")):
        work = tmp / label.replace(" ", "_")
        log, wall = run_graph(sc, setup, True, random.randint(100, 230), work, bag_dir=bag)
        loop = float(np.load(work / "plant.npz")["wall_s"])
        rate[label] = len(log.t) / loop
        print(f"lockstep {label:17s}: {rate[label]:7.0f} steps/s ({len(log.t)} samples in {loop:.2f} s, "
              f"{wall:.1f} s with start-up)")
    cost = 100.0 * (1.0 - rate["with recorder"] / rate["without recorder"])
    print(f"recorder cost: {cost:.1f} % of lockstep throughput (goal <= 20 %)")
    mcap = next((tmp / "bag").glob("*.mcap"))
    size = mcap.stat().st_size
    reader = BagReader(tmp / "bag")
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
