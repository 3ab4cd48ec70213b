"""Print issue 10's table: every corner of the envelope (core/robustness.py), without and with FTC.

Columns: no-FTC and FTC max position error per window (mm), signed eta per window (%), false-alarm
rate of the FTC run (% of fault-free samples), detection delay from onset (s), fault-estimate RMS
error (Pa), and the rules a case breaks (none expected).  Usage: python benchmarks/robustness_table.py
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eha_ftc_ros.core.calibration import load_envelope, load_uncertainty  # noqa: E402
from eha_ftc_ros.core.robustness import check_case, envelope_cases  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config"


def fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: one per core)")
    ap.add_argument("--match", default="", help="only the cases whose name contains this")
    args = ap.parse_args()
    cases = envelope_cases(load_envelope(CONFIG / "envelope.yaml"), load_uncertainty(CONFIG / "uncertainty.yaml"))
    cases = [c for c in cases if args.match in c["scenario"]["name"]]
    print(f"{len(cases)} cases on {args.workers} processes", file=sys.stderr)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max(1, args.workers)) as ex:
        outs = list(ex.map(check_case, cases))
    print(f"{len(cases)} cases in {time.perf_counter() - t0:.1f} s")
    print("| case | no FTC e_max [mm] | FTC e_max [mm] | eta [%] | false alarms [%] | delay [s] | f-hat RMS [Pa] | broken |")
    print("|---|---|---|---|---|---|---|---|")
    broken = 0
    for o in outs:
        r = o["results"]
        if r is None:
            print(f"| {o['name']} | - | - | - | - | - | - | {'; '.join(o['broken'])} |")
            broken += 1
            continue
        f = r["ftc"]
        fa = f.get("false_alarm_rate")
        print(f"| {o['name']} | {' / '.join(fmt(v, '.3f') for v in r['no_ftc']['e_max_mm'])} | "
              f"{' / '.join(fmt(v, '.3f') for v in f['e_max_mm'])} | "
              f"{' / '.join(fmt(v, '.0f') for v in r['eta_pos_percent'])} | {fmt(None if fa is None else 100 * fa, '.2f')} | "
              f"{fmt(f.get('detection_delay_s'), '.3f')} | {fmt(f.get('fault_estimate_rms_error_pa'), '.0f')} | "
              f"{'; '.join(o['broken']) or '-'} |")
        broken += bool(o["broken"])
    print(f"cases breaking a rule: {broken} of {len(outs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
