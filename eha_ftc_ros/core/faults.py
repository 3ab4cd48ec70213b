"""Sensor fault models and their composition (pure Python, no ROS).

A fault acts on one of the three sensors of SENSOR_NAMES.  It is built from a plain dict (as
read from YAML or received by a ROS node) with a ``kind`` key::

    {"kind": "bias", "sensor": "rod_pressure", "onset_s": 6.0, "duration_s": 12.0,
     "magnitude": 6000.0}

Common fields: ``kind``, ``sensor``, ``name`` (optional label, default "<sensor>_<kind>"),
``onset_s`` (default 0), ``duration_s`` (default inf = forever; null is read as inf).  A fault
is active while ``onset_s <= t < onset_s + duration_s``; outside that window it passes its
input through unchanged.  Kind-specific fields (required unless a default is shown):

==========  ==============================================================================
paper_eq39  ``magnitude`` (1.0): additive ``magnitude * paper_eq39_pa(t - onset_s)`` (Pa)
bias        ``magnitude``: additive step, sensor units
ramp        ``rate`` (units/s), ``max_abs`` (null = no saturation): additive rate*(t-onset)
stuck       --: output frozen at the last healthy value seen before onset
gain        ``gain``: output = input * gain (sensor aging)
noise       ``magnitude``, ``distribution`` ("uniform"), ``seed`` (0): additive noise,
            uniform half-width or gaussian std = magnitude
dropout     ``mean_on_s``, ``mean_off_s``, ``mode`` ("hold"), ``seed`` (0): random spans
            reading 0 ("zero") or the last output before the span ("hold")
delay       ``samples`` (int >= 1): healthy value from that many samples ago
piecewise   ``points``: [[t_rel_s, value], ...], t_rel_s >= 0 strictly increasing, additive,
            linear in between, held at the end values outside the range
==========  ==============================================================================

Every field has a physical range (FIELD_RANGES, docs/model.md), enforced by validate_fault_spec:
a fault's size is bounded by FULL_SCALE_MULTIPLE times the sensor's full scale (SENSOR_RANGES),
and every reading a FaultSet outputs for a faulted sensor is clipped to the sensor's measurement
range, as a real transducer saturates.

Faults on the same sensor compose in listed order (the output of one is the input of the
next); ``stuck`` and ``delay`` act on the *healthy* history and so discard the effect of
faults listed before them.  Stateful kinds keep history: FaultSet.apply / apply_array must be
called exactly once per sample, in time order (call reset() to start over).
"""
from __future__ import annotations

import bisect
import copy
import math
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, Sized

import numpy as np

from .params import ConfigError, load_yaml, yaml_float_hint

SENSOR_NAMES = ("position", "head_pressure", "rod_pressure")
SENSOR_UNITS = {"position": "m", "head_pressure": "Pa", "rod_pressure": "Pa"}

#: measurement range (lo, hi) of each sensor in its unit, the one source of truth (docs/model.md):
#: position = +-(half stroke 30 mm + 5 mm), pressures 0..250 bar (absolute; relief valves at 100 bar)
SENSOR_RANGES = {"position": (-0.035, 0.035), "head_pressure": (0.0, 2.5e7), "rod_pressure": (0.0, 2.5e7)}
#: a fault's size (bias, noise, ramp travel, piecewise values, ...) may reach this many full scales
FULL_SCALE_MULTIPLE = 2.0
#: gain faults: gain in [0, GAIN_MAX]
GAIN_MAX = 10.0
#: faults in one list of specs (a scenario, a faults file): each costs every sample, and a
#: 250-kB faults file of 50000 aliases of one fault took 4 s to validate (the injector's only thread)
#: and 13.5 ms a sample after
MAX_FAULTS = 100
#: delay faults: samples in [1, MAX_DELAY_SAMPLES] (1 s at the default 1 ms sample period)
MAX_DELAY_SAMPLES = 1000
#: smallest sample period assumed when none is given (s): dropout means must be >= one sample
MIN_SAMPLE_PERIOD_S = 1e-3
#: ramps without a finite duration or max_abs must stay within range over this long (s; = the
#: longest scenario)
LONGEST_FAULT_S = 3600.0
#: piecewise faults: at most this many points
MAX_POINTS = 10000
#: noise / dropout seeds: integers in [0, MAX_SEED]
MAX_SEED = 2 ** 63 - 1
#: DropoutFault.apply toggles at most this many spans per sample, then restarts its span clock at
#: the sample (a guard: validated means >= one sample never need more than a few)
MAX_TOGGLES_PER_SAMPLE = 1000


def full_scale(sensor: str) -> float:
    """Full scale (span hi - lo of SENSOR_RANGES) of ``sensor`` in its unit (m or Pa)."""
    lo, hi = SENSOR_RANGES[sensor]
    return hi - lo


def fault_size_limit(sensor: str) -> float:
    """Largest |size| of a fault on ``sensor`` (its unit): FULL_SCALE_MULTIPLE full scales."""
    return FULL_SCALE_MULTIPLE * full_scale(sensor)


