"""Flake check of the realtime tests (issue 11 section 5): run them N times in a row with
--busy busy-loop processes beside them and print pass/fail per run and the count.

    PYTHONPATH=. python benchmarks/flake_check.py [TEST ...] [--runs 20] [--busy 2] [--until HH:MM (UTC)]
"""
from __future__ import annotations

import argparse
import datetime as dt
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TESTS = ["test/integration/test_multiprocess.py::test_realtime_watchdog",
         "test/integration/test_multiprocess.py::test_run_scenario_realtime_is_recorded_whole_and_controls_like_lockstep",
         "test/nodes/test_bus.py",
         "test/nodes/test_bad_inputs.py::test_realtime_nan_reading_keeps_loop_running",
         "test/nodes/test_bad_inputs.py::test_realtime_flood_of_bad_commands_does_not_push_out_the_real_ones",
         "test/nodes/test_liveness.py", "test/nodes/test_dynamic_params.py",
         "test/integration/test_graph_exe.py::test_ctrl_c_on_a_realtime_graph_with_a_killed_reader_is_a_quiet_end",
         # lockstep, but two processes that must both end: its [false] case once hung at the end under load 4
         "test/integration/test_graph_exe.py::test_mixed_deployment_two_graph_processes",
         # a signal at any moment of two runs side by side: 3 of 8 SIGTERMs once ended in a pybind11 error
         "test/integration/test_runner.py::test_an_interrupted_run_stops_its_nodes_and_exits_with_the_signals_code"]


def busy():
    while True:
        pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tests", nargs="*", default=TESTS, help="pytest node ids (default: the list above)")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--busy", type=int, default=2)
    ap.add_argument("--until", default=None, help="stop starting new runs after this UTC time (HH:MM)")
    args = ap.parse_args()
    loads = [mp.Process(target=busy, daemon=True) for _ in range(args.busy)]
    for p in loads:
        p.start()
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    passed = failed = 0
    try:
        for i in range(args.runs):
            if args.until and dt.datetime.now(dt.timezone.utc).strftime("%H:%M") >= args.until:
                break
            env["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="roslog_flake_")
            t0 = time.monotonic()
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.tests], cwd=REPO,
                               env=env, capture_output=True, text=True)
            ok = r.returncode == 0
            passed, failed = passed + ok, failed + (not ok)
            tail = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-200:]
            print(f"run {i + 1}: {'PASS' if ok else 'FAIL'} in {time.monotonic() - t0:.0f} s, load "
                  f"{os.getloadavg()[0]:.1f}: {tail}", flush=True)
            if not ok:   # the whole output is kept: the E lines alone do not say where it failed
                keep = Path(tempfile.mkdtemp(prefix="flake_fail_")) / f"run_{i + 1}.log"
                keep.write_text(r.stdout + "\n--- stderr ---\n" + r.stderr)
                print("\n".join(ln for ln in r.stdout.splitlines() if ln.startswith(("E ", "FAILED")))[:3000]
                      + f"\nfull output: {keep}", flush=True)
    finally:
        for p in loads:
            p.terminate()
    print(f"{passed} passed, {failed} failed of {passed + failed} consecutive runs with {args.busy} busy loops")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
