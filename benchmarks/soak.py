"""Soak the fault injector's parameter door: >= 5,000 seeded fuzz cases through its real services.

The same property as test/nodes/test_fuzz_fault_injector.py (a reply within 2 s, a reason on each
refusal, no state change on a refusal, finite in-range output after each case, the node alive),
with more cases, counting instead of stopping at the first violation.

    python benchmarks/soak.py [--cases 5000] [--seed 9]

Prints: cases, requests accepted, refusals, violations, deaths, timeouts, wall time, load.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "test" / "nodes"))
sys.path.insert(0, str(HERE.parent))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_soak_"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=9)
    a = ap.parse_args(argv)

    import logging

    from hypothesis import HealthCheck, given, seed, settings
    from rclpy.logging import LoggingSeverity, set_logger_level

    from test_fuzz_fault_injector import CASES, Door, fuzz_case
    logging.getLogger("hypothesis").setLevel(logging.WARNING)
    set_logger_level("fault_injector", LoggingSeverity.WARN)

    counts = {"cases": 0, "accepted": 0, "refusals": 0, "violations": 0, "deaths": 0}
    first = []
    state = {"door": Door(tempfile.mkdtemp(prefix="soak_"))}
    t0 = time.monotonic()

    @settings(max_examples=a.cases, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @seed(a.seed)
    @given(case=CASES)
    def one(case):
        door = state["door"]
        try:
            fuzz_case(door, case, counts)
        except AssertionError as exc:
            counts["violations"] += 1
            if len(first) < 5:
                first.append(f"violation: {str(exc)[:300]}")
        except Exception as exc:  # noqa: BLE001 - a callback that raised out of spin: the node died
            counts["deaths"] += 1
            if len(first) < 5:
                first.append(f"death: {type(exc).__name__}: {str(exc)[:300]}")
            door.close()
            state["door"] = Door(tempfile.mkdtemp(prefix="soak_"))
        if not door.inj.enabled and counts["cases"] % 7 == 0:
            door.set_one("injection_enabled", True)
        if counts["cases"] % 1000 == 0:
            print(f"  {counts} ({time.monotonic() - t0:.0f} s)", flush=True)

    one()
    wall = time.monotonic() - t0
    timeouts = state["door"].timeouts
    state["door"].close()
    print(f"soak: {counts['cases']} cases, {counts['accepted']} requests accepted, {counts['refusals']} refusals, "
          f"{counts['violations']} violations, {counts['deaths']} deaths, {timeouts} timeouts, "
          f"{wall:.1f} s wall ({counts['cases'] / wall:.0f} cases/s), load {os.getloadavg()[0]:.2f}")
    for line in first:
        print("  " + line)
    return 1 if counts["violations"] or counts["deaths"] or timeouts else 0


if __name__ == "__main__":
    raise SystemExit(main())
