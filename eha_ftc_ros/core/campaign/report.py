"""Campaign statistics and the report: DIR/report.md, PNG figures, and DIR/worst/ with the scenario
YAML of each of the worst runs (``simulate DIR/worst/run_XXXXXX.yaml`` reproduces it).

Detection statistics are those of the FTC run (the system as deployed); "FTC worse" is a run whose
signed eta is negative in some window, whose RMSE is larger with FTC than without, or whose FTC
simulation alone diverged (``ftc_worse_mask``): a run whose max errors held while FTC made the
tracking worse on average is not hidden.  Probabilities carry a Wilson 95 % interval; the median
detection delay a distribution-free 95 % interval (binomial order statistics).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pyarrow as pa
import yaml

from ..params import ConfigError, load_yaml
from .spec import KINDS_WITHOUT_MAGNITUDE, NO_FAULT, axis_kind
from .store import ResultDir, atomic_write_bytes, is_lost_task

Z95 = 1.959963984540054
WORST_N = 10


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """(p, lo, hi): the proportion k/n and its Wilson score interval (NaNs when n = 0)."""
    if n == 0:
        return math.nan, math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return p, max(0.0, c - h), min(1.0, c + h)


def median_ci(x, z: float = Z95) -> tuple[float, float, float]:
    """(median, lo, hi): the sample median and its distribution-free ~95 % interval from the order
    statistics at n/2 -+ z sqrt(n)/2 (NaNs for an empty sample)."""
    v = np.sort(np.asarray([a for a in x if a is not None and math.isfinite(a)], dtype=float))
    n = v.size
    if n == 0:
        return math.nan, math.nan, math.nan
    j = max(0, int(math.floor(n / 2 - z * math.sqrt(n) / 2)))
    k = min(n - 1, int(math.ceil(n / 2 + z * math.sqrt(n) / 2)))
    return float(np.median(v)), float(v[j]), float(v[k])


class Table:
    """Column access to the campaign table: ``t[name]`` is a numpy array (None -> NaN for numbers)."""

    def __init__(self, table: pa.Table):
        self.raw = table
        self.cols = table.to_pydict()
        self.n = table.num_rows

    def __contains__(self, name: str) -> bool:
        return name in self.cols

    def num(self, name: str) -> np.ndarray:
        return np.array([math.nan if v is None else float(v) for v in self.cols[name]], dtype=float)

    def obj(self, name: str) -> np.ndarray:
        return np.array(self.cols[name], dtype=object)

    def axes(self) -> list[str]:
        out = []
        for c in self.cols:
            try:
                axis_kind(c)
                out.append(c)
            except ValueError:
                pass
        return out


def fault_kind_of(t: Table) -> np.ndarray:
    """The fault kind of each run (the fault.kind axis, else the scenario's first fault)."""
    if "fault.kind" in t:
        return t.obj("fault.kind")
    out = []
    for s in t.cols["scenario"]:
        f = (json.loads(s).get("faults") or [{}]) if s else [{}]
        out.append(f[0].get("kind", NO_FAULT) if f else NO_FAULT)
    return np.array(out, dtype=object)


def ftc_diverged_alone(t: Table) -> np.ndarray:
    """Runs whose FTC simulation diverged (or blew up) while the no-FTC one did not: the message of
    such a row starts with 'ftc:' (run.run_one names 'no_ftc: ...; ftc: ...' when both did)."""
    msg = t.obj("message")
    return (t.obj("status") == "diverged") & np.array([str(m or "").startswith("ftc:") for m in msg], dtype=bool)


def ftc_worse_mask(t: Table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(worse, judged, rmse_worse) per run: worse = an ok run where FTC's max error is larger in some
    window (``ftc_worse``) or its RMSE is larger (rmse_improvement_percent < 0), or a run whose FTC
    simulation alone diverged; judged = the runs the share is taken over (ok, or diverged alone).
    The RMSE test is any amount, as results_for's window test is (run.WORSE_TOLERANCE_PERCENT only
    applies to old rows without ftc_worse_windows): both simulations see the same noise, so FTC
    that does nothing (alpha 0) gives exactly 0 and a negative value is the compensation's doing."""
    ok = t.obj("status") == "ok"
    imp = t.num("rmse_improvement_percent")
    rmse_worse = ok & np.isfinite(imp) & (imp < 0)
    alone = ftc_diverged_alone(t)
    worse = (np.array([bool(w) for w in t.obj("ftc_worse")], dtype=bool) & ok) | rmse_worse | alone
    return worse, ok | alone, rmse_worse


def statistics(t: Table) -> dict:
    """The headline numbers and per-kind table of a campaign (plain types)."""
    status = t.obj("status")
    ok = status == "ok"
    kinds = fault_kind_of(t)
    missed = t.obj("ftc.missed_detection")
    faulty = ok & np.array([m is not None for m in missed])
    detected = faulty & np.array([m is False for m in missed])
    delay = t.num("ftc.detection_delay_s")
    fa = t.num("ftc.false_alarm_rate")
    free = ok & (kinds == NO_FAULT)
    imp = t.num("rmse_improvement_percent")
    clean = faulty & (fa == 0)          # no alarm in the fault-free part: detection is not inherited
    # FTC worse: some window, the RMSE, or the FTC run diverged where no FTC did not (before, such a
    # run was only "diverged", and the share of runs where FTC is worse was taken over the ok runs alone)
    alone = ftc_diverged_alone(t)
    worse_b, judged, rmse_worse = ftc_worse_mask(t)
    out: dict[str, Any] = {
        "runs": t.n, "ok": int(ok.sum()), "diverged": int((status == "diverged").sum()),
        "error": int((status == "error").sum()),
        "faulty_runs": int(faulty.sum()), "fault_free_runs": int(free.sum()),
        "detection_probability": wilson(int(detected.sum()), int(faulty.sum())),
        "detection_probability_without_false_alarm": wilson(int((detected & clean).sum()), int(clean.sum())),
        "median_detection_delay_s": median_ci(delay[detected]),
        "p90_detection_delay_s": (float(np.percentile(delay[detected & np.isfinite(delay)], 90))
                                  if (detected & np.isfinite(delay)).any() else math.nan),
        "false_alarm_rate_mean": float(np.nanmean(fa[ok])) if np.isfinite(fa[ok]).any() else math.nan,
        "fault_free_runs_with_false_alarm": wilson(int(np.sum(fa[free] > 0)), int(np.isfinite(fa[free]).sum())),
        "ftc_worse_runs": wilson(int(worse_b.sum()), int(judged.sum())),
        # of the ok runs: RMSE worse with FTC (any amount; by more than 5 %)
        "ftc_rmse_worse_runs": wilson(int(rmse_worse.sum()), int(ok.sum())),
        "ftc_rmse_worse_5_percent_runs": int((rmse_worse & (imp < -5.0)).sum()),
        "ftc_diverged_alone_runs": int(alone.sum()),
        "median_rmse_improvement_percent": median_ci(imp[ok & (kinds != NO_FAULT)]),
        # the worst case next to each mean / median: a mean of 0.1 % can be one run at 100 %
        "false_alarm_rate_max": float(np.nanmax(fa[ok])) if np.isfinite(fa[ok]).any() else math.nan,
        "runs_with_false_alarm": wilson(int(np.sum(fa[ok] > 0)), int(np.isfinite(fa[ok]).sum())),
        "worst_rmse_improvement_percent": (float(np.nanmin(imp[ok & (kinds != NO_FAULT)]))
                                           if np.isfinite(imp[ok & (kinds != NO_FAULT)]).any() else math.nan),
        "wall_time_s_mean": float(np.nanmean(t.num("wall_time_s"))) if t.n else math.nan,
        "standin_metrics": sorted({s for v in t.cols.get("standin_metrics", []) if v for s in v.split(",")}),
    }
    per_kind = {}
    for k in sorted(set(kinds.tolist())):
        m = kinds == k
        fk, dk = faulty & m, detected & m
        per_kind[k] = {"runs": int(m.sum()), "ok": int((ok & m).sum()),
                       "detection_probability": wilson(int(dk.sum()), int(fk.sum())),
                       "median_detection_delay_s": median_ci(delay[dk])[0],
                       "median_rmse_improvement_percent": median_ci(imp[ok & m])[0],
                       "ftc_worse_fraction": wilson(int((worse_b & m).sum()), int((judged & m).sum()))[0],
                       "false_alarm_rate_mean": float(np.nanmean(fa[ok & m])) if np.isfinite(fa[ok & m]).any() else math.nan}
    out["per_kind"] = per_kind
    return out


# --------------------------------------------------------------------------------------------
# figures (each: title, axis labels with units, legend)
# --------------------------------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fig_detection_vs_magnitude(t: Table, path: Path, bins: int = 8) -> Path:
    """P(detected) (FTC run, Wilson 95 %) versus fault magnitude, one curve per fault kind."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    kinds = fault_kind_of(t)
    missed = t.obj("ftc.missed_detection")
    ok = t.obj("status") == "ok"
    faulty = ok & np.array([m is not None for m in missed])
    det = np.array([m is False for m in missed])
    if "fault.magnitude" in t:
        mag = np.abs(t.num("fault.magnitude"))
        fin = mag[faulty & np.isfinite(mag)]
        levels = np.unique(fin)
        if 0 < levels.size <= 12:        # a grid: one point per magnitude
            groups = [(v, v) for v in levels]
        else:                            # sampled: quantile bins
            edges = np.unique(np.quantile(fin, np.linspace(0, 1, bins + 1))) if fin.size else np.array([0.0, 1.0])
            groups = list(zip(edges[:-1], edges[1:]))
        styles = [("o", "-"), ("s", "--"), ("^", "-."), ("v", ":"), ("D", "-"), ("P", "--"), ("X", "-.")]
        for j, k in enumerate(sorted(set(kinds[faulty].tolist()) - set(KINDS_WITHOUT_MAGNITUDE))):
            m = faulty & (kinds == k)
            xs, ps, lo, hi = [], [], [], []
            for a, b in groups:
                sel = m & (mag >= a) & ((mag <= b) if b == groups[-1][1] else (mag < b)) if a != b else m & (mag == a)
                if sel.sum() == 0:
                    continue
                p, l, h = wilson(int((sel & det).sum()), int(sel.sum()))
                xs.append(float(np.mean(mag[sel])))
                ps.append(p)
                lo.append(max(0.0, p - l))      # rounding can put p a hair outside [l, h]
                hi.append(max(0.0, h - p))
            if xs:
                mk, ls = styles[j % len(styles)]
                ax.errorbar(xs, ps, yerr=[lo, hi], marker=mk, ls=ls, capsize=3, alpha=0.85, label=k)
        ax.set_xlabel("fault magnitude |m| [sensor units, Pa for pressures] (stuck, dropout, delay: no magnitude)")
        if np.nanmin(fin, initial=np.inf) > 0 and np.nanmax(fin, initial=0) / max(np.nanmin(fin, initial=np.inf), 1e-300) > 50:
            ax.set_xscale("log")
    else:
        ks = sorted(set(kinds[faulty].tolist()))
        for j, k in enumerate(ks):
            sel = faulty & (kinds == k)
            p, l, h = wilson(int((sel & det).sum()), int(sel.sum()))
            ax.errorbar([j], [p], yerr=[[max(0.0, p - l)], [max(0.0, h - p)]], marker="o", capsize=3, label=k)
        ax.set_xticks(range(len(ks)), ks)
        ax.set_xlabel("fault kind")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("detection probability (alpha > 0 while the fault is active)")
    ax.set_title("Detection probability vs fault magnitude, per kind (Wilson 95 %)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, ncol=2, title="fault kind")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_delay_histogram(t: Table, path: Path) -> Path:
    """Histogram of the detection delay (ms) of the detected faults, stacked by kind."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    kinds = fault_kind_of(t)
    d = t.num("ftc.detection_delay_s") * 1e3
    ok = t.obj("status") == "ok"
    sel = ok & np.isfinite(d)
    ks = sorted(set(kinds[sel].tolist()))
    if sel.any():
        hi = max(1.0, float(np.max(d[sel])))
        edges = np.linspace(0.0, hi, 31)
        ax.hist([d[sel & (kinds == k)] for k in ks], bins=edges, stacked=True, label=ks)
        med = float(np.median(d[sel]))
        ax.axvline(med, color="k", ls="--", label=f"median {med:.1f} ms")
    ax.set_xlabel("detection delay [ms]")
    ax.set_ylabel("runs")
    from matplotlib.ticker import MaxNLocator
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))   # a count: no 0.25 runs
    ax.set_title(f"Detection delay of detected faults (FTC run, {int(sel.sum())} runs)")
    if sel.any():   # no detection: no legend (matplotlib warned on stderr for an empty one)
        ax.legend(fontsize=8, title="fault kind")
    else:
        ax.text(0.5, 0.5, "no fault detected with a measurable delay", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def noise_axes(t: Table) -> list[str]:
    return [a for a in t.axes() if a.startswith("noise.") and a.endswith(".amplitude")]


def fig_false_alarm_vs_noise(t: Table, path: Path, bins: int = 10) -> Path | None:
    """False-alarm rate (fraction of fault-free samples with alpha > 0) vs the noise amplitude axis:
    every run as a dot, binned means as a line.  None if the campaign has no noise axis."""
    axes = noise_axes(t)
    if not axes:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = t.obj("status") == "ok"
    fa = t.num("ftc.false_alarm_rate")
    kinds = fault_kind_of(t)
    for a in axes:
        x = t.num(a)
        sel = ok & np.isfinite(x) & np.isfinite(fa)
        free = sel & (kinds == NO_FAULT)
        ax.scatter(x[sel & ~free], fa[sel & ~free], s=6, alpha=0.3, label=f"{a}: faulty runs")
        if free.any():
            ax.scatter(x[free], fa[free], s=14, marker="x", label=f"{a}: fault-free runs")
        if sel.sum() > 1:
            edges = np.linspace(np.min(x[sel]), np.max(x[sel]), bins + 1)
            cx, cy = [], []
            for lo, hi in zip(edges[:-1], edges[1:]):
                m = sel & (x >= lo) & (x <= hi)
                if m.any():
                    cx.append(0.5 * (lo + hi))
                    cy.append(float(np.mean(fa[m])))
            ax.plot(cx, cy, "k-", lw=2, label=f"{a}: binned mean")
    units = sorted({"m" if axis_kind(a)[1] == "position" else "Pa" for a in axes})   # was [Pa] for position noise too
    ax.set_xlabel(f"sensor noise amplitude [{' or '.join(units)}] (uniform half-width / gaussian std)")
    ax.set_ylabel("false-alarm rate [fraction of fault-free samples]")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("False-alarm rate vs sensor noise level")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_improvement_per_kind(t: Table, path: Path) -> Path:
    """Box plot per fault kind of the RMSE improvement by FTC, (rmse_noFTC - rmse_FTC)/rmse_noFTC [%]."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    kinds = fault_kind_of(t)
    ok = t.obj("status") == "ok"
    imp = t.num("rmse_improvement_percent")
    ks = sorted(set(kinds[ok].tolist()))
    data = [imp[ok & (kinds == k) & np.isfinite(imp)] for k in ks]
    if ks:
        # n per box: a box of 2 runs looked like a distribution
        ax.boxplot(data, tick_labels=[f"{k}\n(n={d.size})" for k, d in zip(ks, data)], showfliers=True,
                   flierprops={"markersize": 3})
    else:  # every run failed (matplotlib refuses an empty box plot): say so on the figure
        ax.text(0.5, 0.5, "no run finished ok", ha="center", va="center", transform=ax.transAxes)
    ax.axhline(0.0, color="r", ls="--", label="no improvement (FTC = no FTC)")
    ax.set_xlabel("fault kind")
    ax.set_ylabel("RMSE improvement by FTC [%]")
    ax.set_title("FTC improvement per fault kind (RMS position error over the run)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def map_axes(t: Table, n_max: int = 6) -> list[tuple[str, str]]:
    """Pairs (x, y) of numeric axes for the FTC-worse map: the reference axes against each other,
    then reference against uncertainty (plant) axes; without both, pairs among what there is."""
    ax = [a for a in t.axes() if axis_kind(a)[0] in ("reference", "plant")]
    ref = [a for a in ax if a.startswith("reference.")]
    unc = [a for a in ax if a.startswith("plant.")]
    pairs = [(a, b) for i, a in enumerate(ref) for b in ref[i + 1:]] + [(r, u) for r in ref for u in unc]
    if not pairs:
        pairs = [(a, b) for i, a in enumerate(ax) for b in ax[i + 1:]]
    if not pairs and ax:
        pairs = [(ax[0], ax[0])]
    return pairs[:n_max]


def fig_worse_map(t: Table, path: Path) -> Path | None:
    """Where FTC is worse than no FTC (ftc_worse_mask: some window with signed eta < 0, or the RMSE),
    over reference and uncertainty axes: every run coloured by its RMSE improvement, FTC-worse runs
    circled red."""
    pairs = map_axes(t)
    if not pairs:
        return None
    plt = _plt()
    n = len(pairs)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.8 * ncol + 1.2, 4.2 * nrow), squeeze=False, layout="constrained")
    for a in axs.flat[n:]:
        a.set_visible(False)
    ok = t.obj("status") == "ok"
    imp = t.num("rmse_improvement_percent")
    worse = ftc_worse_mask(t)[0] & ok
    sc = None
    for a, (xn, yn) in zip(axs.flat, pairs):
        x, y = t.num(xn), t.num(yn)
        sc = a.scatter(x[ok], y[ok], c=np.clip(imp[ok], -100, 100), cmap="RdYlGn", vmin=-100, vmax=100, s=10,
                       label="run (colour: RMSE improvement %)")
        a.scatter(x[worse], y[worse], s=40, facecolors="none", edgecolors="r", lw=0.8,
                  label=f"FTC worse: a window's max error or the RMSE ({int(worse.sum())})")
        dv = t.obj("status") == "diverged"
        if dv.any():
            a.scatter(x[dv], y[dv], s=40, marker="x", c="k", label=f"diverged ({int(dv.sum())})")
        a.set_xlabel(xn)
        a.set_ylabel(yn)
        a.grid(alpha=0.3)

    h, lab = axs.flat[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    fig.colorbar(sc, ax=axs.ravel().tolist(), label="RMSE improvement by FTC [%]")
    fig.suptitle("Where FTC is worse than no FTC (reference and model-uncertainty axes)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def reference_extremes(t: Table) -> dict:
    """Per run, from its scenario: lowest and highest reference position (offset -+ amplitude, mm)
    and the reference's peak speed (amplitude x frequency, mm/s); NaN where the scenario is missing."""
    lo, hi, v = [], [], []
    for s in t.cols["scenario"]:
        r = (json.loads(s).get("reference") or {}) if s else None
        if r is None:
            lo.append(math.nan), hi.append(math.nan), v.append(math.nan)
            continue
        a, o, w = float(r.get("amplitude_m", 0.02)), float(r.get("offset_m", 0.0)), float(r.get("frequency_rad_s", 1.25))
        lo.append((o - abs(a)) * 1e3)
        hi.append((o + abs(a)) * 1e3)
        v.append(abs(a * w) * 1e3)
    return {"lowest reference position [mm]": np.array(lo), "highest reference position [mm]": np.array(hi),
            "peak reference speed [mm/s]": np.array(v)}


def fig_status_vs_reference(t: Table, path: Path, bins: int = 10) -> Path:
    """Share of diverged / failed runs (Wilson 95 %) versus the reference's extremes: lowest and
    highest position and peak speed, each binned over the runs."""
    plt = _plt()
    ext = reference_extremes(t)
    bad = t.obj("status") != "ok"
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2), layout="constrained")
    for a, (name, x) in zip(axs, ext.items()):
        fin = np.isfinite(x)
        if fin.sum() > 1 and np.ptp(x[fin]) > 0:
            edges = np.linspace(np.min(x[fin]), np.max(x[fin]), bins + 1)
            cx, p, el, eh = [], [], [], []
            for i, (l, h) in enumerate(zip(edges[:-1], edges[1:])):
                m = fin & (x >= l) & ((x <= h) if i == bins - 1 else (x < h))
                if m.any():
                    pp, pl, ph = wilson(int((bad & m).sum()), int(m.sum()))
                    cx.append(0.5 * (l + h)), p.append(pp), el.append(max(0.0, pp - pl)), eh.append(max(0.0, ph - pp))
            a.errorbar(cx, p, yerr=[el, eh], marker="o", capsize=3, label="diverged or failed")
            a.legend(fontsize=8)
        else:
            a.text(0.5, 0.5, "constant over the campaign", ha="center", va="center", transform=a.transAxes)
        a.set_xlabel(name)
        a.set_ylabel("share of runs")
        a.set_ylim(-0.05, 1.05)
        a.grid(alpha=0.3)
    fig.suptitle(f"Diverged or failed runs vs the reference's extremes ({int(bad.sum())} of {t.n}; Wilson 95 %)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
def worst_runs(t: Table, n: int = WORST_N) -> list[int]:
    """Row numbers of the ``n`` worst completed (ok) runs: the largest position error with FTC
    (max over the windows of ftc e_max)."""
    ok = t.obj("status") == "ok"
    ecols = [c for c in t.cols if c.startswith("ftc.e_max_mm.w")]
    m = np.vstack([t.num(c) for c in ecols]) if ecols and t.n else np.full((1, t.n), np.nan)
    emax = np.array([np.max(col[np.isfinite(col)]) if np.isfinite(col).any() else -np.inf for col in m.T])
    return sorted((r for r in range(t.n) if ok[r]), key=lambda r: -emax[r])[:n]


def mildest_failures(t: Table, n: int = WORST_N) -> list[int]:
    """Row numbers of up to ``n`` diverged or failed runs with the mildest reference (smallest peak
    |position| offset -+ amplitude, then smallest peak speed): the most alarming failures."""
    ext = reference_extremes(t)
    peak = np.maximum(np.abs(ext["lowest reference position [mm]"]), np.abs(ext["highest reference position [mm]"]))
    speed = ext["peak reference speed [mm/s]"]
    bad = [r for r in range(t.n) if t.cols["status"][r] != "ok"]
    key = lambda r: (np.nan_to_num(peak[r], nan=np.inf), np.nan_to_num(speed[r], nan=np.inf))  # noqa: E731
    return sorted(bad, key=key)[:n]


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return format(v, spec)


def _pci(w, pct=True) -> str:
    p, lo, hi = w
    if not math.isfinite(p):
        return "n/a"
    f = 100.0 if pct else 1.0
    return f"{p * f:.1f} % [{lo * f:.1f}, {hi * f:.1f}]" if pct else f"{p:.3g} [{lo:.3g}, {hi:.3g}]"


def write_report(out: str | Path) -> Path:
    """Write DIR/report.md, DIR/figures/*.png and DIR/worst/*.yaml from DIR's table; returns report.md."""
    rd = ResultDir(out)
    t = Table(rd.read())
    spec_doc = load_yaml(rd.path / "spec.yaml") if (rd.path / "spec.yaml").exists() else {}
    if not isinstance(spec_doc, dict):
        raise ConfigError(f"{rd.path / 'spec.yaml'}: expected the campaign spec (a mapping)")
    figs = rd.path / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    st = statistics(t)
    made = {"Detection probability vs fault magnitude": fig_detection_vs_magnitude(t, figs / "detection_vs_magnitude.png"),
            "Detection-delay histogram": fig_delay_histogram(t, figs / "detection_delay_hist.png"),
            "False-alarm rate vs noise level": fig_false_alarm_vs_noise(t, figs / "false_alarm_vs_noise.png"),
            "FTC improvement per fault kind": fig_improvement_per_kind(t, figs / "ftc_improvement_per_kind.png"),
            "Where FTC is worse": fig_worse_map(t, figs / "ftc_worse_map.png"),
            "Diverged runs vs the reference": fig_status_vs_reference(t, figs / "status_vs_reference.png")}
    wdir = rd.path / "worst"
    wdir.mkdir(exist_ok=True)
    for old in wdir.glob("*.yaml"):
        old.unlink()
    worst, failed = worst_runs(t), mildest_failures(t)
    ext = reference_extremes(t)
    ecols = [c for c in t.cols if c.startswith("ftc.e_max_mm.w")]

    def write_yaml(r, prefix):
        idx = t.cols["index"][r]
        p = wdir / f"{prefix}_{idx:06d}.yaml"
        if t.cols["scenario"][r]:
            msg = t.cols["message"][r]
            head = (f"# campaign {spec_doc.get('name', '?')} run {idx}: status {t.cols['status'][r]}"
                    f"{' (' + msg + ')' if msg else ''}\n# reproduce: simulate {p.name} --out results/{p.stem}\n")
            atomic_write_bytes(p, (head + yaml.safe_dump(json.loads(t.cols["scenario"][r]), sort_keys=False)).encode())
        return p

    def values(r):
        return ", ".join(f"{a}={t.cols[a][r] if isinstance(t.cols[a][r], str) else _fmt(t.cols[a][r])}" for a in t.axes())

    wl = []
    for r in worst:
        p = write_yaml(r, "run")
        emax = max((t.cols[c][r] for c in ecols if t.cols[c][r] is not None), default=None)
        wl.append(f"| {t.cols['index'][r]} | {_fmt(emax, '.3f')} | "
                  f"{_fmt(t.cols['no_ftc.rmse_mm'][r], '.3f')} / {_fmt(t.cols['ftc.rmse_mm'][r], '.3f')} | "
                  f"{_fmt(t.cols['rmse_improvement_percent'][r], '.1f')} | {values(r)} | [{p.name}](worst/{p.name}) |")
    fl = []
    for r in failed:
        p = write_yaml(r, "failed")
        fl.append(f"| {t.cols['index'][r]} | {t.cols['status'][r]} | "
                  f"{_fmt(ext['lowest reference position [mm]'][r], '.1f')} / {_fmt(ext['highest reference position [mm]'][r], '.1f')} | "
                  f"{_fmt(ext['peak reference speed [mm/s]'][r], '.1f')} | {t.cols['message'][r]} | {values(r)} | [{p.name}](worst/{p.name}) |")
    md = [f"# Campaign report: {spec_doc.get('name', rd.path.name)}", ""]
    if spec_doc.get("description"):
        md += [str(spec_doc["description"]).strip(), ""]
    sm = spec_doc.get("sampling", {})
    planned = sm.get("runs") if isinstance(sm, Mapping) else None
    lost = sum(map(is_lost_task, t.cols["status"], t.cols["message"]))
    st["runs_planned"], st["lost_task_runs"] = planned, lost
    st["complete"] = isinstance(planned, int) and t.n >= planned and not lost
    if not st["complete"]:   # a report of part of a campaign looked like the whole campaign's
        md += [f"**INCOMPLETE:** {t.n} of {planned if planned is not None else '?'} runs recorded"
               + (f", {lost} of them lost with their worker" if lost else "")
               + ": the numbers below are of these runs only; `campaign SPEC --out DIR --resume` runs the rest.", ""]
    md += [f"{st['runs']} runs ({sm.get('method', '?')} design, campaign seed {spec_doc.get('seed', '?')}): "
           f"{st['ok']} ok, {st['diverged']} diverged, {st['error']} error. "
           f"Mean wall time per run (both simulations): {_fmt(st['wall_time_s_mean'], '.3f')} s.", "",
           "## Headline (FTC run; 95 % intervals)", "",
           "| quantity | value |", "|---|---|",
           f"| detection probability (faulty runs, {st['faulty_runs']}) | {_pci(st['detection_probability'])} |",
           f"| detection probability, faulty runs without any false alarm ({_n_clean(t)}) | "
           f"{_pci(st['detection_probability_without_false_alarm'])} |",
           f"| median detection delay | {_fmt(st['median_detection_delay_s'][0] * 1e3, '.1f')} ms "
           f"[{_fmt(st['median_detection_delay_s'][1] * 1e3, '.1f')}, {_fmt(st['median_detection_delay_s'][2] * 1e3, '.1f')}] |",
           f"| 90th percentile detection delay | {_fmt(st['p90_detection_delay_s'] * 1e3, '.1f')} ms |",
           f"| false-alarm rate (mean over runs, fraction of fault-free samples with alpha > 0) | "
           f"{_fmt(st['false_alarm_rate_mean'] * 100 if math.isfinite(st['false_alarm_rate_mean']) else math.nan, '.2f')} % |",
           f"| fault-free runs with any false alarm ({st['fault_free_runs']}) | {_pci(st['fault_free_runs_with_false_alarm'])} |",
           f"| worst false-alarm rate of one run; runs with any false alarm (all ok runs) | "
           f"{_fmt(st['false_alarm_rate_max'] * 100 if math.isfinite(st['false_alarm_rate_max']) else math.nan, '.2f')} %; "
           f"{_pci(st['runs_with_false_alarm'])} |",
           f"| runs where FTC is worse than no FTC: max error in some window, or RMSE, or diverged alone | "
           f"{_pci(st['ftc_worse_runs'])} |",
           f"| ok runs where FTC's RMSE is worse (any amount); by more than 5 % | {_pci(st['ftc_rmse_worse_runs'])}; "
           f"{st['ftc_rmse_worse_5_percent_runs']} runs |",
           f"| runs where the FTC run diverged and the no-FTC run did not | {st['ftc_diverged_alone_runs']} |",
           f"| median RMSE improvement by FTC (faulty runs) | {_fmt(st['median_rmse_improvement_percent'][0], '.1f')} % "
           f"[{_fmt(st['median_rmse_improvement_percent'][1], '.1f')}, {_fmt(st['median_rmse_improvement_percent'][2], '.1f')}]; "
           f"worst run {_fmt(st['worst_rmse_improvement_percent'], '.1f')} % |",
           ]
    far = st["false_alarm_rate_mean"]
    if math.isfinite(far) and far > 0.2:
        md += ["", f"**Warning:** the gate is on in {far * 100:.0f} % of the fault-free samples: a fault is then "
               "\"detected\" because the alarm was already raised, so the detection probability and delay above "
               "say little; see the row without false alarms and the false-alarm figure."]
    md += ["", "## Per fault kind", "",
           "| kind | runs | ok | P(detect) | median delay [ms] | median RMSE improvement [%] | FTC worse [%] | false-alarm rate [%] |",
           "|---|---|---|---|---|---|---|---|"]
    for k, s in st["per_kind"].items():
        md.append(f"| {k} | {s['runs']} | {s['ok']} | {_pci(s['detection_probability'])} | "
                  f"{_fmt(s['median_detection_delay_s'] * 1e3, '.1f')} | {_fmt(s['median_rmse_improvement_percent'], '.1f')} | "
                  f"{_fmt(s['ftc_worse_fraction'] * 100, '.1f')} | {_fmt(s['false_alarm_rate_mean'] * 100, '.2f')} |")
    md += ["", "## Figures", ""]
    for title, p in made.items():
        md += [f"### {title}", "", f"![{title}](figures/{p.name})" if p else
               "(not drawn: the campaign has no axis of this kind)", ""]
    md += [f"## The {len(worst)} worst runs", "",
           "The completed runs with the largest max |e| with FTC. Each YAML in `worst/` is the exact `simulate` "
           "scenario of the run (`simulate worst/run_XXXXXX.yaml --out ...` gives the same numbers).", "",
           "| run | FTC max e [mm] | RMSE no FTC / FTC [mm] | RMSE improvement [%] | axis values | scenario |",
           "|---|---|---|---|---|---|"] + wl
    if fl:
        md += ["", f"## Diverged or failed runs with the mildest reference ({len(fl)} of "
               f"{st['diverged'] + st['error']})", "",
               "Sorted by the reference's peak |position|, then its peak speed; scenarios in `worst/failed_*.yaml`.", "",
               "| run | status | reference lowest / highest [mm] | peak speed [mm/s] | message | axis values | scenario |",
               "|---|---|---|---|---|---|---|"] + fl
    errs = [(t.cols["index"][r], t.cols["message"][r]) for r in range(t.n) if t.cols["status"][r] != "ok"]
    if errs:
        md += ["", "## All diverged or failed runs", ""] + [f"- run {i}: {m}" for i, m in errs[:50]]
        if len(errs) > 50:
            md.append(f"- ... and {len(errs) - 50} more (see the table's status/message columns)")
    md += ["", "## Definitions", "",
           "- detection: alpha > 0 while the fault is active, in every fault episode (missed: some episode never); "
           "detection delay: of the first episode, its first active sample to the first alpha > 0 while it is active "
           "(none when the alarm was already raised at its onset: not measurable, left out of the delay statistics); "
           "false-alarm rate: fraction of fault-free samples (armed, no fault, more than 1 s after one) with alpha > 0 "
           "(docs/results.md).",
           "- signed eta per window: (e_max noFTC - e_max FTC) / e_max noFTC x 100 (negative: FTC worse).",
           "- RMSE improvement: (rmse noFTC - rmse FTC) / rmse noFTC x 100 over the whole run.",
           "- table: `runs.parquet`, one row per run (schema in docs/campaign.md)."]
    if st["standin_metrics"]:
        md.append(f"- STAND-IN metrics computed by the campaign (not yet in results_for): {', '.join(st['standin_metrics'])}.")
    path = rd.path / "report.md"
    atomic_write_bytes(path, ("\n".join(md) + "\n").encode())
    atomic_write_bytes(rd.path / "summary.json", (json.dumps(_plain(st), indent=2, allow_nan=False) + "\n").encode())
    return path


def _n_clean(t: Table) -> int:
    missed = t.obj("ftc.missed_detection")
    faulty = (t.obj("status") == "ok") & np.array([m is not None for m in missed])
    return int((faulty & (t.num("ftc.false_alarm_rate") == 0)).sum())


def _plain(o):
    if isinstance(o, Mapping):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    return o
