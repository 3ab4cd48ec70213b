"""analyze: the metrics table (Table 1/2 analogue, per window), results.json and the figures of
``simulate``, computed from recorded bags alone (no ROS graph, no DDS).

    analyze DIR/bags --out DIR2              # run_scenario's bags (DIR/bags/no_ftc + ftc)
    analyze BAG_NO_FTC BAG_FTC --out DIR2    # two run bags: results.json as simulate writes it
    analyze BAG --out DIR2                   # one run: its per-run metrics (results.json
                                             # {"scenario", ..., "run", "metrics"}) and figures

The scenario and the config come from the YAML the recorder attached to the bag
(run_scenario attaches them); --scenario / --config-dir override them. Outputs are written
to a temporary directory and moved into --out only when complete. Exit codes: 0 ok,
2 bad input (missing / corrupt / truncated bag, a needed topic missing, bad scenario).

--partial (and a realtime run's bags): the samples present on every topic are scored; WARNING
lines and results.json's "coverage" say which are missing, per window; two runs are scored on
the samples both have. A namespaced actuator's bag (/left_aileron/eha/...) is read as such;
--namespace picks one of several. Progress (messages read, ETA) goes to stdout, as run_scenario's.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from .options import Parser, pipe_safe
from .progress import Progress


def _resolve_inputs(paths):
    """[(tag or None, bag path)]: expands a run_scenario bags/ (or out) directory."""
    if len(paths) == 1:
        p = Path(paths[0])
        for base in (p, p / "bags"):
            if (base / "no_ftc").is_dir() and (base / "ftc").is_dir():
                return [("no_ftc", base / "no_ftc"), ("ftc", base / "ftc")]
        return [(None, p)]
    if len(paths) == 2:
        return [("no_ftc", Path(paths[0])), ("ftc", Path(paths[1]))]
    raise ValueError("give one bag, two bags (no FTC, FTC) or a run_scenario bags directory")


def publish_outputs(tmp: Path, out: Path) -> None:
    """Move every entry of ``tmp`` into ``out`` (replacing), then remove ``tmp``."""
    out.mkdir(parents=True, exist_ok=True)
    for entry in tmp.iterdir():
        dst = out / entry.name
        if dst.is_dir() and not dst.is_symlink():
            shutil.rmtree(dst)
        elif dst.exists():
            dst.unlink()
        os.replace(entry, dst)
    shutil.rmtree(tmp, ignore_errors=True)


def staging_dir(out: Path, tool: str) -> Path:
    """A new temporary directory beside ``out`` for outputs that :func:`publish_outputs` moves
    into place when complete. ValueError with one line naming the path and the cause if
    ``out`` cannot be written (a regular file in the way, read-only, /proc, ...) or is empty
    (``--out ""``, an unset shell variable: Path("") is the current directory)."""
    if not str(out).strip():
        raise ValueError(f"--out {str(out)!r}: is empty, give the output directory")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r}: exists and is not a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {str(out)!r}: {str(parent)!r} is a file, not a directory")
            break
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.{tool}.", dir=out.parent))
    except OSError as err:
        raise ValueError(f"--out {str(out)!r}: cannot write in {str(out.parent)!r}: "
                         f"{err.strerror or err}") from None


def default_out(scenario, out) -> str:
    """``--out``, or results/<the scenario file's name> when it is not given (simulate, run_scenario):
    a fixed default put every scenario's results over the previous one's."""
    return str(Path("results") / Path(scenario).stem) if out is None else out


def prepare_out_dir(out, tool: str) -> Path:
    """``out`` created (with its parents) for a tool that writes into it directly; checked first
    as :func:`staging_dir` checks it, so a bad ``--out`` is one line (ValueError) before any work."""
    staging_dir(out, tool).rmdir()
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {str(out)!r}: cannot be created: {err.strerror or err}") from None
    return out


def missing_dirs(out) -> list:
    """``out`` and those of its parents that do not exist yet, deepest first (what
    :func:`prepare_out_dir` will create; :func:`remove_empty` takes them back)."""
    made, p = [], Path(out).absolute()
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    return made


def remove_empty(dirs) -> None:
    """Remove the directories of :func:`missing_dirs` again, deepest first, as long as they are
    empty: a refused run leaves no empty --out behind."""
    for d in dirs:
        try:
            d.rmdir()
        except OSError:  # not empty (something was written) or already gone
            break


def write_error(out: Path, err: OSError) -> ValueError:
    """The one-line error for a failed write into the staging directory of ``out``."""
    return ValueError(f"--out {str(out)!r}: writing failed: {err.strerror or err} "
                      "(nothing was written)")


def analyze(paths, out, scenario=None, config_dir=None, figures=True, partial=False, quiet=False,
            namespace=None) -> dict:
    """Do the work of the CLI; returns the results dict. Raises BagError / ConfigError.
    ``namespace``: the actuator of a bag that holds several (default: the bag's only one)."""
    from ..bag.runlog import (bag_custom_data, bag_is_ftc, open_bag, run_namespace, runlog_from_bag,
                              setup_from_bag)
    from ..core import metrics
    from ..core.simulate import results_for, run_summary
    inputs = _resolve_inputs(paths)
    tmp = staging_dir(out, "analyze")  # before Path(): Path("") would be the current directory
    out = Path(out)
    try:
        logs, setup, sc = {}, None, None
        readers = [(tag, open_bag(p)) for tag, p in inputs]  # all bags checked before any work
        spaces = {id(r): run_namespace(r, namespace) for _tag, r in readers}
        if len(readers) == 2 and (scenario is None or config_dir is None):
            _same_run_setup(readers[0][1], readers[1][1], scenario is None, config_dir is None)
        for tag, reader in readers:
            if setup is None:
                setup, sc = setup_from_bag(reader, scenario, config_dir, workdir=tmp / ".setup")
            recorded = bag_is_ftc(reader, spaces[id(reader)])
            if tag is not None and recorded is not None and recorded != (tag == "ftc"):
                given = "the FTC run" if tag == "ftc" else "the no-FTC run"
                raise ValueError(f"bag {str(reader.path)!r} is the {'FTC' if recorded else 'no-FTC'} run, given as "
                                 f"{given} (give two bags in the order no FTC, FTC)")
            ftc = recorded if tag is None else tag == "ftc"
            if tag is None:  # one bag: its own record says; neither custom_data nor diagnostics: unknown
                tag = "ftc" if ftc else "no_ftc" if ftc is not None else "unknown"
            realtime = bag_custom_data(reader).get("mode") == "realtime"  # re-sent samples, runs past the end
            prog = None if quiet else Progress(f"reading {tag}", 1, stream=sys.stdout, unit="messages",
                                               rate_unit="messages/s")

            def show(done, total, prog=prog):
                prog.total = total
                prog.update(done)
            try:
                logs[tag] = runlog_from_bag(reader, setup, bool(ftc), strict=not (partial or realtime),
                                            namespace=spaces[id(reader)], progress=show if prog else None)
            finally:
                if prog is not None:
                    prog.close()
        shutil.rmtree(tmp / ".setup", ignore_errors=True)
        T = setup.plant_cfg.sample_period_s
        n_run = int(round(sc.duration_s / T)) + 1
        cover = {t: sample_coverage(lg.t, T, n_run, sc.windows_s) for t, lg in logs.items()}
        cover = {t: c for t, c in cover.items() if c["missing"]}
        common = None
        if len(logs) == 2 and cover:  # compare like with like: both runs on the samples both have
            common = common_samples(logs["no_ftc"], logs["ftc"], T)
            if len(common["no_ftc"].t) == 0:
                raise ValueError("the two runs have no sample in common: nothing to compare")
            logs = common
        coverage = coverage_lines(cover, len(logs["no_ftc"].t) if common else None, n_run)
        if len(inputs) == 2:
            res = results_for(setup, logs["no_ftc"], logs["ftc"])
            text = metrics.format_table(res)
        else:
            (tag, log), = logs.items()
            summary = run_summary(log, sc.windows_s, setup.gate_params.arm_after_s, sc.faults)  # as results_for
            res = metrics.to_json_types({
                "scenario": sc.name, "sample_period_s": setup.plant_cfg.sample_period_s,
                "windows_s": sc.windows_s, "run": tag, "ftc_enabled": None if tag == "unknown" else log.ftc,
                "metrics": summary, "faulty_sensors": list(log.faulty_sensors),
                "measured_outputs": list(log.measured), "duration_s": sc.duration_s,
                "bag": str(inputs[0][1])})
            text = format_single(res)
        coverage = given_setup_warnings(readers[0][1], scenario, config_dir) + coverage
        if "unknown" in logs:
            coverage.insert(0, f"bag {str(inputs[0][1])!r} does not say whether FTC was on (no custom_data "
                               "ftc_enabled, no controller diagnostics): run 'unknown'")
        if coverage:  # a partial or realtime bag with gaps: say what the metrics rest on
            text += "\n" + "\n".join("WARNING " + c for c in coverage)
            res["warnings"] = list(res.get("warnings") or []) + coverage  # results.json says it too
            # per run: samples present / expected, in all and per window; two runs: both scored on
            # the scored_samples they have in common
            if cover:
                res["coverage"] = {t: {**c, **({"scored_samples": len(logs["no_ftc"].t)} if common else {})}
                                   for t, c in cover.items()}
        metrics.write_results(tmp / "results.json", res)
        (tmp / "table.txt").write_text(text + "\n")
        if figures:
            from ..core.figures import FIGURES, figure, make_figures
            if len(inputs) == 2:
                make_figures(logs["no_ftc"], logs["ftc"], tmp / "figures", sc.name)
            else:
                (tag, log), = logs.items()
                (tmp / "figures").mkdir()
                label = "FTC on or off unknown" if tag == "unknown" else "with FTC" if log.ftc else "without FTC"
                for kind in FIGURES:
                    figure(log, kind, f"{sc.name}, {label}", tmp / "figures" / f"{tag}_{kind}.png")
        publish_outputs(tmp, out)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_error(out, err) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not quiet:
        print(text, flush=True)
    return res


def given_setup_warnings(reader, scenario, config_dir) -> list:
    """A line for a --scenario / --config-dir that differs from what the bag says it was recorded
    with (its attachments): the run is then scored against another scenario's faults and windows
    (or another configuration) than it ran, which may be meant, but must not pass unnoticed."""
    import yaml
    att = reader.attachments() if (scenario is not None or config_dir is not None) else {}

    def same(a: bytes, b: bytes) -> bool:
        try:
            return yaml.safe_load(a) == yaml.safe_load(b)
        except yaml.YAMLError:
            return a == b
    out = []
    if scenario is not None and "scenario.yaml" in att and not same(att["scenario.yaml"], Path(scenario).read_bytes()):
        out.append(f"--scenario {scenario} is not the scenario the bag {str(reader.path)!r} was recorded with "
                   "(its attached scenario.yaml): the run is scored against the given one")
    if config_dir is not None:
        differ = [k[len("config/"):] for k, v in sorted(att.items()) if k.startswith("config/")
                  and (Path(config_dir) / k[len("config/"):]).is_file()
                  and not same(v, (Path(config_dir) / k[len("config/"):]).read_bytes())]
        if differ:
            out.append(f"--config-dir {config_dir}: {', '.join(differ)} differ{'s' if len(differ) == 1 else ''} "
                       f"from the configuration the bag {str(reader.path)!r} was recorded with")
    return out


def sample_coverage(t, T: float, n_run: int, windows) -> dict:
    """How many of the run's samples 0..n_run-1 a log ``t`` (s) has, in all and per window (the
    windows as metrics.window_max_abs takes them: lo <= t < hi, the last one with hi)."""
    import numpy as np
    k = np.rint(np.asarray(t, dtype=float) / T).astype(np.int64)
    full = np.arange(n_run) * T
    per = []
    for i, (lo, hi) in enumerate(windows):
        last = i == len(windows) - 1

        def inside(v):
            return (v >= lo - 1e-12) & ((v <= hi + 1e-12) if last else (v < hi - 1e-12))
        want, have = int(np.count_nonzero(inside(full))), int(np.count_nonzero(inside(k * T)))
        per.append({"window_s": [float(lo), float(hi)], "samples": have, "expected": want})
    return {"samples": int(len(k)), "expected": int(n_run), "missing": int(n_run - len(k)),
            "windows": per}


def common_samples(a, b, T: float) -> dict:
    """{"no_ftc": a, "ftc": b} restricted to the samples both RunLogs have."""
    import dataclasses

    import numpy as np
    ka, kb = (np.rint(lg.t / T).astype(np.int64) for lg in (a, b))
    keep = np.intersect1d(ka, kb)

    def cut(lg, k):
        m = np.isin(k, keep)
        return dataclasses.replace(lg, **{f.name: getattr(lg, f.name)[m] for f in dataclasses.fields(lg)
                                          if isinstance(getattr(lg, f.name), np.ndarray)
                                          and len(getattr(lg, f.name)) == len(k)})
    return {"no_ftc": cut(a, ka), "ftc": cut(b, kb)}


def coverage_lines(cover: dict, common, n_run: int) -> list:
    """The WARNING lines of a run with missing samples: how many, which windows rest on part of
    their samples (their max |e| is a lower bound there) and, for two runs, the common samples."""
    lines = []
    for tag, c in cover.items():
        short = [f"{w['window_s'][0]:g}-{w['window_s'][1]:g} s {w['samples']} of {w['expected']}"
                 for w in c["windows"] if w["samples"] < w["expected"]]
        lines.append(f"{tag}: {c['samples']} of {n_run} samples complete on every topic "
                     f"({c['missing']} missing); windows scored on part of their samples: "
                     + ", ".join(short))
    if common is not None:
        lines.append(f"both runs scored on the {common} samples present in both")
    return lines


def _same_run_setup(a, b, scenario: bool, config: bool) -> None:
    """Two bags to compare carry the same scenario and configuration (the attachments run_scenario
    gives them), or ValueError naming what differs: the no-FTC bag's setup is the one both runs
    are scored with, so a pair from two scenarios gave a table of one scenario's windows for another's
    run.  ``scenario`` / ``config``: compare that part (the user did not give it)."""
    att = [r.attachments() for r in (a, b)]

    def wanted(name):
        return (scenario and name == "scenario.yaml") or (config and name.startswith("config/"))
    names = sorted({n for d in att for n in d if wanted(n)})
    for r, d, other in ((a, att[0], att[1]), (b, att[1], att[0])):
        if not any(wanted(n) for n in d) and any(wanted(n) for n in other):  # nothing to compare with
            raise ValueError(f"bag {str(r.path)!r} carries no scenario/config attachments (recorded without "
                             "run_scenario, or recovered by an older 'bag recover'), so it cannot be checked "
                             "against the other: give --scenario and --config-dir to score both with one setup")
    differ = [n for n in names if att[0].get(n) != att[1].get(n)]
    if differ:
        raise ValueError(f"bags {str(a.path)!r} and {str(b.path)!r} were recorded from different setups "
                         f"({', '.join(differ)} differ{'s' if len(differ) == 1 else ''}): give the two runs "
                         "of one run_scenario, or --scenario and --config-dir to score both with one setup")


def format_single(res: dict) -> str:
    m = res["metrics"]
    lines = [f"scenario: {res['scenario']}  run: {res['run']}  (T = {res['sample_period_s']} s)",
             f"{'window [s]':>13} | {'max |e| [mm]':>12}", "-" * 30]
    for (lo, hi), e in zip(res["windows_s"], m["e_max_mm"]):
        lines.append(f"{f'{lo:g}-{hi:g}':>13} | {'n/a' if e is None else f'{e:.5f}':>12}")  # None: window past the run
    lines.append("-" * 30)
    lines.append(f"mean |e| [mm]: {m['mean_abs_error_mm']:.5f}   rmse [mm]: {m['rmse_mm']:.5f}")
    fe = m.get("fault_estimate_max_error_pa")
    dd = m.get("detection_delay_s")
    lines.append(f"fault estimate max error [Pa]: {'n/a' if fe is None else f'{fe:.1f}'}   "
                 f"detection delay [s]: {'n/a' if dd is None else f'{dd:.3f}'}")
    return "\n".join(lines)


@pipe_safe
def main(argv=None) -> int:
    ap = Parser(prog="analyze", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bag directory/.mcap (one run), two bags (no FTC, FTC), "
                    "or run_scenario's DIR/bags")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--scenario", default=None, help="scenario YAML (default: the one attached to the bag)")
    ap.add_argument("--config-dir", default=None, help="config directory (default: attached to the bag)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--partial", action="store_true",
                    help="accept bags that miss samples (realtime runs): use the samples on every topic")
    ap.add_argument("--namespace", default=None, metavar="NS",
                    help="the actuator to score in a bag of several (/left_aileron/eha/...: left_aileron); "
                         "default: the bag's only one")
    args = ap.parse_args(argv)
    from ..bag.errors import BagError
    from ..core.params import ConfigError
    try:
        from ..core.analysis import IllPosedError
    except ImportError:  # pragma: no cover
        IllPosedError = ConfigError
    t0 = time.perf_counter()
    try:
        analyze(args.bags, args.out, args.scenario, args.config_dir, not args.no_figures, args.partial,
                namespace=args.namespace)
    except (BagError, ConfigError, IllPosedError, ValueError, OSError) as exc:
        print(f"analyze: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # Ctrl-C: one line (the staging directory is removed, --out untouched)
        print(f"analyze: interrupted, nothing written to {args.out}", file=sys.stderr)
        return 130
    print(f"wrote {Path(args.out) / 'results.json'} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
