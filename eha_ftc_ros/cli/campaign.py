"""campaign: thousands of offline runs (without and with FTC) with statistics, on dask.distributed.

    campaign SPEC.yaml --out DIR [--scheduler ADDRESS] [--workers N] [--resume]   run (and report)
    campaign report DIR                                                           report of a result
    campaign rerun DIR INDEX                                                      one run alone vs its row

Exit status: 0 every run ok, 1 some runs diverged or failed (the table and report are still written),
2 bad input.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..core.analysis import IllPosedError
from ..core.params import ConfigError
from . import options as opts


def _fail(msg: str) -> int:
    print(f"campaign: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


def main_run(argv) -> int:
    ap = opts.Parser(prog="campaign", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="campaign spec YAML (docs/campaign.md; examples in config/campaigns/)")
    ap.add_argument("--out", required=True, help="results directory (runs.parquet, report.md, figures/, worst/)")
    ap.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:8786) "
                    "or its scheduler file (.json); default: a LocalCluster on this machine")
    ap.add_argument("--scheduler-timeout", type=opts.positive_float, default=10.0, help="seconds to wait for the scheduler (default 10)")
    ap.add_argument("--worker-timeout", type=opts.positive_float, default=30.0,
                    help="give up (finished batches kept for --resume) after this many seconds without any "
                    "Dask worker (default 30)")
    ap.add_argument("--workers", type=opts.local_workers, default=None, help="LocalCluster worker processes (default: one per core)")
    ap.add_argument("--resume", action="store_true", help="skip the runs already recorded in --out")
    ap.add_argument("--batch-size", type=opts.positive_int, default=None, help="runs per Dask task (default: from the spec or automatic)")
    ap.add_argument("--config-dir", default=None, help="directory with eha_params.yaml, estimator.yaml, ... "
                    "(default: the package's config/)")
    ap.add_argument("--no-report", action="store_true", help="write the table only")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.scheduler and args.workers:
        return _fail("--workers is for the LocalCluster; with --scheduler the cluster has its own workers")
    from ..core.campaign.execute import run_campaign
    from ..core.campaign.spec import CampaignSpec
    from .analyze import missing_dirs, prepare_out_dir, remove_empty
    made = missing_dirs(args.out) if args.out else []
    try:
        spec = CampaignSpec.from_yaml(args.spec, args.config_dir)
        prepare_out_dir(args.out, "campaign")
        st = run_campaign(spec, args.out, args.scheduler, args.workers, args.resume, args.batch_size,
                          progress=not args.no_progress, scheduler_timeout_s=args.scheduler_timeout,
                          worker_wait_s=args.worker_timeout)
    except (ConfigError, IllPosedError, ValueError) as exc:
        remove_empty(made)  # refused (an unreachable scheduler, gains of another configuration): no empty --out
        return _fail(exc)
    except KeyboardInterrupt:
        print("campaign: interrupted; finished batches are kept, continue with --resume", file=sys.stderr)
        return 130
    rate = st.runs_run / st.wall_s if st.wall_s > 0 else math.nan
    if st.tasks == 0:
        print(f"campaign {spec.name}: nothing to run, all {st.runs_total} runs are in the table (no cluster started); "
              f"{st.failures_total} failed; table {Path(args.out) / 'runs.parquet'}")
    else:
        print(f"campaign {spec.name}: {st.runs_run} runs in {st.wall_s:.1f} s ({rate:.2f} runs/s, {st.workers} workers, "
              f"{st.tasks} tasks of <= {st.batch_size} runs); {st.runs_done_before} already done; "
              f"{st.failures} failed ({st.failures_total} in the table)"
              + (f", {st.lost} of them lost with their worker (--resume runs them again)" if st.lost else "")
              + f"; table {Path(args.out) / 'runs.parquet'}")
    if not args.no_report:
        from ..core.campaign.report import write_report
        print(f"wrote {write_report(args.out)}")
    return 1 if st.failures_total else 0


def main_report(argv) -> int:
    ap = opts.Parser(prog="campaign report", description="report of an existing campaign result")
    ap.add_argument("dir", help="campaign results directory")
    args = ap.parse_args(argv)
    from ..core.campaign.report import write_report
    try:
        print(f"wrote {write_report(args.dir)}")
    except (ConfigError, OSError) as exc:
        return _fail(exc)
    return 0


def main_rerun(argv) -> int:
    ap = opts.Parser(prog="campaign rerun", description="re-run one run alone and compare with its row")
    ap.add_argument("dir", help="campaign results directory")
    ap.add_argument("index", type=opts.nonneg_int, help="run index")
    ap.add_argument("--config-dir", default=None, help="configuration directory (default: the campaign's own, "
                    "from DIR/campaign.json)")
    args = ap.parse_args(argv)
    from ..core.campaign.run import run_one
    from ..core.campaign.store import ResultDir
    try:
        rd = ResultDir(args.dir)
        # the campaign's own --config-dir by default (without it, a campaign run with --config-dir was
        # compared with the package config/'s runs: 'equal: false'), and a directory whose files differ refused
        spec = rd.spec(args.config_dir or rd.meta().get("config_dir"))
        rd.check_config(spec)
        t = rd.read()
        rows = [r for r in t.to_pylist() if r["index"] == args.index]
        if not rows:
            return _fail(f"run {args.index} is not in {args.dir}")
        new = run_one(spec, args.index)
    except (ConfigError, OSError) as exc:
        return _fail(exc)
    diff = {k: (rows[0][k], v) for k, v in new.items() if k != "wall_time_s" and rows[0].get(k) != v}
    print(json.dumps({"index": args.index, "status": new["status"], "equal": not diff,
                      "differences": {k: list(v) for k, v in diff.items()}}, indent=2, default=str))
    return 0 if not diff else 1


@opts.pipe_safe
def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        return main_report(argv[1:])
    if argv and argv[0] == "rerun":
        return main_rerun(argv[1:])
    return main_run(argv)


if __name__ == "__main__":
    sys.exit(main())
