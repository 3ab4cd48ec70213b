"""PNG figures analogous to the paper's Figs. 3-19, one function per figure kind."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FIGURES = ("position", "velocity", "pressures", "residual", "fault", "position_error")
SETTLE_S = 0.5  # observer start-up transient: kept in the plot, but left out of the y-range


def _focus(ax, t, arrays, note: str) -> None:
    """Set the y-range from samples after SETTLE_S so the start-up transient does not hide the run."""
    m = t >= SETTLE_S
    vals = np.concatenate([np.ravel(a[m]) for a in arrays]) if m.any() else np.zeros(1)
    lo, hi = float(np.min(vals)), float(np.max(vals))
    pad = 0.1 * max(hi - lo, 1e-9)
    ax.set_ylim(lo - pad, hi + pad)
    ax.text(0.01, 0.02, note, transform=ax.transAxes, fontsize=7, color="gray")


def _legend(ax) -> None:
    """The legend right of the axes: inside, it hid the curves' last peak (the traces fill the
    whole time axis, so no corner of it is free)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0, fontsize=8)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure(log, kind: str, title_suffix: str, path: Path) -> Path:
    """One figure of ``kind`` (see FIGURES) for a run log (simulate.RunLog or compatible)."""
    t = log.t
    fig, ax = plt.subplots(figsize=(9, 3.6))
    if kind == "position":
        ax.plot(t, log.x_ref * 1e3, "r-", lw=1.2, label="reference $x_{ref}$")
        ax.plot(t, log.x[:, 0] * 1e3, "b-", lw=1.0, label="piston position $x_p$")
        ax.set_ylabel("position [mm]")
        ax.set_title(f"Piston position vs reference ({title_suffix})")
    elif kind == "velocity":
        ax.plot(t, log.x[:, 1] * 1e3, "b-", lw=1.0, label="velocity $\\dot{x}_p$")
        ax.plot(t, log.xhat[:, 1] * 1e3, "g--", lw=1.0, label="UIO estimate")
        _focus(ax, t, [log.x[:, 1] * 1e3, log.xhat[:, 1] * 1e3], f"y-range from t >= {SETTLE_S} s")
        ax.set_ylabel("velocity [mm/s]")
        ax.set_title(f"Piston velocity and its estimate ({title_suffix})")
    elif kind == "pressures":
        ax.plot(t, log.y[:, 1] / 1e5, "b-", lw=1.0, label="$P_h$ measured")
        ax.plot(t, log.y[:, 2] / 1e5, "m-", lw=1.0, label="$P_r$ measured")
        ax.plot(t, log.x[:, 2] / 1e5, "c:", lw=1.0, label="$P_h$ true")
        ax.plot(t, log.x[:, 3] / 1e5, "k:", lw=1.0, label="$P_r$ true")
        ax.set_ylabel("pressure [bar]")
        ax.set_title(f"Chamber pressure feedback ({title_suffix})")
    elif kind == "residual":
        for j, name in enumerate(log.measured):
            ax.plot(t, log.residual[:, j], lw=1.0, label=f"$r$ {name}")
        _focus(ax, t, [log.residual], f"y-range from t >= {SETTLE_S} s (observer start-up off scale)")
        ax.set_ylabel("residual $y - C\\hat{x}$ [Pa]")
        ax.set_title(f"Residual, Eq. (40) ({title_suffix})")
    elif kind == "fault":
        for j, name in enumerate(log.faulty_sensors):
            ax.plot(t, log.f_true[:, j], "g-", lw=1.5, label=f"injected fault ({name})")
            ax.plot(t, log.fhat[:, j], "r--", lw=1.0, label=f"estimate $\\hat{{f}}$ ({name})")
        _focus(ax, t, [log.f_true, log.fhat], f"y-range from t >= {SETTLE_S} s (observer start-up off scale)")
        ax.set_ylabel("fault [Pa]")
        ax.set_title(f"Pressure-sensor fault and its estimate ({title_suffix})")
    elif kind == "position_error":
        ax.plot(t, (log.x[:, 0] - log.x_ref) * 1e3, "b-", lw=1.0, label="$x_p - x_{ref}$")
        ax.set_ylabel("position error [mm]")
        ax.set_title(f"Piston position error ({title_suffix})")
    else:
        plt.close(fig)
        raise ValueError(f"unknown figure kind {kind!r}; known: {FIGURES}")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def comparison_figure(no_ftc, ftc, path: Path, title: str) -> Path:
    """Position error without and with FTC on one axis."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(no_ftc.t, (no_ftc.x[:, 0] - no_ftc.x_ref) * 1e3, "r-", lw=1.0, label="without FTC")
    ax.plot(ftc.t, (ftc.x[:, 0] - ftc.x_ref) * 1e3, "b-", lw=1.0, label="with FTC")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [mm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def make_figures(no_ftc, ftc, out_dir, scenario: str = "") -> list[Path]:
    """All figures for a scenario's two runs into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for log, tag, label in ((no_ftc, "no_ftc", "without FTC"), (ftc, "ftc", "with FTC")):
        for kind in FIGURES:
            paths.append(figure(log, kind, f"{scenario}, {label}" if scenario else label,
                                out / f"{tag}_{kind}.png"))
    paths.append(comparison_figure(no_ftc, ftc, out / "position_error_comparison.png",
                                   f"Position error without and with FTC ({scenario})"))
    return paths
