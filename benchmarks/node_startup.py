"""Start-up time of each node executable (issue 8 item 9): import time of its module, and the
time from spawning the process to the node's "ready" log line (parameters declared, setup
loaded, publishers/subscriptions created, about to spin), as `ros2 run` would start it.

    PYTHONPATH=. python benchmarks/node_startup.py [--repeat 3]

Printed, not asserted; the goal is <= 2 s per node on a quiet machine (report the load).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from eha_ftc_ros.cli.domains import free_domain_id  # noqa: E402
MODULES = {"plant": "eha_ftc_ros.nodes.plant_node", "fault_injector": "eha_ftc_ros.nodes.fault_injector_node",
           "estimator": "eha_ftc_ros.nodes.estimator_node", "controller": "eha_ftc_ros.nodes.controller_node",
           "graph": "eha_ftc_ros.nodes.graph"}


def env():
    e = os.environ.copy()
    e["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in e.get("PYTHONPATH", "").split(os.pathsep) if p])
    e.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_startup_"))
    e["ROS_DOMAIN_ID"] = str(free_domain_id())
    e["PYTHONUNBUFFERED"] = "1"
    return e


def import_s(mod: str) -> float:
    code = f"import time; t = time.perf_counter(); import {mod}; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], env=env(), capture_output=True, text=True,
                                check=True).stdout.strip())


def ready_s(mod: str, timeout: float = 120.0):
    """(wall seconds from spawn to the last 'ready' line, the node's own 'after process start' figure)."""
    want = 4 if mod.endswith("graph") else 1
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-m", mod, "--ros-args", "-p", "mode:=realtime"], env=env(),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    got, own = 0, float("nan")
    try:
        while got < want and time.monotonic() - t0 < timeout:
            line = p.stdout.readline()
            if not line:
                break
            m = re.search(r"ready \(([0-9.]+) s after process start\)", line)
            if m:
                got += 1
                own = float(m.group(1))
        wall = time.monotonic() - t0 if got >= want else float("nan")
    finally:
        os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return wall, own


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'executable':<16}{'import [s]':>12}{'ready [s]':>12}  (median of {args.repeat}; ready = spawn -> 'ready')")
    for name, mod in MODULES.items():
        imp = sorted(import_s(mod) for _ in range(args.repeat))[args.repeat // 2]
        rd = sorted(ready_s(mod)[0] for _ in range(args.repeat))[args.repeat // 2]
        print(f"{name:<16}{imp:12.2f}{rd:12.2f}")
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
