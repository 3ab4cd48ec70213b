"""Campaign specification: validation, the design (axis values of every run) and each run's scenario.

A campaign spec (YAML, documented in docs/campaign.md) names a base scenario (the mapping that
``core.simulate.Scenario.from_dict`` reads), the axes to sweep and how to combine them::

    name: smoke
    seed: 1
    base: {duration_s: 8.0, windows_s: [[0, 3], [3, 8]], faults: [{kind: bias, sensor: rod_pressure}]}
    sampling: {method: lhs, runs: 20}          # grid | random | lhs
    axes:
      fault.kind: {values: [none, bias, ramp]}
      fault.magnitude: {range: [500.0, 8000.0]}
    uncertainty: {pump_displacement_m3_per_rad: {scale: [0.98, 1.02]}}

Run ``i`` of a campaign is a pure function of (spec, i): its axis values come from the design
(grid: the i-th point of the Cartesian product; random: drawn from ``SeedSequence([seed, i])``;
lhs: row i of one Latin hypercube drawn from ``SeedSequence([seed, runs])``) and every random
seed inside the run (sensor noise, noise and dropout faults) from ``run_seed(seed, i)``.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from ..faults import FAULT_KINDS, SENSOR_NAMES, SENSOR_UNITS
from ..params import ConfigError, PlantParams, load_plant_config, load_yaml, yaml_problem
from ..simulate import Scenario, package_config_dir

SPEC_KEYS = {"name", "description", "seed", "base", "base_scenario", "sampling", "axes", "uncertainty",
             "fault_defaults", "gain_reference_pa", "batch_size"}
SAMPLING_KEYS = {"method", "runs", "repeats"}
METHODS = ("grid", "random", "lhs")
AXIS_KEYS = {"values", "range", "scale", "steps"}
#: fault.kind value of a fault-free run (for false-alarm statistics)
NO_FAULT = "none"
#: fault kinds an axis can sweep; the magnitude of each is mapped by fault_for() (see docs/campaign.md)
AXIS_FAULT_KINDS = (NO_FAULT,) + tuple(k for k in FAULT_KINDS)
#: peak of the paper's Eq. (39) profile (Pa): its ``magnitude`` field is a multiplier of it
PAPER_EQ39_PEAK_PA = 9000.0
#: per-kind fields a campaign fills in when a sweep sets the kind (overridable by ``fault_defaults``)
DEFAULT_FAULT_FIELDS = {
    "bias": {}, "stuck": {}, "gain": {}, "paper_eq39": {},
    "ramp": {"ramp_time_s": 1.0},                           # rate = magnitude / ramp_time_s, then held
    "noise": {"distribution": "uniform"},
    "dropout": {"mean_on_s": 0.05, "mean_off_s": 1.0, "mode": "hold"},
    "delay": {"samples": 20},
    "piecewise": {"points": [[0.0, 0.0], [1.0, 1.0]]},     # scaled so that max |value| = magnitude
}
#: the largest campaign accepted: above it the design alone takes gigabytes (an 8-million-run grid was
#: accepted before, and showed no progress and no result after a minute)
MAX_RUNS = 1_000_000
#: wall time of one simulated second of one simulation (no FTC or FTC), for the refusal message above:
#: ~0.29 s per 5-s run pair on a quiet core (docs/campaign.md, Performance)
SIM_COST_S_PER_S = 0.03
#: kinds whose size is not a magnitude (fault.magnitude is recorded but does not act)
KINDS_WITHOUT_MAGNITUDE = ("stuck", "dropout", "delay")

#: STAND-IN operating envelope, used where config/envelope.yaml (the lead's) does not give a limit.
#: Keys are axis names; each value is [lo, hi].  Position/velocity limits of the reference are
#: derived from the plant (half stroke; pump speed limit x displacement / rod-side area).
STANDIN_ENVELOPE = {
    "reference.amplitude_m": [0.0, 0.03],
    "reference.frequency_rad_s": [0.01, 20.0],
    "reference.offset_m": [-0.03, 0.03],
    "fault.onset_s": [0.0, 3600.0],
    "fault.duration_s": [0.0, math.inf],
    "fault.magnitude.Pa": [-1.0e7, 1.0e7],      # within the relief pressure
    "fault.magnitude.m": [-0.03, 0.03],         # within the stroke
    "noise.amplitude.Pa": [0.0, 1.0e5],
    "noise.amplitude.m": [0.0, 1.0e-3],
    "noise.quantization.Pa": [0.0, 1.0e5],
    "noise.quantization.m": [0.0, 1.0e-3],
    "plant.scale": [0.1, 10.0],
}


def _err(msg: str) -> ConfigError:
    return ConfigError(msg)


def _is_num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def _num(where: str, v: Any, *, integer: bool = False, minimum: float | None = None) -> float:
    if integer:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise _err(f"{where} must be an integer, got {type(v).__name__} {v!r}")
    elif not _is_num(v):
        hint = " (YAML 1.1 floats need a point and a signed exponent: 6.0e+3, not 6e3)" if isinstance(v, str) else ""
        raise _err(f"{where} must be a number, got {type(v).__name__} {v!r}{hint}")
    x = float(v)
    if not math.isfinite(x):
        raise _err(f"{where} must be finite, got {v!r}")
    if minimum is not None and x < minimum:
        raise _err(f"{where} must be >= {minimum:g}, got {v!r}")
    return int(v) if integer else x


@dataclass(frozen=True)
class Axis:
    """One swept quantity: ``values`` (categorical / grid points) or ``range`` [lo, hi] (continuous,
    ``scale`` linear or log; ``steps`` points in a grid)."""

    name: str
    values: tuple | None = None
    range: tuple | None = None
    scale: str = "linear"
    steps: int | None = None

    @property
    def categorical(self) -> bool:
        return self.values is not None and any(isinstance(v, str) for v in self.values)

    def grid_values(self) -> list:
        """The points of this axis in a grid design."""
        if self.values is not None:
            return list(self.values)
        lo, hi = self.range
        if self.steps is None:
            raise _err(f"axis {self.name}: a range in a grid needs 'steps'")
        if self.scale == "log":
            return np.geomspace(lo, hi, self.steps).tolist()
        return np.linspace(lo, hi, self.steps).tolist()

    def from_unit(self, u: float):
        """The axis value at the quantile ``u`` in [0, 1) (values: equal-probability choice)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        lo, hi = self.range
        if self.scale == "log":
            return float(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))))
        return float(lo + u * (hi - lo))

    def bounds(self) -> list:
        """Every extreme value this axis can take (for envelope checks)."""
        if self.values is not None:
            return list(self.values)
        return list(self.range)