def clip_reading(sensor: str, value: float) -> float:
    """``value`` (sensor unit) saturated to the sensor's measurement range (NaN stays NaN)."""
    lo, hi = SENSOR_RANGES[sensor]
    return lo if value < lo else (hi if value > hi else value)


def in_range(sensor: str, value: float) -> bool:
    """True when ``value`` (sensor unit) is finite and inside the sensor's measurement range."""
    lo, hi = SENSOR_RANGES[sensor]
    return lo <= value <= hi

#: Paper Eq. (39) fault profile: (time since onset in s, additive fault in Pa), linear in
#: between, 0 before the first and 3500 Pa after the last breakpoint.
PAPER_EQ39_BREAKPOINTS = (
    (0.0, 0.0),
    (4.95, 0.0),
    (5.0, 6000.0),
    (9.95, 6000.0),
    (10.0, 0.0),
    (18.0, 0.0),
    (19.0, 9000.0),
    (20.0, 3500.0),
    (25.0, 3500.0),
)
_EQ39_T = np.array([p[0] for p in PAPER_EQ39_BREAKPOINTS], dtype=np.float64)
_EQ39_V = np.array([p[1] for p in PAPER_EQ39_BREAKPOINTS], dtype=np.float64)

_NOISE_DISTRIBUTIONS = ("uniform", "gaussian")
_DROPOUT_MODES = ("zero", "hold")
_NOISE_BLOCK = 1024  # noise samples drawn per numpy call


def paper_eq39_pa(t):
    """Paper Eq. (39) fault profile in Pa at time ``t`` (s since the fault's onset).

    ``t``: float or array of any shape.  Returns a float for scalar input, otherwise a float64
    array of the same shape.  Held at 0 for t < 0 and at 3500 Pa for t > 25 s.
    """
    arr = np.asarray(t, dtype=np.float64)
    out = np.interp(arr, _EQ39_T, _EQ39_V)
    if arr.ndim == 0:
        return float(out)
    return out


def injected(faulted, healthy):
    """Injected fault = faulted reading - healthy reading.

    Accepts two dicts keyed by sensor name (returns a dict of the common keys), two floats
    (returns a float), two numpy arrays (returns an array) or two equal-length sequences
    (returns a tuple).  Units are those of the sensor(s).
    """
    if isinstance(faulted, Mapping):
        if not isinstance(healthy, Mapping):
            raise ConfigError("injected: healthy must be a dict when faulted is a dict")
        missing = [k for k in faulted if k not in healthy]
        if missing:
            raise ConfigError(f"injected: healthy has no value for {', '.join(missing)}")
        return {k: float(faulted[k]) - float(healthy[k]) for k in faulted}
    if isinstance(faulted, np.ndarray) or isinstance(healthy, np.ndarray):
        return np.asarray(faulted, dtype=np.float64) - np.asarray(healthy, dtype=np.float64)
    if isinstance(faulted, (int, float)) and isinstance(healthy, (int, float)):
        return float(faulted) - float(healthy)
    f = tuple(faulted)
    h = tuple(healthy)
    if len(f) != len(h):
        raise ConfigError(f"injected: faulted has {len(f)} values but healthy has {len(h)}")
    return tuple(float(a) - float(b) for a, b in zip(f, h))


# --------------------------------------------------------------------------------------------
# spec validation
# --------------------------------------------------------------------------------------------
_REQUIRED = object()

_COMMON_FIELDS = ("kind", "sensor", "name", "onset_s", "duration_s")

# kind -> {field: default or _REQUIRED}; order is the order of the normalised spec
KIND_FIELDS: dict[str, dict[str, Any]] = {
    "paper_eq39": {"magnitude": 1.0},
    "bias": {"magnitude": _REQUIRED},
    "ramp": {"rate": _REQUIRED, "max_abs": None},
    "stuck": {},
    "gain": {"gain": _REQUIRED},
    "noise": {"magnitude": _REQUIRED, "distribution": "uniform", "seed": 0},
    "dropout": {"mean_on_s": _REQUIRED, "mean_off_s": _REQUIRED, "mode": "hold", "seed": 0},
    "delay": {"samples": _REQUIRED},
    "piecewise": {"points": _REQUIRED},
}
FAULT_KINDS = tuple(KIND_FIELDS)

