"""Regenerate the README picture: the paper run's position error without and with FTC.

    python tools/readme_figure.py          # -> docs/figures/position_error.png (~25 s of CPU)

Runs the offline loop (``simulate``'s core, the same numbers as results.json) on the paper
scenario with the package's config, and draws it with ``core.figures.comparison_figure``.
Run it again after the gains or the estimator change.
"""
import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

OUT = REPO / "docs" / "figures" / "position_error.png"


def main(argv=None) -> int:
    from eha_ftc_ros.core.figures import comparison_figure
    from eha_ftc_ros.core.simulate import Scenario, load_setup, package_config_dir, run
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(package_config_dir() / "scenarios" / "paper.yaml"))
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    sc = Scenario.from_yaml(args.scenario)
    setup = load_setup(sc, None)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    comparison_figure(run(setup, ftc=False), run(setup, ftc=True), out,
                      f"Position error without and with FTC ({sc.name} scenario)")
    print(f"wrote {out} ({out.stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
