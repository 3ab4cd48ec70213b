"""Plant parameters: a validated dataclass loaded from a ROS 2 parameter YAML file.

The same file (config/eha_params.yaml) is read by the pure-Python core and passed to the
nodes with ``--ros-args --params-file``.  Field names carry their unit (REP 103, SI).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration file or value is malformed, inconsistent or out of range."""


def _f(lo: float, hi: float, doc: str, default: float):
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the EHA (paper Eqs. 1-6).  SI units; x = 0 is mid-stroke."""

    substeps: int = field(default=10, metadata={"range": (1, 1000), "doc": "RK4 substeps per sample"})
    piston_diameter_m: float = _f(1e-3, 1.0, "piston bore", 0.032)
    rod_diameter_m: float = _f(1e-4, 1.0, "rod diameter (smaller than the bore)", 0.016)
    half_stroke_m: float = _f(1e-3, 2.0, "half stroke: x in [-half_stroke, +half_stroke]", 0.030)
    dead_volume_m3: float = _f(1e-9, 1e-2, "dead volume per chamber", 5e-6)
    mass_kg: float = _f(1e-3, 1e5, "equivalent moving mass m_p", 40.0)
    viscous_damping_n_s_per_m: float = _f(0.0, 1e7, "viscous friction B_v", 300.0)
    coulomb_friction_n: float = _f(0.0, 1e5, "Coulomb friction force F_frc amplitude", 2.0)
    friction_velocity_m_s: float = _f(1e-6, 1.0, "tanh smoothing velocity of Coulomb friction", 1e-3)
    spring_stiffness_n_per_m: float = _f(0.0, 1e9, "load spring K_sp (Eq. 2)", 5000.0)
    payload_force_n: float = _f(-1e6, 1e6, "constant payload force opposing extension", 500.0)
    bulk_modulus_pa: float = _f(1e6, 1e11, "effective bulk modulus beta_e", 1e9)
    pump_displacement_m3_per_rad: float = _f(1e-12, 1e-3, "pump displacement mu_p (Eq. 5)", 1.2732395e-7)
    pump_speed_limit_rad_s: float = _f(1e-3, 1e5, "servo pump speed limit", 300.0)
    accumulator_pressure_pa: float = _f(0.0, 1e8, "low-pressure accumulator", 3e5)
    check_valve_conductance_m3_per_s_pa: float = _f(0.0, 1e-6, "pilot-operated check valve, fully open", 1.5e-10)
    check_valve_crack_span_pa: float = _f(1.0, 1e7, "pressure span over which the check opens", 2e4)
    pilot_open_pressure_pa: float = _f(0.0, 1e8, "pilot pressure where the check valve starts to open", 4e5)
    pilot_open_span_pa: float = _f(1.0, 1e8, "pilot pressure span to full opening", 1e5)
    relief_pressure_pa: float = _f(1e5, 1e9, "relief valve cracking pressure", 1e7)
    relief_conductance_m3_per_s_pa: float = _f(0.0, 1e-6, "relief valve conductance above cracking", 1e-10)
    leakage_coefficient_m3_per_s_pa: float = _f(0.0, 1e-6, "internal leakage head -> rod, Q_i = C (P_h - P_r)", 1e-13)
    disturbance_bias_n: float = _f(-1e6, 1e6, "unknown disturbance zeta: constant part", 0.0)
    disturbance_amplitude_n: float = _f(0.0, 1e6, "unknown disturbance zeta: sine amplitude", 0.2)
    disturbance_frequency_hz: float = _f(0.0, 1e4, "unknown disturbance zeta: sine frequency", 0.7)
    end_stop_stiffness_n_per_m: float = _f(0.0, 1e12, "end-stop contact stiffness beyond +-half_stroke", 1e8)
    end_stop_damping_n_s_per_m: float = _f(0.0, 1e9, "end-stop contact damping (only while in contact)", 5e4)
    cavitation_pressure_pa: float = _f(0.0, 1e6, "chamber pressure floor (oil vapour / gas release)", 2e3)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "substeps":
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                    raise ConfigError(f"plant.substeps must be an integer, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ConfigError(f"plant.{f.name} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ConfigError(f"plant.{f.name} must be finite, got {v!r}")
            lo, hi = f.metadata["range"]
            if not lo <= float(v) <= hi:
                raise ConfigError(f"plant.{f.name} = {v!r} is outside its range [{lo}, {hi}]")
        if self.rod_diameter_m >= self.piston_diameter_m:
            raise ConfigError("plant.rod_diameter_m must be smaller than plant.piston_diameter_m")
        if self.cavitation_pressure_pa >= self.accumulator_pressure_pa:
            raise ConfigError(f"plant.cavitation_pressure_pa = {self.cavitation_pressure_pa!r} must be below "
                              f"plant.accumulator_pressure_pa = {self.accumulator_pressure_pa!r}")

    # --- derived quantities --------------------------------------------------------------
    @property
    def area_head_m2(self) -> float:
        return math.pi * self.piston_diameter_m ** 2 / 4.0

    @property
    def area_rod_m2(self) -> float:
        """Annulus area on the rod side."""
        return math.pi * (self.piston_diameter_m ** 2 - self.rod_diameter_m ** 2) / 4.0

    @property
    def volume_head_mid_m3(self) -> float:
        """V_ch of Eq. (3): head chamber volume at x = 0."""
        return self.dead_volume_m3 + self.area_head_m2 * self.half_stroke_m

    @property
    def volume_rod_mid_m3(self) -> float:
        """V_cr of Eq. (4): rod chamber volume at x = 0."""
        return self.dead_volume_m3 + self.area_rod_m2 * self.half_stroke_m

    def replace(self, **changes: Any) -> "PlantParams":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "PlantParams":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ConfigError(f"unknown plant parameter(s): {', '.join(unknown)}")
        return cls(**dict(d))


# Order of the numeric parameter vector handed to the compiled kernels (see plant.py).
#: |pump command| beyond this (rad/s) is no command: faster than the fastest pump PlantParams allows
#: (the top of pump_speed_limit_rad_s's range).  Below it a command beyond the plant's own limit is
#: saturated by the plant, as a servo drive does (the controller's model may differ from the plant's).
PUMP_COMMAND_LIMIT_RAD_S = PlantParams.__dataclass_fields__["pump_speed_limit_rad_s"].metadata["range"][1]


KERNEL_FIELDS = (
    "area_head_m2", "area_rod_m2", "volume_head_mid_m3", "volume_rod_mid_m3", "mass_kg",
    "viscous_damping_n_s_per_m", "coulomb_friction_n", "friction_velocity_m_s",
    "spring_stiffness_n_per_m", "payload_force_n", "bulk_modulus_pa",
    "pump_displacement_m3_per_rad", "pump_speed_limit_rad_s", "accumulator_pressure_pa",
    "check_valve_conductance_m3_per_s_pa", "check_valve_crack_span_pa", "pilot_open_pressure_pa",
    "pilot_open_span_pa", "relief_pressure_pa", "relief_conductance_m3_per_s_pa",
    "leakage_coefficient_m3_per_s_pa", "dead_volume_m3", "half_stroke_m", "end_stop_stiffness_n_per_m",
    "end_stop_damping_n_s_per_m", "cavitation_pressure_pa",
)


def kernel_vector(p: PlantParams) -> np.ndarray:
    """Parameters as a float64 vector in KERNEL_FIELDS order."""
    return np.array([float(getattr(p, n)) for n in KERNEL_FIELDS], dtype=np.float64)


def yaml_float_hint(v: Any) -> str:
    """For a string that reads as a number but that YAML 1.1 (PyYAML) loaded as a string, the
    hint " (YAML 1.1 reads 1.0e308 as a string: a float needs a signed exponent, write 1.0e+308)";
    else ""."""
    if not isinstance(v, str):
        return ""
    text = v.strip()
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        return " (YAML writes NaN as .nan and infinity as .inf)"
    try:
        float(text)
    except ValueError:
        return ""
    mant, e, exp = text.lower().partition("e")
    needs, fixed = [], mant
    if "." not in mant:
        needs.append("a decimal point")
        fixed = mant + ".0"
    if e:
        if exp[:1] not in ("+", "-"):
            needs.append("a signed exponent")
            exp = "+" + exp
        fixed += "e" + exp
    if not needs:
        return ""
    return f" (YAML 1.1 reads {text} as a string: a float needs {' and '.join(needs)}, write {fixed})"


def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML parse error: "line L, column C: problem" (1-based, where PyYAML knows it)."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    what = getattr(exc, "problem", None) or " ".join(str(exc).split()) or type(exc).__name__
    ctx = getattr(exc, "context", None)
    if ctx:
        what = f"{ctx}: {what}"
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return where + what


class UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key given twice in one mapping: PyYAML keeps the last one
    without a word (a scenario with two ``faults:`` ran only the second list)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            first = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # "<<: *base" may be overridden: allowed
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    seen = key in first
                except TypeError:  # unhashable: the base class says so
                    continue
                if seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {key!r} given twice in one mapping (first on line {first[key] + 1})",
                        key_node.start_mark)
                first[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def load_yaml(path: str | Path, label: str | None = None):
    """The parsed YAML document of ``path``; one-line ConfigError "<label>: file not found" /
    "is a directory, not a file" / "not valid YAML: line L, column C: ..." (also for a key given
    twice in one mapping) otherwise (``label`` defaults to the path)."""
    path = Path(path)
    label = str(path) if label is None else label
    try:
        return yaml.load(path.read_text(), Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except FileNotFoundError:
        raise ConfigError(f"{label}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{label}: is a directory, not a file") from None
    except OSError as exc:
        raise ConfigError(f"{label}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{label}: not a text (UTF-8) file") from None
    except RecursionError:  # '[[[[...' 20000 deep in 40 kB: it escaped every caller's except clause
        raise ConfigError(f"{label}: not valid YAML: nested too deeply") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{label}: not valid YAML: {yaml_problem(exc)}") from None


def read_ros_params(path: str | Path, node: str = "/**") -> dict:
    """Return the ``ros__parameters`` mapping for ``node`` of a ROS 2 parameter file.

    Falls back to the ``/**`` wildcard section.  Raises ConfigError with the file name on
    any structural problem.
    """
    path = Path(path)
    doc = load_yaml(path)
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a ROS 2 parameter file (mapping of node names)")
    for key in (node, node.lstrip("/"), "/**"):
        sec = doc.get(key)
        if sec is not None:
            if not isinstance(sec, dict) or not isinstance(sec.get("ros__parameters"), dict):
                raise ConfigError(f"{path}: section {key!r} has no 'ros__parameters' mapping")
            return sec["ros__parameters"]
    raise ConfigError(f"{path}: no section for node {node!r} and no '/**' section")


@dataclass(frozen=True)
class PlantConfig:
    """Plant parameters plus the sample period shared by every node."""

    plant: PlantParams
    sample_period_s: float

    def __post_init__(self) -> None:
        T = self.sample_period_s
        if isinstance(T, bool) or not isinstance(T, (int, float)) or not math.isfinite(T) or not 1e-5 <= T <= 1.0:
            raise ConfigError(f"sample_period_s must be a finite number in [1e-5, 1] s, got {T!r}")

    def to_dict(self) -> dict:
        return {"sample_period_s": float(self.sample_period_s), "plant": self.plant.to_dict()}


def load_plant_config(path: str | Path) -> PlantConfig:
    """Load config/eha_params.yaml (or any file of that form)."""
    sec = read_ros_params(path)
    if "plant" not in sec or not isinstance(sec["plant"], dict):
        raise ConfigError(f"{path}: missing 'plant' parameter group")
    try:
        plant = PlantParams.from_dict(sec["plant"])
        return PlantConfig(plant=plant, sample_period_s=sec.get("sample_period_s", 0.001))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except TypeError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def config_hash(*parts: Mapping[str, Any]) -> str:
    """SHA-256 of canonical JSON of the given mappings (floats via repr: exact)."""
    blob = json.dumps(list(parts), sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(blob.encode()).hexdigest()