#: human-readable range of every fault field (docs/model.md has the same table with numbers)
FIELD_RANGES = {
    "name": "a non-empty string (default <sensor>_<kind>)",
    "onset_s": "finite, >= 0 s",
    "duration_s": ">= 0 s, .inf (or null) = forever",
    "magnitude": "|m| <= FULL_SCALE_MULTIPLE x full scale (noise: >= 0; paper_eq39: that / 9000 Pa)",
    "gain": f"[0, {GAIN_MAX:g}]",
    "rate": "|rate| x min(duration_s, LONGEST_FAULT_S) <= FULL_SCALE_MULTIPLE x full scale "
            "(with max_abs: x one sample period)",
    "max_abs": "(0, FULL_SCALE_MULTIPLE x full scale]",
    "mean_on_s": "[sample period (default MIN_SAMPLE_PERIOD_S), LONGEST_FAULT_S] s",
    "mean_off_s": "[sample period (default MIN_SAMPLE_PERIOD_S), LONGEST_FAULT_S] s",
    "samples": f"integer in [1, {MAX_DELAY_SAMPLES}]",
    "seed": "integer in [0, 2^63 - 1]",
    "distribution": "uniform or gaussian",
    "mode": "hold or zero",
    "points": f"1..{MAX_POINTS} points, t_rel_s >= 0 increasing, |value| <= FULL_SCALE_MULTIPLE x full scale",
}


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def _number(label: str, key: str, v: Any, *, allow_inf: bool = False, minimum: float | None = None,
            strict: bool = False) -> float:
    """Return ``v`` as a float or raise ConfigError naming the fault and the field."""
    if not _is_number(v):
        hint = ""
        if isinstance(v, str):
            if v.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
                hint = (" (YAML writes NaN as .nan and infinity as .inf; only duration_s may be .inf, "
                        "every other field must be finite)")
            else:
                hint = yaml_float_hint(v)
        raise ConfigError(f"fault '{label}': {key} must be a number, got {type(v).__name__} {v!r}{hint}")
    x = float(v)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ConfigError(f"fault '{label}': {key} must be finite, got {x!r}")
    if minimum is not None:
        if strict and not x > minimum:
            raise ConfigError(f"fault '{label}': {key} must be > {minimum:g}, got {x!r}")
        if not strict and not x >= minimum:
            raise ConfigError(f"fault '{label}': {key} must be >= {minimum:g}, got {x!r}")
    return x


def _integer(label: str, key: str, v: Any, minimum: int, maximum: int | None = None, why: str = "") -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ConfigError(f"fault '{label}': {key} must be an integer, got {type(v).__name__} {v!r}")
    if v < minimum:
        raise ConfigError(f"fault '{label}': {key} must be >= {minimum}, got {int(v)}")
    if maximum is not None and v > maximum:
        raise ConfigError(f"fault '{label}': {key} = {int(v)} is outside its range [{minimum}, {maximum}]{why}")
    return int(v)


def _within(label: str, key: str, x: float, lo: float, hi: float, why: str) -> float:
    """``x`` if lo <= x <= hi, else a ConfigError naming the field, the value and the range."""
    if not lo <= x <= hi:
        raise ConfigError(f"fault '{label}': {key} = {x!r} is outside its range [{lo:g}, {hi:g}] ({why})")
    return x


def _choice(label: str, key: str, v: Any, choices: Sequence[str]) -> str:
    if not isinstance(v, str) or v not in choices:
        raise ConfigError(f"fault '{label}': {key} must be one of {', '.join(choices)}, got {v!r}")
    return v


def _points(label: str, v: Any, limit: float, unit: str) -> list[list[float]]:
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) < 1:
        raise ConfigError(f"fault '{label}': points must be a non-empty list of [t_rel_s, value], got {v!r}")
    if len(v) > MAX_POINTS:
        raise ConfigError(f"fault '{label}': points has {len(v)} points, at most {MAX_POINTS} are allowed")
    out: list[list[float]] = []
    for i, p in enumerate(v):
        if isinstance(p, (str, bytes)) or not isinstance(p, Sequence) or len(p) != 2:
            raise ConfigError(f"fault '{label}': points[{i}] must be a pair [t_rel_s, value], got {p!r}")
        t = _number(label, f"points[{i}] t_rel_s", p[0], minimum=0.0)
        val = _number(label, f"points[{i}] value", p[1])
        if out and not t > out[-1][0]:
            raise ConfigError(f"fault '{label}': points times must be strictly increasing, "
                              f"points[{i}] t_rel_s = {t!r} after {out[-1][0]!r}")
        val = _within(label, f"points[{i}] value", val, -limit, limit,
                      f"{unit}, {FULL_SCALE_MULTIPLE:g} x the sensor's full scale")
        out.append([t, val])
    return out


def _label(spec: Mapping[str, Any]) -> str:
    name = spec.get("name")
    if isinstance(name, str) and name:
        return name
    sensor, kind = spec.get("sensor"), spec.get("kind", "?")
    return f"{sensor}_{kind}" if isinstance(sensor, str) and sensor else str(kind)  # no '?_paper_eq39'


def _one_edit_from(a: str, b: str) -> bool:
    """``a`` is ``b`` with one character inserted, deleted, replaced, or two neighbours swapped."""
    if a == b or abs(len(a) - len(b)) > 1:
        return a == b
    if len(a) == len(b):
        diff = [i for i in range(len(a)) if a[i] != b[i]]
        return len(diff) == 1 or (len(diff) == 2 and diff[1] == diff[0] + 1
                                  and a[diff[0]] == b[diff[1]] and a[diff[1]] == b[diff[0]])
    short, long_ = (a, b) if len(a) < len(b) else (b, a)
    return any(long_[:i] + long_[i + 1:] == short for i in range(len(long_)))


