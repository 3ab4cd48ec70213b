"""Healthy sensor model: truth + measurement noise, then quantisation (pure Python, no ROS).

Configuration per sensor (SENSOR_NAMES), e.g. from a scenario YAML::

    sensors:
      position: {noise: none}
      rod_pressure: {noise: uniform, amplitude: 500.0, seed: 1, quantization: 0.0}

``noise``: "none" | "uniform" (amplitude = half-width) | "gaussian" (amplitude = std);
``amplitude`` in sensor units (m or Pa), >= 0 and at most 2 full scales (as a fault's size);
``quantization``: step (sensor units, 0 = off, else within [1e-12, 1] full scale), the reading is
rounded to the nearest multiple (exact halves round up, towards +inf); ``seed``: int >= 0,
default = the sensor's index in SENSOR_NAMES (0, 1, 2) so that sensors are not correlated.
Missing sensors are ideal.  Noise is pre-generated in blocks with numpy.random.default_rng(seed).

Measurement ranges: SENSOR_RANGES (defined in core.faults, re-exported here; docs/model.md) is the
one table of each transducer's range.  Faulted readings are clipped to it (FaultSet.apply_array);
a consumer rejects a reading outside it with ``in_range(name, value)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .faults import SENSOR_NAMES, SENSOR_RANGES, clip_reading, fault_size_limit, full_scale, in_range  # noqa: F401
from .params import ConfigError

#: the finest quantisation step, as a fraction of the sensor's full scale (a 40-bit converter):
#: a finer one is no quantisation, and a reading divided by a subnormal step overflows
MIN_QUANTIZATION_FRACTION = 1e-12

NOISE_DISTRIBUTIONS = ("none", "uniform", "gaussian")
_BLOCK = 4096  # noise samples drawn per numpy call
_KEYS = ("noise", "amplitude", "quantization", "seed")


def _num(where: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{where}: {key} must be a number, got {type(v).__name__} {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: {key} must be finite, got {x!r}")
    if x < 0.0:
        raise ConfigError(f"{where}: {key} must be >= 0, got {x!r}")
    return x


@dataclass(frozen=True)
class SensorNoise:
    """Noise and quantisation of one sensor (sensor units: m or Pa)."""

    distribution: str = "none"
    amplitude: float = 0.0
    quantization: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        where = "sensor noise"
        if self.distribution not in NOISE_DISTRIBUTIONS:
            raise ConfigError(f"{where}: noise must be one of {', '.join(NOISE_DISTRIBUTIONS)}, "
                              f"got {self.distribution!r}")
        object.__setattr__(self, "amplitude", _num(where, "amplitude", self.amplitude))
        object.__setattr__(self, "quantization", _num(where, "quantization", self.quantization))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"{where}: seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def is_ideal(self) -> bool:
        """True when the sensor adds neither noise nor quantisation."""
        return (self.distribution == "none" or self.amplitude == 0.0) and self.quantization == 0.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, *, sensor: str = "sensor", default_seed: int = 0) -> "SensorNoise":
        """From {"noise": ..., "amplitude": ..., "quantization": ..., "seed": ...} (all optional)."""
        if d is None:
            return cls(seed=default_seed)
        if not isinstance(d, Mapping):
            raise ConfigError(f"sensor '{sensor}': expected a mapping, got {type(d).__name__} {d!r}")
        unknown = [k for k in d if k not in _KEYS]
        if unknown:
            raise ConfigError(f"sensor '{sensor}': unknown field(s) {', '.join(map(repr, unknown))} "
                              f"(allowed: {', '.join(_KEYS)})")
        try:
            return cls(distribution=d.get("noise", "none"), amplitude=d.get("amplitude", 0.0),
                       quantization=d.get("quantization", 0.0), seed=d.get("seed", default_seed)).check_range(sensor)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("sensor noise", f"sensor '{sensor}'", 1)) from None

    def check_range(self, sensor: str) -> "SensorNoise":
        """The noise amplitude is at most fault_size_limit(sensor) (the largest fault, 2 full scales)
        and the quantisation step 0 or within [MIN_QUANTIZATION_FRACTION, 1] full scale; returns self."""
        fs, unit = full_scale(sensor), "m" if sensor == "position" else "Pa"
        top = fault_size_limit(sensor)
        if self.distribution != "none" and self.amplitude > top:  # noise none: the amplitude is not used
            raise ConfigError(f"sensor '{sensor}': amplitude {self.amplitude:g} {unit} is above {top:g} {unit} "
                              f"(2 x its full scale of {fs:g} {unit})")
        q, q_min = self.quantization, MIN_QUANTIZATION_FRACTION * fs
        if q != 0.0 and not q_min <= q <= fs:
            raise ConfigError(f"sensor '{sensor}': quantization {q:g} {unit} is outside [{q_min:g}, {fs:g}] {unit} "
                              f"(0 = none; at most its full scale)")
        return self

    def to_dict(self) -> dict:
        return {"noise": self.distribution, "amplitude": self.amplitude,
                "quantization": self.quantization, "seed": self.seed}


class _Channel:
    """Stateful noise source for one sensor."""

    __slots__ = ("cfg", "rng", "buf", "i", "noisy", "q")

    def __init__(self, cfg: SensorNoise) -> None:
        self.cfg = cfg
        self.noisy = cfg.distribution != "none" and cfg.amplitude > 0.0
        self.q = cfg.quantization
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.cfg.seed)
        self.buf: list[float] = []
        self.i = 0

    def _refill(self) -> None:
        a = self.cfg.amplitude
        if self.cfg.distribution == "uniform":
            self.buf = self.rng.uniform(-a, a, _BLOCK).tolist()
        else:
            self.buf = self.rng.normal(0.0, a, _BLOCK).tolist()
        self.i = 0

    def __call__(self, truth: float) -> float:
        v = float(truth)
        if self.noisy:
            if self.i >= len(self.buf):
                self._refill()
            v += self.buf[self.i]
            self.i += 1
        q = self.q
        if q > 0.0:
            v = math.floor(v / q + 0.5) * q
        return v


class SensorSuite:
    """The three sensors (SENSOR_NAMES order).  measure() must be called once per sample."""

    def __init__(self, position: SensorNoise | None = None, head_pressure: SensorNoise | None = None,
                 rod_pressure: SensorNoise | None = None) -> None:
        cfgs = (position, head_pressure, rod_pressure)
        self.config: dict[str, SensorNoise] = {
            n: (c if c is not None else SensorNoise(seed=i)).check_range(n)
            for i, (n, c) in enumerate(zip(SENSOR_NAMES, cfgs))}
        self._ch = tuple(_Channel(self.config[n]) for n in SENSOR_NAMES)

    @classmethod
    def from_dict(cls, d: Mapping[str, Mapping[str, Any]] | None) -> "SensorSuite":
        """From {sensor name: {noise, amplitude, quantization, seed}}; missing sensors are ideal.

        ``None`` or {} gives three ideal sensors.  Default seed of a sensor = its SENSOR_NAMES index.
        """
        if d is None:
            d = {}
        if not isinstance(d, Mapping):
            raise ConfigError(f"sensors: expected a mapping of sensor names, got {type(d).__name__} {d!r}")
        unknown = [k for k in d if k not in SENSOR_NAMES]
        if unknown:
            raise ConfigError(f"sensors: unknown sensor(s) {', '.join(map(repr, unknown))} "
                              f"(one of {', '.join(SENSOR_NAMES)})")
        cfgs = {n: SensorNoise.from_dict(d.get(n), sensor=n, default_seed=i) for i, n in enumerate(SENSOR_NAMES)}
        return cls(**cfgs)

    def to_dict(self) -> dict:
        return {n: c.to_dict() for n, c in self.config.items()}

    @property
    def is_ideal(self) -> bool:
        return all(c.is_ideal for c in self.config.values())

    def reset(self) -> None:
        """Restart every noise sequence from its seed."""
        for c in self._ch:
            c.reset()

    def measure(self, position_m: float, head_pressure_pa: float, rod_pressure_pa: float) -> tuple[float, float, float]:
        """Healthy readings (truth + noise, quantised, saturated to SENSOR_RANGES as a real transducer
        saturates) as (m, Pa, Pa) floats, SENSOR_NAMES order."""
        c0, c1, c2 = self._ch
        return (clip_reading("position", c0(position_m)), clip_reading("head_pressure", c1(head_pressure_pa)),
                clip_reading("rod_pressure", c2(rod_pressure_pa)))