def _axis(name: str, d: Any) -> Axis:
    where = f"axes.{name}"
    if not isinstance(d, Mapping):
        raise _err(f"{where}: expected a mapping with 'values' or 'range', got {type(d).__name__} {d!r}")
    unknown = sorted(set(d) - AXIS_KEYS)
    if unknown:
        raise _err(f"{where}: unknown key(s) {unknown} (allowed: {sorted(AXIS_KEYS)})")
    if ("values" in d) == ("range" in d):
        raise _err(f"{where}: give exactly one of 'values' or 'range'")
    scale = d.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise _err(f"{where}.scale must be linear or log, got {scale!r}")
    steps = d.get("steps")
    if steps is not None:
        steps = _num(f"{where}.steps", steps, integer=True, minimum=1)
    if "values" in d:
        if steps is not None:
            raise _err(f"{where}: 'steps' is for a range, not a list of values")
        vals = d["values"]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, (list, tuple)):
            raise _err(f"{where}.values must be a list, got {type(vals).__name__} {vals!r}")
        if len(vals) == 0:
            raise _err(f"{where}.values is empty")
        for i, v in enumerate(vals):
            if not (isinstance(v, str) or _is_num(v)) or (_is_num(v) and not math.isfinite(float(v))):
                raise _err(f"{where}.values[{i}] must be a finite number or a name, got {v!r}")
        vals = tuple(v if isinstance(v, str) else float(v) for v in vals)
        dup = sorted({str(v) for v in vals if vals.count(v) > 1})
        if dup:   # a value given twice doubled its runs (grid) or its share (random, lhs) without a word
            raise _err(f"{where}.values has {', '.join(dup)} more than once (repetitions: sampling.repeats)")
        return Axis(name, values=vals, scale=scale, steps=steps)
    rng = d["range"]
    if isinstance(rng, (str, bytes)) or not isinstance(rng, (list, tuple)) or len(rng) != 2:
        raise _err(f"{where}.range must be [lo, hi], got {rng!r}")
    lo, hi = (_num(f"{where}.range[{i}]", v) for i, v in enumerate(rng))
    if not lo <= hi:
        raise _err(f"{where}.range must have lo <= hi, got [{lo!r}, {hi!r}]")
    if scale == "log" and lo <= 0:
        raise _err(f"{where}: a log range needs lo > 0, got {lo!r}")
    return Axis(name, range=(lo, hi), scale=scale, steps=steps)


def _plant_fields() -> set:
    import dataclasses
    return {f.name for f in dataclasses.fields(PlantParams) if f.name != "substeps"}