def validate_fault_spec(spec: Mapping[str, Any], sample_period_s: float | None = None) -> dict:
    """Check a fault spec and return a normalised copy with every default filled in.

    ``spec``: mapping with ``kind``, ``sensor`` and the fields of that kind (see module doc).
    ``sample_period_s``: the sample period (s) dropout means must reach (None: MIN_SAMPLE_PERIOD_S).
    Every field must be inside its physical range (FIELD_RANGES / field_range).
    Returns a new dict of plain Python types (floats, ints, str, lists) in a fixed key order:
    kind, sensor, name, onset_s, duration_s, then the kind's fields.  Idempotent.  Raises
    ConfigError (a ValueError) naming the fault, the offending field, its value and its range.
    """
    if not isinstance(spec, Mapping):
        raise ConfigError(f"fault spec must be a mapping, got {type(spec).__name__} {spec!r}")
    label = _label(spec)
    kind = spec.get("kind")
    if kind is None:
        raise ConfigError(f"fault '{label}': missing required field 'kind' (one of {', '.join(FAULT_KINDS)})")
    if not isinstance(kind, str) or kind not in KIND_FIELDS:
        raise ConfigError(f"fault '{label}': unknown kind {kind!r} (one of {', '.join(FAULT_KINDS)})")
    fields = KIND_FIELDS[kind]
    unknown = [k for k in spec if k not in _COMMON_FIELDS and k not in fields]
    if unknown:
        import difflib
        known = list(_COMMON_FIELDS) + list(fields)
        close = difflib.get_close_matches(str(unknown[0]), known, n=1)
        raise ConfigError(f"fault '{label}': unknown field(s) {', '.join(map(repr, unknown))} "
                          f"for kind '{kind}'" + (f", did you mean '{close[0]}'?" if close else "")
                          + f" (allowed: {', '.join(known)})")
    if "sensor" not in spec:
        raise ConfigError(f"fault '{label}': missing required field 'sensor' (one of {', '.join(SENSOR_NAMES)})")
    sensor = spec["sensor"]
    if not isinstance(sensor, str) or sensor not in SENSOR_NAMES:
        raise ConfigError(f"fault '{label}': unknown sensor {sensor!r} (one of {', '.join(SENSOR_NAMES)})")
    name = spec.get("name")
    if name is None:
        name = f"{sensor}_{kind}"
    elif not isinstance(name, str) or not name:
        raise ConfigError(f"fault '{label}': name must be a non-empty string, got {name!r}")
    label = name

    out: dict[str, Any] = {"kind": kind, "sensor": sensor, "name": name}
    out["onset_s"] = _number(label, "onset_s", spec.get("onset_s", 0.0), minimum=0.0)
    dur = spec.get("duration_s", math.inf)
    out["duration_s"] = math.inf if dur is None else _number(label, "duration_s", dur, allow_inf=True, minimum=0.0)

    raw: dict[str, Any] = {}
    for key, default in fields.items():
        if key not in spec:
            if default is _REQUIRED:
                raise ConfigError(f"fault '{label}': missing required field '{key}' for kind '{kind}'")
            raw[key] = default
        else:
            raw[key] = spec[key]
    unit = SENSOR_UNITS[sensor]
    limit = fault_size_limit(sensor)
    fs_why = f"{unit}, {FULL_SCALE_MULTIPLE:g} x the {sensor} full scale of {full_scale(sensor):g} {unit}"
    T = MIN_SAMPLE_PERIOD_S if sample_period_s is None else float(sample_period_s)
    for key, v in raw.items():
        if key == "magnitude":
            minimum = 0.0 if kind == "noise" else None
            v = _number(label, key, v, minimum=minimum)
            if kind == "paper_eq39":     # a multiplier of the Eq. (39) profile (peak 9000 Pa)
                peak = max(abs(b[1]) for b in PAPER_EQ39_BREAKPOINTS)
                v = _within(label, key, v, -limit / peak, limit / peak,
                            f"x the Eq. (39) profile of peak {peak:g} Pa; {fs_why}")
            else:
                v = _within(label, key, v, 0.0 if kind == "noise" else -limit, limit, fs_why)
        elif key == "gain":
            v = _within(label, key, _number(label, key, v), 0.0, GAIN_MAX, "a sensor gain")
        elif key == "max_abs":
            v = None if v is None else _within(label, key, _number(label, key, v, minimum=0.0, strict=True),
                                               0.0, limit, fs_why)
        elif key == "rate":
            v = _number(label, key, v)
            if raw.get("max_abs") is not None:   # saturated: reaching the limit within a sample is a step
                span, why = T, f"{unit}/s: the full {limit:g} {unit} within one {T:g} s sample"
            else:
                span = min(out["duration_s"], LONGEST_FAULT_S)
                why = (f"{unit}/s: the ramp must stay within {limit:g} {unit} over its "
                       f"{'duration' if span == out['duration_s'] else 'longest duration'} of {span:g} s; "
                       "set max_abs or a shorter duration_s for a steeper ramp")
            hi = limit / span if span > 0 else limit / T
            v = _within(label, key, v, -hi, hi, why)
        elif key in ("mean_on_s", "mean_off_s"):
            v = _number(label, key, v, minimum=0.0, strict=True)
            v = _within(label, key, v, T, LONGEST_FAULT_S, f"s, at least one sample period of {T:g} s")
        elif key == "seed":
            v = _integer(label, key, v, 0, MAX_SEED)
        elif key == "samples":
            v = _integer(label, key, v, 1, MAX_DELAY_SAMPLES,
                         f" (the longest delay: {MAX_DELAY_SAMPLES} samples = 1 s at the default 1 ms sample period)")
        elif key == "distribution":
            v = _choice(label, key, v, _NOISE_DISTRIBUTIONS)
        elif key == "mode":
            v = _choice(label, key, v, _DROPOUT_MODES)
        elif key == "points":
            v = _points(label, v, limit, unit)
        out[key] = v
    return out


