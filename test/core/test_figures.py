"""The run figures: every PNG written, and the legends clear of the curves."""
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from eha_ftc_ros.core import figures  # noqa: E402
from eha_ftc_ros.core.simulate import Scenario, load_setup, run  # noqa: E402

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_make_figures_writes_every_figure_of_both_runs(tmp_path):
    sc = Scenario.from_yaml(CONFIG / "scenarios" / "paper.yaml")
    sc.duration_s, sc.windows_s = 1.0, [[0.0, 1.0]]
    setup = load_setup(sc)
    paths = figures.make_figures(run(setup, ftc=False), run(setup, ftc=True), tmp_path, "short")
    assert len(paths) == 13 and len({p.name for p in paths}) == 13
    for p in paths:
        img = plt.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 800, (p.name, img.shape)


def test_the_legend_sits_right_of_the_axes_not_on_the_last_peak():
    """Inside the axes ('upper right') it covered the last peak of the position traces, which
    fill the whole time axis."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    t = np.linspace(0.0, 25.0, 2501)
    ax.plot(t, 20.0 * np.sin(2 * np.pi * t / 5.0), label="reference $x_{ref}$")
    figures._legend(ax)
    fig.tight_layout()
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    box, axes_box = ax.get_legend().get_window_extent(r), ax.get_window_extent(r)
    assert box.x0 >= axes_box.x1, (box, axes_box)     # outside the plotting area
    assert box.x1 <= fig.bbox.x1 + 0.5                # and still in the figure (tight_layout made room)
    plt.close(fig)