def axis_kind(name: str) -> tuple:
    """Classify an axis name: ('fault', field) | ('reference', field) | ('noise', sensor, field) |
    ('plant', param, 'scale'|'value').  Raises ConfigError for an unknown name."""
    parts = name.split(".")
    if parts[0] == "fault" and len(parts) == 2 and parts[1] in ("kind", "sensor", "magnitude", "onset_s", "duration_s"):
        return ("fault", parts[1])
    if parts[0] == "reference" and len(parts) == 2 and parts[1] in ("amplitude_m", "frequency_rad_s", "offset_m"):
        return ("reference", parts[1])
    if (parts[0] == "noise" and len(parts) == 3 and parts[1] in SENSOR_NAMES + ("pressures",)
            and parts[2] in ("amplitude", "quantization")):
        return ("noise", parts[1], parts[2])
    if parts[0] == "plant" and len(parts) in (2, 3) and parts[1] in _plant_fields():
        if len(parts) == 2:
            return ("plant", parts[1], "value")
        if parts[2] == "scale":
            return ("plant", parts[1], "scale")
    raise _err(f"axes: unknown axis {name!r} (fault.kind|sensor|magnitude|onset_s|duration_s, "
               f"reference.amplitude_m|frequency_rad_s|offset_m, noise.<sensor|pressures>.amplitude|quantization, "
               f"plant.<parameter>[.scale])")


def read_uncertainty(doc: Any, where: str) -> dict:
    """Uncertainty mapping {param: {scale: [lo, hi]} | {value: [lo, hi]}, optional steps} -> axes."""
    if not isinstance(doc, Mapping) or not doc:
        raise _err(f"{where}: expected a non-empty mapping {{parameter: {{scale: [lo, hi]}}}}, got {doc!r}")
    fields = _plant_fields()
    out = {}
    for p, d in doc.items():
        if p not in fields:
            raise _err(f"{where}: unknown plant parameter {p!r}")
        if not isinstance(d, Mapping) or len(set(d) & {"scale", "value"}) != 1 or set(d) - {"scale", "value", "steps"}:
            raise _err(f"{where}.{p}: expected {{scale: [lo, hi]}} or {{value: [lo, hi]}} (optional steps), got {d!r}")
        key = "scale" if "scale" in d else "value"
        axis_doc = {"range": d[key]}
        if "steps" in d:
            axis_doc["steps"] = d["steps"]
        name = f"plant.{p}.scale" if key == "scale" else f"plant.{p}"
        out[name] = _axis(name, axis_doc)
    return out


def load_envelope(config_dir: Path, plant: PlantParams) -> dict:
    """Axis limits {axis name: [lo, hi]}: the stand-in limits, the plant's own limits, then those of
    config/envelope.yaml when it exists: any ``[lo, hi]`` leaf names an axis (``reference:
    {amplitude_m: [lo, hi]}``, ``position_m``, ``velocity_m_s``), and the lead's scalar layout
    (``reference.max_position_m / max_speed_m_s / min_amplitude_m / min_frequency_rad_s``,
    ``faults.magnitude_scale`` x the Eq. 39 peak, ``noise.max_uniform_pa / position_std_m /
    min_quantization_bits`` with the full scales), possibly under ``/**: ros__parameters:``."""
    env = dict(STANDIN_ENVELOPE)
    env["position_m"] = [-plant.half_stroke_m, plant.half_stroke_m]
    v = plant.pump_displacement_m3_per_rad * plant.pump_speed_limit_rad_s / plant.area_rod_m2
    env["velocity_m_s"] = [-v, v]
    path = Path(config_dir) / "envelope.yaml"
    if path.is_file():
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise _err(f"{path}: not valid YAML: {yaml_problem(exc)}") from None
        if isinstance(doc, Mapping) and "/**" in doc:
            doc = (doc["/**"] or {}).get("ros__parameters", {}) or {}

        def walk(prefix, d):
            for k, val in (d.items() if isinstance(d, Mapping) else ()):
                name = f"{prefix}{k}"
                if isinstance(val, (list, tuple)) and len(val) == 2 and all(_is_num(x) for x in val):
                    env[name] = [float(val[0]), float(val[1])]
                elif isinstance(val, Mapping):
                    walk(name + ".", val)
        walk("", doc)
        # the lead's layout (issue 10): scalar limits under reference/faults/noise
        ref = doc.get("reference") if isinstance(doc.get("reference"), Mapping) else {}
        if _is_num(ref.get("max_position_m")):
            env["position_m"] = [-float(ref["max_position_m"]), float(ref["max_position_m"])]
        if _is_num(ref.get("max_speed_m_s")):
            env["velocity_m_s"] = [-float(ref["max_speed_m_s"]), float(ref["max_speed_m_s"])]
        if _is_num(ref.get("min_amplitude_m")):
            env["reference.amplitude_m"] = [float(ref["min_amplitude_m"]), env["reference.amplitude_m"][1]]
        if _is_num(ref.get("min_frequency_rad_s")):
            env["reference.frequency_rad_s"] = [float(ref["min_frequency_rad_s"]), env["reference.frequency_rad_s"][1]]
        flt = doc.get("faults") if isinstance(doc.get("faults"), Mapping) else {}
        ms = flt.get("magnitude_scale")
        if isinstance(ms, (list, tuple)) and len(ms) == 2 and all(_is_num(x) for x in ms):
            peak = float(ms[1]) * PAPER_EQ39_PEAK_PA   # x the Eq. (39) profile: its peak bounds |fault|
            env["fault.magnitude.Pa"] = [-peak, peak]
        nz = doc.get("noise") if isinstance(doc.get("noise"), Mapping) else {}
        if _is_num(nz.get("max_uniform_pa")):
            env["noise.amplitude.Pa"] = [0.0, float(nz["max_uniform_pa"])]
        if _is_num(nz.get("position_std_m")):
            env["noise.amplitude.m"] = [0.0, float(nz["position_std_m"])]
        if _is_num(nz.get("min_quantization_bits")):
            bits = float(nz["min_quantization_bits"])
            if _is_num(nz.get("pressure_full_scale_pa")):
                env["noise.quantization.Pa"] = [0.0, float(nz["pressure_full_scale_pa"]) / 2 ** bits]
            if _is_num(nz.get("position_full_scale_m")):
                env["noise.quantization.m"] = [0.0, float(nz["position_full_scale_m"]) / 2 ** bits]
    return env


