"""The open-loop replay's figure: every axis says its unit."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from eha_ftc_ros.cli.open_loop import open_loop_plot  # noqa: E402
from eha_ftc_ros.core.simulate import Scenario, load_setup, run  # noqa: E402


def test_open_loop_plot_axes_have_units(tmp_path, monkeypatch):
    """The middle panel (new - recorded) mixes the fault estimate in Pa and the position estimate in
    um; its y label was 'new - recorded' with no unit, and the fault-estimate legend had none."""
    sc = Scenario.from_dict({"name": "ol", "duration_s": 1.0, "windows_s": [[0.0, 1.0]],
                             "faults": [{"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.6,
                                         "magnitude": 6000.0}]})
    log = run(load_setup(sc), True)
    new = {"fhat": log.fhat + 1.0, "alpha": log.alpha, "xhat": log.xhat}
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))   # keep the figure to read it
    path = open_loop_plot(log, new, tmp_path / "open_loop.png", "t")
    assert path.stat().st_size > 10_000
    ax = kept[0].axes
    assert [a.get_ylabel() for a in ax] == ["fault [Pa]", "new - recorded [Pa; um]", "alpha"]
    labels = [t.get_text() for t in ax[1].get_legend().get_texts()]
    assert labels == ["fault estimate (rod_pressure) [Pa]", "position estimate [um]"]