def field_range_text(sensor: str, field: str, sample_period_s: float | None = None) -> str:
    """The range of ``field`` on ``sensor`` in numbers and units, for reasons and descriptions."""
    lim, u = fault_size_limit(sensor), SENSOR_UNITS.get(sensor, "")
    T = MIN_SAMPLE_PERIOD_S if sample_period_s is None else float(sample_period_s)
    peak = max(abs(b[1]) for b in PAPER_EQ39_BREAKPOINTS)
    return {
        "magnitude": f"[-{lim:g}, {lim:g}] {u} (noise: [0, {lim:g}] {u}; paper_eq39: a factor in "
                     f"[-{lim / peak:g}, {lim / peak:g}] of the {peak:g} Pa profile)",
        "rate": f"|rate| <= {lim:g} {u} / min(duration_s, {LONGEST_FAULT_S:g} s); with max_abs <= {lim / T:g} {u}/s",
        "max_abs": f"(0, {lim:g}] {u}, 0 = no saturation",
        "gain": f"[0, {GAIN_MAX:g}]",
        "mean_on_s": f"[{T:g}, {LONGEST_FAULT_S:g}] s", "mean_off_s": f"[{T:g}, {LONGEST_FAULT_S:g}] s",
        "samples": f"integer [1, {MAX_DELAY_SAMPLES}]", "seed": f"integer [0, {MAX_SEED}]",
        "points": f"flat [t0, v0, t1, v1, ...], t >= 0 s increasing, |v| <= {lim:g} {u}, <= {MAX_POINTS} points",
    }.get(field, FIELD_RANGES.get(field, "see docs/model.md"))


#: a kind and benign companion fields for checking one field on its own (validate_field)
_FIELD_PROBES = {
    "name": ("bias", {"magnitude": 0.0}), "onset_s": ("bias", {"magnitude": 0.0}),
    "duration_s": ("bias", {"magnitude": 0.0}), "magnitude": ("bias", {}), "rate": ("ramp", {"max_abs": None}),
    "max_abs": ("ramp", {"rate": 0.0}), "gain": ("gain", {}), "distribution": ("noise", {"magnitude": 0.0}),
    "seed": ("noise", {"magnitude": 0.0}), "mean_on_s": ("dropout", {"mean_off_s": 1.0}),
    "mean_off_s": ("dropout", {"mean_on_s": 1.0}), "mode": ("dropout", {"mean_on_s": 1.0, "mean_off_s": 1.0}),
    "samples": ("delay", {}), "points": ("piecewise", {}),
}
FIELD_NAMES = tuple(_FIELD_PROBES)


def validate_field(sensor: str, field: str, value: Any, sample_period_s: float | None = None) -> Any:
    """Check one fault field on its own (no kind chosen yet) and return its normalised value.

    The range is the loosest over the kinds that have the field: magnitude as a bias (|m| <=
    fault_size_limit), rate as a saturated ramp (within the limit in one sample), the rest as in
    validate_fault_spec; the full spec is checked again when a kind is set.  Raises ConfigError
    "<field> ...: value, range" without the fault label.
    """
    if sensor not in SENSOR_NAMES:
        raise ConfigError(f"unknown sensor {sensor!r} (one of {', '.join(SENSOR_NAMES)})")
    if field not in _FIELD_PROBES:
        raise ConfigError(f"unknown fault field {field!r} (one of kind, {', '.join(FIELD_NAMES)})")
    kind, extra = _FIELD_PROBES[field]
    spec = {"kind": kind, "sensor": sensor, **extra, field: value}
    if field == "rate":
        spec["max_abs"] = fault_size_limit(sensor)
    try:
        return validate_fault_spec(spec, sample_period_s)[field]
    except ConfigError as exc:
        msg = str(exc)
        prefix = f"fault '{_label(spec)}': "
        raise ConfigError(msg[len(prefix):] if msg.startswith(prefix) else msg) from None


