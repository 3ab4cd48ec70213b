"""Write foxglove/eha_ftc.json, the Foxglove layout of the EHA graph (one source for the file).

    python tools/foxglove_layout.py            # rewrites foxglove/eha_ftc.json
    python tools/foxglove_layout.py --check    # exit 1 if the file differs from what this writes

Classic Foxglove layout JSON ("Layouts" > "Import from file"): panels in ``configById``, their
arrangement in ``layout``. Plots use the header stamp, so a lockstep bag (log time = t_k) and
live_view (receive time) show the same time line. Topics: docs/interfaces.md.
"""
import argparse
import json
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "foxglove" / "eha_ftc.json"

#: (panel id, title, y label, [(message path, label, colour)])
PLOTS = [
    ("Plot!position", "Position vs reference", "position [m]", [
        ("/eha/reference.position[0]", "reference", "#2ca02c"),
        ("/eha/truth/joint_state.position[0]", "true position", "#1f77b4"),
        ("/eha/estimate/joint_state.position[0]", "estimated position", "#ff7f0e"),
    ]),
    ("Plot!fault", "Injected fault vs its estimate (rod side)", "fault [Pa]", [
        ("/eha/fault/injected/rod_pressure.fluid_pressure", "injected", "#2ca02c"),
        ("/eha/estimate/alpha.effort[0]", "estimate f_hat", "#d62728"),
    ]),
    ("Plot!alpha", "Compensation coefficient alpha", "alpha [-]", [
        ("/eha/estimate/alpha.position[0]", "alpha", "#9467bd"),
    ]),
    ("Plot!pressures", "Chamber pressures", "pressure [Pa]", [
        ("/eha/truth/head_pressure.fluid_pressure", "head, true", "#1f77b4"),
        ("/eha/sensors/head_pressure.fluid_pressure", "head, sensor (after faults)", "#aec7e8"),
        ("/eha/truth/rod_pressure.fluid_pressure", "rod, true", "#d62728"),
        ("/eha/sensors/rod_pressure.fluid_pressure", "rod, sensor (after faults)", "#ff9896"),
    ]),
]
DIAGNOSTICS = "DiagnosticSummary!diagnostics"


def plot_config(title, ylabel, series):
    return {
        "title": title,
        "paths": [{"value": path, "label": label, "color": colour, "enabled": True,
                   "timestampMethod": "headerStamp"} for path, label, colour in series],
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
        "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
        "xAxisVal": "timestamp", "yAxisLabel": ylabel, "sidebarDimension": 240,
    }


def layout() -> dict:
    """The layout as a dict: four synced plots left (2 x 2), diagnostics on the right."""
    config = {pid: plot_config(title, ylabel, series) for pid, title, ylabel, series in PLOTS}
    config[DIAGNOSTICS] = {"minLevel": 0, "pinnedIds": [], "hardwareIdFilter": "",
                           "topicToRender": "/diagnostics", "sortByLevel": True}
    ids = [p[0] for p in PLOTS]
    plots = {"direction": "column", "splitPercentage": 50,
             "first": {"direction": "row", "first": ids[0], "second": ids[1]},
             "second": {"direction": "row", "first": ids[2], "second": ids[3]}}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": {"direction": "row", "splitPercentage": 75, "first": plots,
                       "second": DIAGNOSTICS}}


def text() -> str:
    return json.dumps(layout(), indent=2) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare with the committed file")
    args = ap.parse_args(argv)
    if args.check:
        same = OUT.is_file() and OUT.read_text() == text()
        print(f"{OUT}: {'up to date' if same else 'differs: run tools/foxglove_layout.py'}")
        return 0 if same else 1
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text())
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
