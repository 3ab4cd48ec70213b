"""Pure-Python side of the fault injector's parameter interface (no rclpy).

Parameters ``faults.<sensor>.<field>`` map onto ``core.faults`` specs:

* :data:`FIELDS` - every field parameter a sensor has (besides ``kind``);
* :func:`parse_request` - split one set-parameters request into the new ``injection_enabled``
  value and the touched fields per sensor, rejecting what cannot be a fault request;
* :func:`build_fault` - the Fault of one sensor from the request and the current values
  (``None`` = no fault), validated by ``core.faults.make_fault``;
* :func:`scenario_faults` - the ``faults:`` of a YAML file, onsets shifted to start now;
* :data:`FIELD_TYPES` and :func:`pre_set` - the parameter types and the request rewrite that runs
  before rclpy's own checks (see below).

Semantics (docs/interfaces.md, docs/model.md):

* **Types, unset = default.**  Every field is declared statically typed *without* a value
  (``declare_parameter(name, Parameter.Type.DOUBLE)``): ``ros2 param describe`` shows its type, an
  unset field means the core default.  :func:`pre_set` turns an integer given for a double field
  into a double (``ros2 param set ... magnitude 6000`` works) and sends a value of the wrong type
  (``nan`` is the *string* 'nan' for ros2 param set: YAML's NaN is ``.nan``) to our own check, so
  the reason names the field, the value and the expected type instead of rclpy's generic one.
  magnitude, max_abs, gain, samples and seed carry their outer bound as a ROS descriptor range
  (:func:`ros_range`), which rclpy enforces with its own reason (name, min, max, value).
* **Every field is checked when it is set**, also while no kind is active
  (``core.faults.validate_field``); the whole fault is checked again when a kind is set.
* **Changing a field of an active fault keeps its onset** (a 5-s bias stays 5 s from where it
  started; stuck keeps its frozen value, delay its history).  Setting ``kind`` (even to the same
  kind) or ``onset_s`` re-arms it: onset = max(now, onset_s).
* **injection_enabled false** is a lock-out: it removes every active fault (parameter and scenario
  faults, from the next sample; the kinds read '' again) and refuses new ones.  Removing faults
  (``~/clear``, kind '') is always accepted.
* **Unknown names** (``faults.flow.kind``) reach our check (the node allows undeclared parameters
  for that) and are refused with a reason that lists the valid sensors / fields.
* **Faults given at start** (``-p faults.rod_pressure.kind:=bias -p ...:=6000.0`` or a params
  file, also one that ``ros2 param dump`` wrote: its ``null`` = unset) go through the same checks
  (:func:`start_items`, :func:`start_faults`) and are active from sample 0 (onset = max(0,
  onset_s)); a bad one stops the node at start with the same reason.

Errors are ``core.params.ConfigError`` (a ValueError) with a message for the caller.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Mapping

from ..core import faults as F
from ..core.params import ConfigError

SENSORS = F.SENSOR_NAMES
KIND_FIELDS = {k: tuple(v) for k, v in F.KIND_FIELDS.items()}
FIELDS = ("name", "onset_s", "duration_s") + tuple(dict.fromkeys(f for v in KIND_FIELDS.values() for f in v))
NONE_KINDS = ("", "none")
DISABLED = "fault injection is disabled (injection_enabled is false)"
#: parameter type name of every field (rclpy Parameter.Type member names)
FIELD_TYPES = {"kind": "STRING", "name": "STRING", "onset_s": "DOUBLE", "duration_s": "DOUBLE",
               "magnitude": "DOUBLE", "rate": "DOUBLE", "max_abs": "DOUBLE", "gain": "DOUBLE",
               "distribution": "STRING", "seed": "INTEGER", "mean_on_s": "DOUBLE", "mean_off_s": "DOUBLE",
               "mode": "STRING", "samples": "INTEGER", "points": "DOUBLE_ARRAY"}
assert set(FIELD_TYPES) == {"kind", *FIELDS}

#: a wrongly typed field value is renamed to this prefix + its name by pre_set, then refused by parse_request
BAD_TYPE = "__bad_type__."


def a_type(type_name: str) -> str:
    """'INTEGER' -> 'an integer', 'DOUBLE_ARRAY' -> 'a double array': a parameter type in a message."""
    w = type_name.lower().replace("_", " ")
    return ("an " if w[:1] in "aeiou" else "a ") + w


def ros_range(sensor: str, field: str):
    """(lo, hi) of the field for its ParameterDescriptor (integer_range / floating_point_range), the
    outer bound over the kinds; None where ROS has no range (arrays, strings, kind-dependent ones)."""
    lim = F.fault_size_limit(sensor)
    return {"magnitude": (-lim, lim), "max_abs": (0.0, lim), "gain": (0.0, F.GAIN_MAX),
            "samples": (1, F.MAX_DELAY_SAMPLES), "seed": (0, F.MAX_SEED)}.get(field)


def is_none_kind(kind) -> bool:
    return kind is None or (isinstance(kind, str) and kind.strip().lower() in NONE_KINDS)


def _field_of(name: str):
    """(sensor, field) of a declared fault parameter name, else None."""
    parts = name.split(".")
    if len(parts) == 3 and parts[0] == "faults" and parts[1] in SENSORS and parts[2] in FIELD_TYPES:
        return parts[1], parts[2]
    return None


def pre_set(params: Iterable[tuple[str, str, Any]], enabled: bool, active_kinds: Mapping[str, Any]) -> list:
    """Rewrite one request before rclpy checks it: ``params`` are (name, type name, value).

    Returns (name, type name, value) tuples: an INTEGER for a DOUBLE field becomes a DOUBLE, a
    value of another wrong type is renamed to BAD_TYPE + name (so that parse_request refuses it
    with a reason), and a request that sets injection_enabled false gets kind '' for every sensor
    whose kind is set (the lock-out removes the faults; ``active_kinds``: sensor -> current kind).
    """
    out = []
    disabling = False
    for name, tname, value in params:
        sf = _field_of(name)
        if name == "injection_enabled" and tname == "BOOL" and value is False and enabled:
            disabling = True
        if sf is not None and tname != FIELD_TYPES[sf[1]] and tname != "NOT_SET":
            want = FIELD_TYPES[sf[1]]
            if want == "DOUBLE" and tname == "INTEGER" and abs(value) <= 2 ** 53:
                tname, value = "DOUBLE", float(value)
            elif want == "DOUBLE_ARRAY" and tname == "INTEGER_ARRAY":
                tname, value = "DOUBLE_ARRAY", [float(v) for v in value]
            else:
                name = BAD_TYPE + name + "." + tname
        out.append((name, tname, value))
    if disabling:
        named = {n for n, _, _ in out}
        out += [(f"faults.{s}.kind", "STRING", "") for s, k in active_kinds.items()
                if not is_none_kind(k) and f"faults.{s}.kind" not in named]
    return out


#: what ``ros2 param dump`` writes for a parameter that has a type but no value; rcl reads it back
#: as this string, so a dumped file given to ``--params-file`` means "unset" here
DUMPED_UNSET = "null"


def is_dumped_unset(type_name: str, value) -> bool:
    """True for an override that ``ros2 param dump`` wrote for an unset parameter ('null', read
    back by rcl as a string): it means unset, not a string of the wrong type."""
    return type_name == "STRING" and value == DUMPED_UNSET


def start_items(params: Iterable[tuple[str, str, Any]]) -> list:
    """The fault overrides a node was started with (``params``: (name, type name, value) of every
    ``faults.*`` override), before the node declares them: a dumped ``null`` is dropped (unset),
    an integer for a double becomes a double (as :func:`pre_set` does at run time).  Raises
    ConfigError for a value of the wrong type or an unknown sensor / field (rclpy would refuse
    the first with its generic reason and ignore the second without a word)."""
    out = []
    for name, tname, value in params:
        sf = _field_of(name)
        if sf is not None and sf[1] != "kind" and is_dumped_unset(tname, value):
            continue
        out.append((name, tname, value))
    rewritten = pre_set(out, True, {})
    parse_request([(n, v, False) for n, _, v in rewritten], True)  # wrong types, unknown names
    return rewritten


def start_faults(items: Iterable[tuple[str, str, Any]], enabled: bool, sample_period_s: float | None = None) -> dict:
    """{sensor: Fault | None} of the fault overrides given at start (``items`` from
    :func:`start_items`), active from t = 0 (onset = max(0, onset_s)); ConfigError for an invalid
    fault, or for one given while ``injection_enabled`` is false."""
    values = {n: v for n, _, v in items}
    try:
        _, touched = parse_request([(n, v, False) for n, v in values.items()], enabled, None, sample_period_s)
        return build_request(touched, lambda s, f: values.get(f"faults.{s}.{f}"), 0.0, None, sample_period_s)
    except ConfigError as exc:
        raise ConfigError(f"faults given at start: {exc}") from None


def _is_seq(value) -> bool:
    return hasattr(value, "__len__") and not isinstance(value, (str, bytes, dict))


def _show(value, n: int = 8) -> str:
    """repr of a request value, a long array abbreviated (a rejected 500,000-point request used
    to be echoed whole: megabytes in the reply)."""
    if _is_seq(value) and len(value) > n:
        head = ", ".join(repr(v) for v in list(value[:n // 2]))
        return f"[{head}, ..., {value[-1]!r}] ({len(value)} values)"
    if _is_seq(value):  # rclpy hands arrays over as array('d', [...]): show them as the user wrote them
        return repr(list(value))
    return repr(value)


def _nan_hint(value) -> str:
    if isinstance(value, str) and value.strip().lower().lstrip("+-.") in ("nan", "inf", "infinity"):
        return " (YAML writes NaN as .nan and infinity as .inf: ros2 param set sent the string " \
               f"{value!r}; NaN is refused anyway, only duration_s may be .inf)"
    return ""


def parse_request(params: Iterable[tuple[str, Any, bool]], enabled: bool, declared: Callable[[str], bool] = None,
                  sample_period_s: float | None = None) -> tuple[bool, dict]:
    """``params``: (name, value, is_unset) per parameter of one request.

    Returns (injection_enabled after the request, {sensor: {field: value}}).  Raises
    ConfigError for a non-bool ``injection_enabled``, an unknown sensor / field / parameter
    (``declared(name)`` tells whether a non-fault name is declared), a field value of the wrong
    type or out of its range (core.faults.validate_field), an unset fault field, or a fault
    change while injection is (or becomes) disabled -- removing a fault (kind '') is always allowed.
    """
    touched: dict[str, dict] = {}
    for name, value, unset in params:
        if name.startswith(BAD_TYPE):
            raw, (name, _, tname) = name, name[len(BAD_TYPE):].rpartition(".")
            sf = _field_of(name)
            if sf is None:
                raise ConfigError(f"unknown parameter {raw!r}")
            sensor, field = sf
            raise ConfigError(f"{name} = {_show(value)}: expected {a_type(FIELD_TYPES[field])}, "
                              f"got {a_type(tname)}{_nan_hint(value)}; "
                              f"range: {F.field_range_text(sensor, field)}")
        if name == "injection_enabled":
            if not isinstance(value, bool):
                raise ConfigError("injection_enabled must be a bool")
            enabled = value
        elif name.startswith("faults."):
            parts = name.split(".", 2)
            if len(parts) != 3:
                raise ConfigError(f"{name}: expected faults.<sensor>.<field>")
            _, sensor, field = parts
            if sensor not in SENSORS:
                raise ConfigError(f"{name}: unknown sensor {sensor!r} (valid sensors: {', '.join(SENSORS)})")
            if field not in FIELD_TYPES:
                raise ConfigError(f"{name}: unknown fault field {field!r} (valid fields: {', '.join(FIELD_TYPES)})")
            if unset:
                raise ConfigError(f"{name}: cannot unset a fault field; set faults.<sensor>.kind to '' "
                                  "to remove the fault")
            if field == "kind":
                if not isinstance(value, str) or not (is_none_kind(value) or value in KIND_FIELDS):
                    raise ConfigError(f"{name} = {_show(value)}: unknown kind (one of '', {', '.join(F.FAULT_KINDS)})")
            else:
                try:
                    if field == "points" and _is_seq(value) and len(value) > 2 * F.MAX_POINTS:
                        raise ConfigError(f"{len(value) // 2} points, at most {F.MAX_POINTS} are allowed")
                    check = points_pairs(value) if field == "points" else value
                    if not (field == "max_abs" and value == 0):
                        F.validate_field(sensor, field, check, sample_period_s)
                except ConfigError as exc:
                    raise ConfigError(f"{name} = {_show(value)}: {exc}; range: "
                                      f"{F.field_range_text(sensor, field, sample_period_s)}") from None
            touched.setdefault(sensor, {})[field] = value
        elif declared is not None and not declared(name):
            raise ConfigError(f"unknown parameter {name!r} (fault fields are faults.<sensor>.<field>, sensors: "
                              f"{', '.join(SENSORS)})")
    removing_only = all(set(req) == {"kind"} and is_none_kind(req["kind"]) for req in touched.values())
    if touched and not enabled and not removing_only:
        raise ConfigError(f"{DISABLED}: request rejected (removing faults is always allowed: ~/clear)")
    return enabled, touched


def points_pairs(v) -> list:
    """Flat [t0, v0, t1, v1, ...] -> [[t0, v0], [t1, v1], ...] (ConfigError on odd length)."""
    v = list(v)
    if len(v) % 2 or not v:
        raise ConfigError("points must be a flat list [t0, v0, t1, v1, ...] of even length")
    return [[v[i], v[i + 1]] for i in range(0, len(v), 2)]


def build_fault(sensor: str, req: Mapping[str, Any], current: Callable[[str], Any], now_s: float,
                active=None, sample_period_s: float | None = None):
    """The Fault on ``sensor`` after a request: fields from ``req``, else ``current(field)``.

    An onset in the past or unset is ``now_s``; but when ``active`` (the sensor's current Fault)
    has the same kind and the request sets neither ``kind`` nor ``onset_s``, its onset is kept
    (changing a field does not re-arm the fault).  ``max_abs`` 0 = no saturation; ``points`` is a
    flat list [t0, v0, t1, v1, ...].  Returns None for kind '' / 'none'.
    """
    def val(f):
        return req[f] if f in req else current(f)
    kind = val("kind")
    if is_none_kind(kind):
        return None
    if kind not in KIND_FIELDS:
        raise ConfigError(f"unknown kind {kind!r} (one of {', '.join(F.FAULT_KINDS)})")
    spec = {"kind": kind, "sensor": sensor}
    for f in ("name", "duration_s") + KIND_FIELDS[kind]:
        v = val(f)
        if v is None or (f == "name" and v in ("", "None")):  # unset ('None': how a dump writes it, ros2cli#965)
            continue
        if f == "points":
            v = points_pairs(v)
        elif f == "max_abs" and v == 0:
            v = None
        spec[f] = v
    onset = val("onset_s")
    if onset is not None and not (isinstance(onset, (int, float)) and not isinstance(onset, bool)
                                  and math.isfinite(onset)):
        raise ConfigError(f"onset_s must be a finite number, got {onset!r}")
    if active is not None and active.kind == kind and "kind" not in req and "onset_s" not in req:
        spec["onset_s"] = active.onset_s
    else:
        spec["onset_s"] = max(now_s, float(onset if onset is not None else 0.0))
    F.validate_fault_spec(spec, sample_period_s)
    fault = F.make_fault(spec)
    if active is not None and active.kind == kind and spec["onset_s"] == active.onset_s:
        fault.adopt_state(active)
    return fault


def build_request(touched: Mapping[str, Mapping], current: Callable[[str, str], Any], now_s: float,
                  active: Mapping[str, Any] | None = None, sample_period_s: float | None = None) -> dict:
    """{sensor: Fault | None} for every touched sensor (``active``: sensor -> its current Fault or
    None); errors are prefixed ``faults.<sensor>: ``."""
    out = {}
    active = active or {}
    for sensor, req in touched.items():
        try:
            out[sensor] = build_fault(sensor, req, lambda f, s=sensor: current(s, f), now_s, active.get(sensor),
                                      sample_period_s)
        except (ConfigError, ValueError, TypeError) as exc:
            raise ConfigError(f"faults.{sensor}: {exc}") from None
    return out


#: a faults file larger than this is not one (and is never read whole into the node). MAX_FAULTS
#: faults take ~9 kB (24 ms to read and check); a file is read in the injector's parameter
#: callback, on the executor of every node it shares a process with: 1 MB of YAML held it ~3 s
#: (the realtime loop, and its watchdog, with it), 64 KiB of the densest YAML ~0.2 s
MAX_FAULTS_FILE_BYTES = 64 * 1024


def scenario_faults(path: str, t0: float) -> list:
    """The ``faults:`` of ``path`` with every onset shifted by ``t0`` (start now).  ConfigError,
    before anything is read, unless ``path`` is a regular file of at most MAX_FAULTS_FILE_BYTES
    (a FIFO blocked the node's only thread; /dev/zero would be read without end)."""
    from pathlib import Path
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise ConfigError(f"{path}: {'file not found' if not p.exists() else exc.strerror}") from None
    import stat
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{path}: not a regular file (a directory, FIFO or device)")
    if st.st_size > MAX_FAULTS_FILE_BYTES:
        raise ConfigError(f"{path}: {st.st_size} bytes, more than a faults file can be "
                          f"(at most {MAX_FAULTS_FILE_BYTES})")
    specs = F.FaultSet.from_yaml(path).specs()
    return [F.make_fault({**sp, "onset_s": sp["onset_s"] + t0}) for sp in specs]