# --------------------------------------------------------------------------------------------
# fault objects
# --------------------------------------------------------------------------------------------
class _Interp1:
    """Scalar piecewise-linear interpolation on sorted knots, held at the end values."""

    __slots__ = ("ts", "vs", "slopes", "n")

    def __init__(self, points: Sequence[Sequence[float]]) -> None:
        self.ts = [float(p[0]) for p in points]
        self.vs = [float(p[1]) for p in points]
        self.n = len(self.ts)
        self.slopes = [(self.vs[i + 1] - self.vs[i]) / (self.ts[i + 1] - self.ts[i]) for i in range(self.n - 1)]

    def __call__(self, x: float) -> float:
        i = bisect.bisect_right(self.ts, x)
        if i == 0:
            return self.vs[0]
        if i >= self.n:
            return self.vs[-1]
        return self.vs[i - 1] + self.slopes[i - 1] * (x - self.ts[i - 1])


class Fault:
    """Base class: one fault on one sensor.  Create with make_fault(spec)."""

    kind = ""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self._spec = validate_fault_spec(spec)
        if self._spec["kind"] != self.kind:
            raise ConfigError(f"fault '{self._spec['name']}': kind {self._spec['kind']!r} given to {type(self).__name__}")
        self.sensor: str = self._spec["sensor"]
        self.name: str = self._spec["name"]
        self.onset_s: float = self._spec["onset_s"]
        self.end_s: float = self.onset_s + self._spec["duration_s"]
        self.reset()

    @property
    def spec(self) -> dict:
        """Normalised spec (a copy; see validate_fault_spec)."""
        return copy.deepcopy(self._spec)

    def is_active(self, t_s: float) -> bool:
        """True while onset_s <= t_s < onset_s + duration_s (t_s in s)."""
        return self.onset_s <= t_s < self.end_s

    def reset(self) -> None:
        """Forget all history (stateful kinds); seeded kinds restart their random sequence."""

    def adopt_state(self, old: "Fault") -> None:
        """Carry the history of ``old`` (same kind, same sensor) over to this fault, so that changing
        one field of an active fault does not restart it: stuck keeps its frozen value, delay its
        history.  Other kinds are functions of (t - onset) and their seed and need nothing."""

    def apply(self, t_s: float, value_in: float, healthy: float) -> float:
        """Faulted value at time ``t_s`` (s).

        ``value_in``: the reading after the previous faults on this sensor; ``healthy``: the
        healthy reading (both in sensor units).  Outside the active window returns value_in.
        Stateful kinds must see every sample once, in time order.
        """
        if self.onset_s <= t_s < self.end_s:
            return self._active(t_s, value_in, healthy)
        return value_in

    def _active(self, t_s: float, value_in: float, healthy: float) -> float:  # pragma: no cover
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._spec!r})"


class PaperEq39Fault(Fault):
    kind = "paper_eq39"

    def __init__(self, spec: Mapping[str, Any]) -> None:
        super().__init__(spec)
        self._profile = _Interp1(PAPER_EQ39_BREAKPOINTS)
        self._mag = self._spec["magnitude"]

    def _active(self, t_s, value_in, healthy):
        return value_in + self._mag * self._profile(t_s - self.onset_s)


class BiasFault(Fault):
    kind = "bias"

    def __init__(self, spec: Mapping[str, Any]) -> None:
        super().__init__(spec)
        self._mag = self._spec["magnitude"]

    def _active(self, t_s, value_in, healthy):
        return value_in + self._mag


class RampFault(Fault):
    kind = "ramp"

    def __init__(self, spec: Mapping[str, Any]) -> None:
        super().__init__(spec)
        self._rate = self._spec["rate"]
        self._max = self._spec["max_abs"]

    def _active(self, t_s, value_in, healthy):
        d = self._rate * (t_s - self.onset_s)
        m = self._max
        if m is not None:
            if d > m:
                d = m
            elif d < -m:
                d = -m
        return value_in + d


class StuckFault(Fault):
    kind = "stuck"

    def reset(self) -> None:
        self._last_healthy: float | None = None
        self._frozen: float | None = None

    def adopt_state(self, old: "Fault") -> None:
        if isinstance(old, StuckFault):
            self._last_healthy, self._frozen = old._last_healthy, old._frozen

    def apply(self, t_s, value_in, healthy):
        if t_s < self.onset_s:
            self._last_healthy = healthy
            return value_in
        if t_s < self.end_s:
            if self._frozen is None:
                self._frozen = healthy if self._last_healthy is None else self._last_healthy
            return self._frozen
        return value_in


class GainFault(Fault):
    kind = "gain"

    def __init__(self, spec: Mapping[str, Any]) -> None:
        super().__init__(spec)
        self._gain = self._spec["gain"]

    def _active(self, t_s, value_in, healthy):
        return value_in * self._gain


class NoiseFault(Fault):
    kind = "noise"

    def reset(self) -> None:
        self._rng = np.random.default_rng(self._spec["seed"])
        self._buf: list[float] = []
        self._i = 0

    def _refill(self) -> None:
        m = self._spec["magnitude"]
        if self._spec["distribution"] == "uniform":
            self._buf = self._rng.uniform(-m, m, _NOISE_BLOCK).tolist()
        else:
            self._buf = self._rng.normal(0.0, m, _NOISE_BLOCK).tolist()
        self._i = 0

    def _active(self, t_s, value_in, healthy):
        if self._i >= len(self._buf):
            self._refill()
        n = self._buf[self._i]
        self._i += 1
        return value_in + n