class CampaignSpec:
    """A validated campaign: ``doc`` (the normalised spec mapping), ``base`` (scenario mapping),
    ``axes`` (name -> Axis, uncertainty included), ``method``, ``runs``, ``seed``."""

    def __init__(self, doc: Any, where: str = "campaign", base_dir: Path | None = None,
                 config_dir: str | Path | None = None):
        if not isinstance(doc, Mapping):
            raise _err(f"{where}: expected a mapping, got {type(doc).__name__}")
        unknown = sorted(set(doc) - SPEC_KEYS)
        if unknown:
            raise _err(f"{where}: unknown key(s) {unknown} (allowed: {sorted(SPEC_KEYS)})")
        self.config_dir_arg = str(config_dir) if config_dir else None   # None: each process's package config/
        self.config_dir = Path(config_dir) if config_dir else package_config_dir()
        self.name = doc.get("name", "campaign")
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise _err(f"{where}: name must be a non-empty string without '/', got {self.name!r}")
        self.seed = _num(f"{where}: seed", doc.get("seed", 0), integer=True, minimum=0)
        # base scenario
        if "base" in doc and "base_scenario" in doc:
            raise _err(f"{where}: give 'base' or 'base_scenario', not both")
        if "base_scenario" in doc:
            bs = doc["base_scenario"]
            if not isinstance(bs, str):
                raise _err(f"{where}: base_scenario must be a path, got {bs!r}")
            cands = [Path(bs)] + ([base_dir / bs] if base_dir else []) + [self.config_dir / "scenarios" / bs]
            p = next((c for c in cands if c.is_file()), None)
            if p is None:
                raise _err(f"{where}: base_scenario {bs!r} not found")
            base = load_yaml(p, f"{where}: base_scenario {p}")  # one line, also for a key given twice
        else:
            base = doc.get("base", {})
        if not isinstance(base, Mapping):
            raise _err(f"{where}: base must be a scenario mapping, got {type(base).__name__}")
        self.base = copy.deepcopy(dict(base))
        self.base.setdefault("name", self.name)
        Scenario.from_dict(self.base)                       # the base itself must be a valid scenario
        self.duration_s = float(self.base.get("duration_s", 25.0))
        for i, (lo, hi) in enumerate(Scenario.from_dict(self.base).windows_s):
            if not (0 <= lo < hi <= self.duration_s + 1e-9):
                raise _err(f"{where}: base windows_s[{i}] = [{lo}, {hi}] is not inside [0, duration_s = {self.duration_s}]")
        # sampling
        samp = doc.get("sampling", {"method": "grid"})
        if not isinstance(samp, Mapping):
            raise _err(f"{where}: sampling must be a mapping {{method, runs}}, got {samp!r}")
        bad = sorted(set(samp) - SAMPLING_KEYS)
        if bad:
            raise _err(f"{where}: sampling: unknown key(s) {bad} (allowed: {sorted(SAMPLING_KEYS)})")
        self.method = samp.get("method", "grid")
        if self.method not in METHODS:
            raise _err(f"{where}: sampling.method must be one of {', '.join(METHODS)}, got {self.method!r}")
        self.repeats = _num(f"{where}: sampling.repeats", samp.get("repeats", 1), integer=True, minimum=1)
        # axes
        axes_doc = doc.get("axes", {})
        if not isinstance(axes_doc, Mapping):
            raise _err(f"{where}: axes must be a mapping {{axis name: {{values | range}}}}, got {axes_doc!r}")
        self.axes: dict[str, Axis] = {}
        for name, ad in axes_doc.items():
            axis_kind(str(name))
            self.axes[str(name)] = _axis(str(name), ad)
        if "uncertainty" in doc:
            unc = doc["uncertainty"]
            if unc == "config":
                upath = self.config_dir / "uncertainty.yaml"
                if not upath.is_file():
                    raise _err(f"{where}: uncertainty: config, but {upath} does not exist")
                udoc = yaml.safe_load(upath.read_text()) or {}
                if isinstance(udoc, Mapping) and "/**" in udoc:
                    udoc = (udoc["/**"] or {}).get("ros__parameters", {}) or {}
                if isinstance(udoc, Mapping) and "uncertainty" in udoc:
                    udoc = udoc["uncertainty"]
                uaxes = read_uncertainty(udoc, str(upath))
            else:
                uaxes = read_uncertainty(unc, f"{where}: uncertainty")
            clash = sorted(set(uaxes) & set(self.axes))
            if clash:
                raise _err(f"{where}: {clash} given both as an axis and in uncertainty")
            self.axes.update(uaxes)
        if not self.axes:
            raise _err(f"{where}: no axes: a campaign sweeps at least one axis")
        # fault handling
        self.fault_defaults = copy.deepcopy(DEFAULT_FAULT_FIELDS)
        fd = doc.get("fault_defaults", {})
        if not isinstance(fd, Mapping):
            raise _err(f"{where}: fault_defaults must be a mapping {{kind: {{field: value}}}}")
        for k, v in fd.items():
            if k not in DEFAULT_FAULT_FIELDS or not isinstance(v, Mapping):
                raise _err(f"{where}: fault_defaults.{k}: expected a known kind with a mapping of fields")
            self.fault_defaults[k].update(v)
        # the fields the campaign itself computes with (fault_for): a zero ramp time raised
        # ZeroDivisionError (a traceback), a negative one flipped the ramp's sign silently, empty
        # points said 'max() arg is an empty sequence'
        _num(f"{where}: fault_defaults.ramp.ramp_time_s", self.fault_defaults["ramp"].get("ramp_time_s", 1.0))
        if not self.fault_defaults["ramp"].get("ramp_time_s", 1.0) > 0:
            raise _err(f"{where}: fault_defaults.ramp.ramp_time_s must be > 0, got "
                       f"{self.fault_defaults['ramp']['ramp_time_s']!r}")
        pts = self.fault_defaults["piecewise"].get("points")
        if (not isinstance(pts, (list, tuple)) or not pts
                or not all(isinstance(q, (list, tuple)) and len(q) == 2 and all(_is_num(a) and math.isfinite(float(a)) for a in q)
                           for q in pts)):
            raise _err(f"{where}: fault_defaults.piecewise.points must be a non-empty list of [t, value] pairs "
                       f"of finite numbers, got {pts!r}")
        self.gain_reference_pa = _num(f"{where}: gain_reference_pa", doc.get("gain_reference_pa", 1.0e6), minimum=1e-12)
        self.batch_size = doc.get("batch_size")
        if self.batch_size is not None:
            self.batch_size = _num(f"{where}: batch_size", self.batch_size, integer=True, minimum=1)
        fault_axes = [a for a in self.axes if a.startswith("fault.")]
        base_faults = list(self.base.get("faults") or [])
        if fault_axes and len(base_faults) > 1:
            raise _err(f"{where}: fault.* axes act on the base scenario's single fault, but it has {len(base_faults)}")
        if fault_axes and not base_faults and "fault.kind" not in self.axes:
            raise _err(f"{where}: fault.* axes without fault.kind need a fault in the base scenario")
        for a in ("fault.kind", "fault.sensor"):
            if a in self.axes and not self.axes[a].categorical and self.axes[a].values is None:
                raise _err(f"axes.{a}: expected 'values' (names), not a range")
        if "fault.kind" in self.axes:
            for v in self.axes["fault.kind"].values:
                if v not in AXIS_FAULT_KINDS:
                    raise _err(f"axes.fault.kind: unknown kind {v!r} (one of {', '.join(AXIS_FAULT_KINDS)})")
        if "fault.sensor" in self.axes:
            for v in self.axes["fault.sensor"].values:
                if v not in SENSOR_NAMES:
                    raise _err(f"axes.fault.sensor: unknown sensor {v!r} (one of {', '.join(SENSOR_NAMES)})")
        for name, ax in self.axes.items():
            if name not in ("fault.kind", "fault.sensor") and ax.values is not None and ax.categorical:
                raise _err(f"axes.{name}: values must be numbers")
        stepped = [n for n, a in self.axes.items() if a.steps is not None]
        if stepped and self.method != "grid":   # ignored before: the axis was sampled continuously
            raise _err(f"{where}: axes {stepped}: 'steps' is for a grid design, not {self.method}")
        # runs
        if self.method == "grid":
            n = self.repeats
            for ax in self.axes.values():
                n *= len(ax.grid_values())
            if "runs" in samp and _num(f"{where}: sampling.runs", samp["runs"], integer=True) != n:
                raise _err(f"{where}: sampling.runs = {samp['runs']} but the grid has {n} points (x repeats)")
            self.runs = n
        else:
            if "runs" not in samp:
                raise _err(f"{where}: sampling.runs is required for method {self.method}")
            if "repeats" in samp:
                raise _err(f"{where}: sampling.repeats is only for grids")
            self.runs = _num(f"{where}: sampling.runs", samp["runs"], integer=True, minimum=1)
        if self.runs > MAX_RUNS:
            hours = self.runs * 2 * self.duration_s * SIM_COST_S_PER_S / 3600.0
            raise _err(f"{where}: {self.runs} runs is more than {MAX_RUNS} (about {hours:.3g} core-hours, and the "
                       f"design alone gigabytes): split it into campaigns of other seeds, or use fewer grid steps")
        self.doc = {"name": self.name, "description": str(doc.get("description", "")), "seed": self.seed,
                    "base": self.base, "sampling": ({"method": self.method, "runs": self.runs, "repeats": self.repeats}
                                                if self.method == "grid" else {"method": self.method, "runs": self.runs}),
                    "axes": {n: _axis_doc(a) for n, a in self.axes.items()},
                    "fault_defaults": self.fault_defaults, "gain_reference_pa": self.gain_reference_pa}
        if self.batch_size is not None:
            self.doc["batch_size"] = self.batch_size
        self._check_envelope(where)
        self._design_cache: list | None = None
        self._check_scenarios(where)

    # ----------------------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path, config_dir: str | Path | None = None) -> "CampaignSpec":
        path = Path(path)
        doc = load_yaml(path, f"campaign spec {path}")
        return cls(doc, f"campaign spec {path}", path.parent, config_dir)

    def hash(self) -> str:
        """sha256 of the normalised spec: a results directory belongs to exactly one spec."""
        return hashlib.sha256(json.dumps(self.doc, sort_keys=True, default=str).encode()).hexdigest()

    # ----------------------------------------------------------------------------------------
    def _check_envelope(self, where: str) -> None:
        plant = load_plant_config(self.config_dir / "eha_params.yaml").plant
        env = load_envelope(self.config_dir, plant)
        base_ref = dict(self.base.get("reference") or {})
        base_fault = (self.base.get("faults") or [{}])[0] if self.base.get("faults") else {}
        sensors = list(self.axes["fault.sensor"].values) if "fault.sensor" in self.axes else [base_fault.get("sensor", "rod_pressure")]

        def check(name, v, key=None):
            lo, hi = env.get(key or name, [-math.inf, math.inf])
            if not lo <= v <= hi:
                raise _err(f"axes.{name}: value {v!r} is outside the envelope [{lo:g}, {hi:g}]")

        for name, ax in self.axes.items():
            kind = axis_kind(name)
            for v in ax.bounds():
                if isinstance(v, str):
                    continue
                if kind[0] == "reference":
                    check(name, v)
                elif kind[0] == "fault" and kind[1] in ("onset_s", "duration_s"):
                    check(name, v)
                    if kind[1] == "onset_s" and v >= self.duration_s:
                        raise _err(f"axes.{name}: onset {v!r} s is not before the end of the run ({self.duration_s} s)")
                elif kind[0] == "fault" and kind[1] == "magnitude":
                    for s in sensors:
                        check(name, v, f"fault.magnitude.{SENSOR_UNITS[s]}")
                elif kind[0] == "noise":
                    unit = "Pa" if kind[1] in ("pressures", "head_pressure", "rod_pressure") else "m"
                    check(name, v, f"noise.{kind[2]}.{unit}")
                elif kind[0] == "plant":
                    if kind[2] == "scale":
                        check(name, v, "plant.scale")
                        val = getattr(plant, kind[1]) * v
                    else:
                        val = v
                    try:
                        plant.replace(**{kind[1]: val})
                    except ConfigError as exc:
                        raise _err(f"axes.{name}: value {v!r} is outside the envelope ({exc})") from None
        # joint reference limits: worst corner of amplitude, offset and frequency
        amp = [abs(v) for v in self.axes["reference.amplitude_m"].bounds()] if "reference.amplitude_m" in self.axes \
            else [abs(float(base_ref.get("amplitude_m", 0.02)))]
        off = [abs(v) for v in self.axes["reference.offset_m"].bounds()] if "reference.offset_m" in self.axes \
            else [abs(float(base_ref.get("offset_m", 0.0)))]
        frq = [abs(v) for v in self.axes["reference.frequency_rad_s"].bounds()] if "reference.frequency_rad_s" in self.axes \
            else [abs(float(base_ref.get("frequency_rad_s", 1.25)))]
        xlo, xhi = env["position_m"]
        if max(amp) + max(off) > min(abs(xlo), abs(xhi)) + 1e-12:
            raise _err(f"axes: reference amplitude + |offset| up to {max(amp) + max(off):g} m leaves the position "
                       f"envelope [{xlo:g}, {xhi:g}] m")
        vlo, vhi = env["velocity_m_s"]
        if max(amp) * max(frq) > min(abs(vlo), abs(vhi)) + 1e-12:
            raise _err(f"axes: reference speed amplitude x frequency up to {max(amp) * max(frq):g} m/s leaves the "
                       f"velocity envelope [{vlo:g}, {vhi:g}] m/s")

    def _check_scenarios(self, where: str, n: int = 64) -> None:
        """Build and validate the scenario of a sample of runs (first, last, spread) as the run does
        (run.setup_for: the reference within the simulated plant's limits, every fault active at some
        sample), so that a spec whose runs cannot be built is refused before anything runs.  Before,
        only Scenario.from_dict was checked here: a zero-length fault in run 1 became an error row
        (exit 1, 'failed'), the same in run 0 was refused as bad input."""
        from ..simulate import check_fault_samples, check_reference, scenario_overrides
        cfg = load_plant_config(self.config_dir / "eha_params.yaml")
        idx = sorted({int(i) for i in np.linspace(0, self.runs - 1, min(n, self.runs))})
        for i in idx:
            try:
                sc = Scenario.from_dict(self.scenario_doc(i))
                true_plant = cfg.plant.replace(**scenario_overrides(cfg.plant, sc.plant_overrides))
                check_reference(sc, true_plant)
                check_fault_samples(sc, cfg.sample_period_s)
            except ConfigError as exc:
                raise _err(f"{where}: run {i}: {exc}") from None

    # ----------------------------------------------------------------------------------------
    def design(self) -> list[dict]:
        """The axis values of every run: a list of ``runs`` dicts {axis name: value}."""
        if self._design_cache is not None:
            return self._design_cache
        names = list(self.axes)
        if self.method == "grid":
            grids = [self.axes[n].grid_values() for n in names]
            pts = [dict(zip(names, p)) for p in itertools.product(*grids)]
            out = [dict(p) for p in pts for _ in range(self.repeats)]
        elif self.method == "random":
            out = [self.point_random(i) for i in range(self.runs)]
        else:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.runs, 2]))
            n, d = self.runs, len(names)
            # Latin hypercube: in each dimension, one sample in each of the n equal strata, permuted
            u = (rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T + rng.random((n, d))) / n
            out = [{nm: self.axes[nm].from_unit(float(u[i, j])) for j, nm in enumerate(names)} for i in range(n)]
        self._design_cache = out
        return out

    def point_random(self, index: int) -> dict:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, index, 1]))
        return {n: ax.from_unit(float(rng.random())) for n, ax in self.axes.items()}

    def point(self, index: int) -> dict:
        """The axis values of run ``index``."""
        if not 0 <= index < self.runs:
            raise _err(f"run index {index} is outside 0..{self.runs - 1}")
        if self.method == "random":
            return self.point_random(index)
        return self.design()[index]

    def scenario_doc(self, index: int, point: Mapping | None = None) -> dict:
        """The complete ``simulate`` scenario mapping of run ``index`` (a plain YAML-able dict)."""
        point = self.point(index) if point is None else point
        return scenario_for(self, index, point)


