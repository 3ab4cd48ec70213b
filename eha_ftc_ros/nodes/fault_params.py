"""Pure-Python side of the fault injector's parameter interface (no rclpy).

Parameters ``faults.<sensor>.<field>`` map onto ``core.faults`` specs:

* :data:`FIELDS` - every field parameter a sensor has (besides ``kind``);
* :func:`parse_request` - split one set-parameters request into the new ``injection_enabled``
  value and the touched fields per sensor, rejecting what cannot be a fault request;
* :func:`build_fault` - the Fault of one sensor from the request and the current values
  (``None`` = no fault), validated by ``core.faults.make_fault``;
* :func:`scenario_faults` - the ``faults:`` of a YAML file, onsets shifted to start now.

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


def parse_request(params: Iterable[tuple[str, Any, bool]], enabled: bool) -> tuple[bool, dict]:
    """``params``: (name, value, is_unset) per parameter of one request.

    Returns (injection_enabled after the request, {sensor: {field: value}}).  Raises
    ConfigError for a non-bool ``injection_enabled``, an unset fault field, or a fault change
    while injection is (or becomes) disabled.
    """
    touched: dict[str, dict] = {}
    for name, value, unset in params:
        if name == "injection_enabled":
            if not isinstance(value, bool):
                raise ConfigError("injection_enabled must be a bool")
            enabled = value
        elif name.startswith("faults."):
            parts = name.split(".", 2)
            if len(parts) != 3:
                raise ConfigError(f"{name}: expected faults.<sensor>.<field>")
            _, sensor, field = parts
            if unset:
                raise ConfigError(f"{name}: cannot unset a fault field; set faults.<sensor>.kind to '' "
                                  "to remove the fault")
            touched.setdefault(sensor, {})[field] = value
    if touched and not enabled:
        raise ConfigError(f"{DISABLED}: request rejected")
    return enabled, touched


def build_fault(sensor: str, req: Mapping[str, Any], current: Callable[[str], Any], now_s: float):
    """The Fault on ``sensor`` after a request: fields from ``req``, else ``current(field)``.

    An onset in the past or unset is ``now_s``; ``max_abs`` 0 = no saturation; ``points`` is a
    flat list [t0, v0, t1, v1, ...].  Returns None for kind '' / 'none'.
    """
    def val(f):
        return req[f] if f in req else current(f)
    kind = val("kind")
    if kind is None or (isinstance(kind, str) and kind.strip().lower() in NONE_KINDS):
        return None
    if kind not in KIND_FIELDS:
        raise ConfigError(f"unknown kind {kind!r} (one of {', '.join(F.FAULT_KINDS)})")
    spec = {"kind": kind, "sensor": sensor}
    for f in ("name", "duration_s") + KIND_FIELDS[kind]:
        v = val(f)
        if v is None:
            continue
        if isinstance(v, float) and math.isnan(v):
            raise ConfigError(f"{f} must be finite, got nan")
        if f == "points":
            v = list(v)
            if len(v) % 2 or not v:
                raise ConfigError("points must be a flat list [t0, v0, t1, v1, ...] of even length")
            v = [[v[i], v[i + 1]] for i in range(0, len(v), 2)]
        elif f == "max_abs" and v == 0:
            v = None
        spec[f] = v
    onset = val("onset_s")
    if onset is not None and not (isinstance(onset, (int, float)) and not isinstance(onset, bool)
                                  and math.isfinite(onset)):
        raise ConfigError(f"onset_s must be a finite number, got {onset!r}")
    spec["onset_s"] = max(now_s, float(onset if onset is not None else 0.0))
    return F.make_fault(spec)


def build_request(touched: Mapping[str, Mapping], current: Callable[[str, str], Any], now_s: float) -> dict:
    """{sensor: Fault | None} for every touched sensor; errors are prefixed ``faults.<sensor>: ``."""
    out = {}
    for sensor, req in touched.items():
        try:
            out[sensor] = build_fault(sensor, req, lambda f, s=sensor: current(s, f), now_s)
        except (ConfigError, ValueError, TypeError) as exc:
            raise ConfigError(f"faults.{sensor}: {exc}") from None
    return out


def scenario_faults(path: str, t0: float) -> list:
    """The ``faults:`` of ``path`` with every onset shifted by ``t0`` (start now)."""
    specs = F.FaultSet.from_yaml(path).specs()
    return [F.make_fault({**sp, "onset_s": sp["onset_s"] + t0}) for sp in specs]