class DropoutFault(Fault):
    """Alternating healthy / dropped spans from onset, lengths ~ Exp(mean_off_s) / Exp(mean_on_s).

    The span times depend only on the seed (not on the sample period); the first span starts
    after an Exp(mean_off_s) healthy interval.
    """

    kind = "dropout"

    def reset(self) -> None:
        self._rng = np.random.default_rng(self._spec["seed"])
        self._in_span = False
        self._next_toggle_s = self.onset_s + float(self._rng.exponential(self._spec["mean_off_s"]))
        self._last_out: float | None = None
        self._zero = self._spec["mode"] == "zero"

    def apply(self, t_s, value_in, healthy):
        if self.onset_s <= t_s < self.end_s:
            n = 0
            while t_s >= self._next_toggle_s:
                self._in_span = not self._in_span
                mean = self._spec["mean_on_s"] if self._in_span else self._spec["mean_off_s"]
                n += 1
                if n >= MAX_TOGGLES_PER_SAMPLE:   # guard: never loop forever, restart the span clock here
                    self._next_toggle_s = t_s + float(self._rng.exponential(mean))
                    break
                self._next_toggle_s += float(self._rng.exponential(mean))
            if self._in_span:
                if self._zero:
                    out = 0.0
                else:
                    out = value_in if self._last_out is None else self._last_out
            else:
                out = value_in
        else:
            out = value_in
        self._last_out = out
        return out

    def spans(self, until_s: float) -> list[tuple[float, float]]:
        """Dropout spans [(start_s, end_s), ...] starting before ``until_s`` (s), clipped to the
        active window; computed with a fresh generator of the same seed (no side effects)."""
        rng = np.random.default_rng(self._spec["seed"])
        t = self.onset_s + float(rng.exponential(self._spec["mean_off_s"]))
        out = []
        stop = min(until_s, self.end_s)
        while t < stop and len(out) < 10_000_000:
            end = t + float(rng.exponential(self._spec["mean_on_s"]))
            out.append((t, min(end, self.end_s)))
            t = end + float(rng.exponential(self._spec["mean_off_s"]))
        return out


class DelayFault(Fault):
    kind = "delay"

    def reset(self) -> None:
        self._hist: deque[float] = deque(maxlen=self._spec["samples"] + 1)

    def adopt_state(self, old: "Fault") -> None:
        if isinstance(old, DelayFault):
            self._hist.extend(old._hist)

    def apply(self, t_s, value_in, healthy):
        h = self._hist
        h.append(healthy)
        if self.onset_s <= t_s < self.end_s:
            return h[0]
        return value_in


class PiecewiseFault(Fault):
    kind = "piecewise"

    def __init__(self, spec: Mapping[str, Any]) -> None:
        super().__init__(spec)
        self._profile = _Interp1(self._spec["points"])

    def _active(self, t_s, value_in, healthy):
        return value_in + self._profile(t_s - self.onset_s)


_R0, _R1, _R2 = (SENSOR_RANGES[n] for n in SENSOR_NAMES)

_CLASSES: dict[str, type[Fault]] = {c.kind: c for c in (
    PaperEq39Fault, BiasFault, RampFault, StuckFault, GainFault, NoiseFault, DropoutFault,
    DelayFault, PiecewiseFault)}
assert set(_CLASSES) == set(KIND_FIELDS)


def make_fault(spec: Mapping[str, Any]) -> Fault:
    """Build a Fault from a spec dict (validated; see validate_fault_spec)."""
    norm = validate_fault_spec(spec)
    return _CLASSES[norm["kind"]](norm)


