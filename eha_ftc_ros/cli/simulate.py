"""simulate: run a scenario offline, without and with FTC; print the Table 1/2 analogue,
write results.json and the figures."""
from __future__ import annotations

import sys

from ..core import metrics
from ..core.analysis import IllPosedError
from ..core.params import ConfigError
from ..core.simulate import Scenario, load_setup, package_config_dir, results_for, run
from .options import Parser, pipe_safe


@pipe_safe
def main(argv=None) -> int:
    ap = Parser(prog="simulate", description=__doc__)
    ap.add_argument("scenario", nargs="?", default=str(package_config_dir() / "scenarios" / "paper.yaml"),
                    help="scenario YAML (default: the paper scenario)")
    ap.add_argument("--out", default=None,
                    help="output directory (default: results/<the scenario file's name>, e.g. results/paper_noise)")
    ap.add_argument("--config-dir", default=None, help="directory with eha_params.yaml, estimator.yaml, "
                    "controller.yaml and uio_gains.yaml (default: the package's config/)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)
    try:
        sc = Scenario.from_yaml(args.scenario)
        setup = load_setup(sc, args.config_dir)
    except (ConfigError, IllPosedError) as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    from .analyze import default_out, prepare_out_dir
    try:
        out = prepare_out_dir(default_out(args.scenario, args.out), "simulate")
    except ValueError as exc:
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    try:
        no_ftc = run(setup, ftc=False)
        ftc = run(setup, ftc=True)
    except KeyboardInterrupt:  # Ctrl-C during the runs: one line, not a numba/numpy traceback
        print(f"simulate: interrupted, nothing written to {out}", file=sys.stderr)
        return 130
    res = results_for(setup, no_ftc, ftc)
    print(metrics.format_table(res))
    path = metrics.write_results(out / "results.json", res)
    print(f"wrote {path}")
    if not args.no_figures:
        from ..core.figures import make_figures
        try:
            figs = make_figures(no_ftc, ftc, out / "figures", sc.name)
        except KeyboardInterrupt:
            print(f"simulate: interrupted while writing the figures ({path} is complete)", file=sys.stderr)
            return 130
        print(f"wrote {len(figs)} figures to {out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