def _axis_doc(a: Axis) -> dict:
    d: dict[str, Any] = {"values": list(a.values)} if a.values is not None else {"range": list(a.range)}
    if a.scale != "linear":
        d["scale"] = a.scale
    if a.steps is not None:
        d["steps"] = a.steps
    return d


def run_seed(campaign_seed: int, index: int) -> int:
    """The seed of run ``index``: a 31-bit integer from SeedSequence([campaign_seed, index])."""
    return int(np.random.SeedSequence([int(campaign_seed), int(index)]).generate_state(1)[0] & 0x7FFFFFFF)


def fault_for(kind: str, sensor: str, magnitude: float | None, onset_s: float, duration_s: float | None,
              fields: Mapping[str, Any], gain_reference_pa: float, seed: int) -> dict:
    """A fault spec (core/faults.py) of ``kind`` whose size is ``magnitude`` in sensor units (Pa or m):
    bias: the step; ramp: the level reached after ``ramp_time_s`` (rate = magnitude / ramp_time_s) and
    held; noise: half-width / std; gain: 1 + magnitude / gain_reference_pa (the reading error at that
    pressure); paper_eq39: the peak of the Eq. (39) profile (9000 Pa nominal); piecewise: ``points``
    scaled so that max |value| = magnitude; stuck, dropout, delay: no magnitude (``fields`` only)."""
    f: dict[str, Any] = {"kind": kind, "sensor": sensor, "onset_s": float(onset_s)}
    if duration_s is not None:
        f["duration_s"] = float(duration_s)
    fields = dict(fields)
    m = None if magnitude is None else float(magnitude)
    if kind in ("bias", "noise") and m is None:
        raise _err(f"fault kind {kind} needs fault.magnitude (an axis or the base fault)")
    if kind == "bias":
        f["magnitude"] = m
    elif kind == "ramp":
        t_r = float(fields.pop("ramp_time_s", 1.0))
        if m is None:
            raise _err("fault kind ramp needs fault.magnitude")
        f["rate"] = m / t_r
        f["max_abs"] = abs(m) if m != 0 else None
    elif kind == "noise":
        f["magnitude"] = abs(m)
        f["seed"] = seed
    elif kind == "gain":
        f["gain"] = 1.0 + (0.0 if m is None else m) / gain_reference_pa
    elif kind == "paper_eq39":
        f["magnitude"] = 1.0 if m is None else m / PAPER_EQ39_PEAK_PA
    elif kind == "piecewise":
        pts = [list(map(float, p)) for p in fields.pop("points")]
        peak = max(abs(p[1]) for p in pts) or 1.0
        f["points"] = [[p[0], p[1] * (1.0 if m is None else m / peak)] for p in pts]
    elif kind == "dropout":
        f["seed"] = seed
    fields.pop("ramp_time_s", None)
    fields.pop("points", None)
    f.update(fields)
    return f