# --------------------------------------------------------------------------------------------
# composition
# --------------------------------------------------------------------------------------------
class FaultSet:
    """Faults on all sensors; faults on the same sensor compose in listed order.

    apply() / apply_array() must be called exactly once per sample with non-decreasing time.
    """

    def __init__(self, faults: Iterable[Fault] = ()) -> None:
        self._faults: list[Fault] = []
        self._chains: tuple[list, list, list] = ([], [], [])
        self._last_t = -math.inf
        for f in faults:
            self._append(f)

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def from_specs(cls, specs: Iterable[Mapping[str, Any]] | None) -> "FaultSet":
        """FaultSet from a list of spec dicts (None = no faults).  Errors are prefixed 'faults[i]: '."""
        fs = cls()
        if specs is None:
            return fs
        if isinstance(specs, (str, bytes, Mapping)) or not isinstance(specs, Iterable):
            raise ConfigError(f"faults must be a list of fault specs, got {type(specs).__name__}")
        if isinstance(specs, Sized) and len(specs) > MAX_FAULTS:
            raise ConfigError(f"{len(specs)} faults, at most {MAX_FAULTS}")
        for i, s in enumerate(specs):
            try:
                fs._append(make_fault(s))
            except ConfigError as exc:
                raise ConfigError(f"faults[{i}]: {exc}") from None
        return fs

    @classmethod
    def from_yaml(cls, path: str | Path) -> "FaultSet":
        """FaultSet from the top-level ``faults:`` list of a YAML file (missing or null = none).

        Other top-level keys (scenario name, reference, ...) are ignored, except one a single edit
        away from ``faults`` (``fault:``, ``Faults:``, ``faluts:``): a typo, refused.  Errors name the file.
        """
        path = Path(path)
        doc = load_yaml(path)
        if doc is None:
            doc = {}
        if not isinstance(doc, dict):
            raise ConfigError(f"{path}: expected a mapping with a 'faults' list")
        specs = doc.get("faults")
        if "faults" not in doc:  # a typo (fault:) read as a file without faults: '0 fault(s)', success
            close = [k for k in doc if isinstance(k, str) and _one_edit_from(k.strip().lower(), "faults")]
            if close:
                raise ConfigError(f"{path}: no 'faults' list; did you mean 'faults' for {close[0]!r}?")
        if specs is not None and not isinstance(specs, list):
            raise ConfigError(f"{path}: 'faults' must be a list, got {type(specs).__name__}")
        try:
            return cls.from_specs(specs)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    def _append(self, fault: Fault) -> None:
        if not isinstance(fault, Fault):
            raise ConfigError(f"FaultSet holds Fault objects, got {type(fault).__name__}")
        self._faults.append(fault)
        self._chains[SENSOR_NAMES.index(fault.sensor)].append(fault.apply)

    def add(self, spec: Mapping[str, Any] | Fault) -> Fault:
        """Append a fault (spec dict or Fault) after the existing ones; returns the Fault.

        A fault added mid-run starts with empty history (delay: oldest available sample).
        """
        fault = spec if isinstance(spec, Fault) else make_fault(spec)
        self._append(fault)
        return fault

    def clear(self) -> None:
        """Remove every fault (time-order check restarts as well)."""
        self._faults.clear()
        for c in self._chains:
            c.clear()
        self._last_t = -math.inf

    def reset(self) -> None:
        """Reset the history of every fault and the time-order check (restart a run)."""
        for f in self._faults:
            f.reset()
        self._last_t = -math.inf

    # --- queries --------------------------------------------------------------------------
    @property
    def faults(self) -> tuple[Fault, ...]:
        return tuple(self._faults)

    def __len__(self) -> int:
        return len(self._faults)

    def specs(self) -> list[dict]:
        """Normalised specs of all faults, in order."""
        return [f.spec for f in self._faults]

    def active_sensors(self, t_s: float) -> tuple[str, ...]:
        """Sensors (SENSOR_NAMES order) with at least one fault active at ``t_s`` (s)."""
        return tuple(s for s in SENSOR_NAMES
                     if any(f.sensor == s and f.is_active(t_s) for f in self._faults))

    # --- per-sample -----------------------------------------------------------------------
    def apply_array(self, t_s: float, healthy: Sequence[float]) -> tuple[float, float, float]:
        """Faulted readings for one sample (fast path).

        ``t_s``: sample time (s), non-decreasing across calls; ``healthy``: 3 healthy readings
        in SENSOR_NAMES order (m, Pa, Pa).  Returns a tuple of 3 floats in the same order; the
        reading of every sensor that has a fault is clipped to its SENSOR_RANGES.
        """
        if t_s < self._last_t:
            raise ConfigError(f"FaultSet.apply: time went backwards ({t_s!r} s after {self._last_t!r} s); "
                              "call reset() to restart a run")
        self._last_t = t_s
        h0, h1, h2 = healthy
        c0, c1, c2 = self._chains
        v0, v1, v2 = h0, h1, h2
        # a faulted sensor saturates at its measurement range (healthy sensors pass untouched)
        if c0:
            for f in c0:
                v0 = f(t_s, v0, h0)
            v0 = _R0[0] if v0 < _R0[0] else (_R0[1] if v0 > _R0[1] else v0)
        if c1:
            for f in c1:
                v1 = f(t_s, v1, h1)
            v1 = _R1[0] if v1 < _R1[0] else (_R1[1] if v1 > _R1[1] else v1)
        if c2:
            for f in c2:
                v2 = f(t_s, v2, h2)
            v2 = _R2[0] if v2 < _R2[0] else (_R2[1] if v2 > _R2[1] else v2)
        return (float(v0), float(v1), float(v2))

    def apply(self, t_s: float, healthy: Mapping[str, float]) -> dict[str, float]:
        """Faulted readings for one sample: dict keyed by SENSOR_NAMES (all three required)."""
        try:
            vals = [healthy[s] for s in SENSOR_NAMES]
        except KeyError as exc:
            raise ConfigError(f"FaultSet.apply: healthy has no reading for sensor {exc.args[0]!r}") from None
        extra = [k for k in healthy if k not in SENSOR_NAMES]
        if extra:
            raise ConfigError(f"FaultSet.apply: unknown sensor(s) {', '.join(map(repr, extra))}")
        return dict(zip(SENSOR_NAMES, self.apply_array(t_s, vals)))