def _magnitude_of(f: Mapping) -> float | None:
    """The campaign magnitude of an existing base fault spec (inverse of fault_for, where defined)."""
    k = f.get("kind")
    if k in ("bias", "noise"):
        return f.get("magnitude")
    if k == "ramp":
        return f.get("max_abs")
    if k == "paper_eq39":
        return float(f.get("magnitude", 1.0)) * PAPER_EQ39_PEAK_PA
    return None


def scenario_for(spec: CampaignSpec, index: int, point: Mapping) -> dict:
    """Apply the axis values ``point`` and run ``index``'s seeds to the base scenario."""
    sc = copy.deepcopy(spec.base)
    seed = run_seed(spec.seed, index)
    seeds = np.random.SeedSequence([spec.seed, index, 3]).generate_state(4)
    sc["name"] = f"{spec.name}_{index:06d}"
    sc["description"] = (f"campaign {spec.name} run {index} (campaign seed {spec.seed}, run seed {seed}): "
                         + ", ".join(f"{k}={v}" for k, v in point.items()))
    ref = dict(sc.get("reference") or {})
    noise = {k: dict(v) for k, v in (sc.get("sensor_noise") or {}).items()}
    over = dict(sc.get("plant_overrides") or {})
    fault_vals = {}
    for name, v in point.items():
        kind = axis_kind(name)
        if kind[0] == "reference":
            ref[kind[1]] = float(v)
        elif kind[0] == "fault":
            fault_vals[kind[1]] = v
        elif kind[0] == "noise":
            targets = ("head_pressure", "rod_pressure") if kind[1] == "pressures" else (kind[1],)
            for s in targets:
                d = noise.setdefault(s, {})
                d[kind[2]] = float(v)
                if kind[2] == "amplitude":
                    d.setdefault("noise", "uniform")
        elif kind[0] == "plant":
            over[kind[1]] = {"scale": float(v)} if kind[2] == "scale" else float(v)
    for j, s in enumerate(SENSOR_NAMES):      # every sensor's noise seed comes from the run seed
        if s in noise:
            noise[s]["seed"] = int(seeds[j] & 0x7FFFFFFF)
    faults = list(sc.get("faults") or [])
    if fault_vals:
        base_f = dict(faults[0]) if faults else {}
        kind = fault_vals.get("kind", base_f.get("kind"))
        if kind == NO_FAULT:
            faults = []
        else:
            same_kind = base_f.get("kind") == kind
            fields = dict(spec.fault_defaults.get(kind, {}))
            if same_kind:   # keep the base fault's own fields of this kind
                fields.update({k: v for k, v in base_f.items()
                               if k not in ("kind", "sensor", "name", "onset_s", "duration_s", "magnitude",
                                            "rate", "max_abs", "gain", "seed", "points")})
            mag = fault_vals.get("magnitude", _magnitude_of(base_f))
            faults = [fault_for(kind, fault_vals.get("sensor", base_f.get("sensor", "rod_pressure")), mag,
                                fault_vals.get("onset_s", base_f.get("onset_s", 0.0)),
                                fault_vals.get("duration_s", base_f.get("duration_s")), fields,
                                spec.gain_reference_pa, int(seeds[3] & 0x7FFFFFFF))]
    else:
        for f in faults:
            if f.get("kind") in ("noise", "dropout"):
                f["seed"] = int(seeds[3] & 0x7FFFFFFF)
    sc["reference"] = ref
    sc["faults"] = faults
    if noise:
        sc["sensor_noise"] = noise
    if over:
        sc["plant_overrides"] = over
    return sc
