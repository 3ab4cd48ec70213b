"""UIO runtime (paper Eq. 14 in the augmented form of discrete.AugmentedSystem) and the
residual gate that sets the fault compensation coefficient alpha.

One sample is two calls, so that a ROS node can run them on two topics:

    correct(y_k)  -> xhat_k, fhat_k, r_k       xbar_k = z_k + G y_k,  r_k = y_k - C xhat_k  (Eq. 40)
    predict(u_k)                               z_{k+1} = S^-1 [f_d(xhat_k, u_k); 0] + K (y_k - Cbar xbar_k)

f_d is the exact nonlinear sample map of the estimator's own plant model (discrete.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import ConfigError
from .plant import rk4_step
from .synthesis import Design


class UIO:
    """Unknown input observer on the augmented state [x; f]."""

    def __init__(self, design: Design, K: np.ndarray):
        self.design = design
        aug = design.aug
        self.K = np.asarray(K, dtype=float)
        self.G = aug.G
        self.Sinv = aug.Sinv
        self.Cbar = aug.Cbar
        self.C = design.est.sensors.C
        self.n_aug = aug.Cbar.shape[1]
        self.p = aug.Cbar.shape[0]
        self.q = self.n_aug - 4
        self._meas_state = [int(np.argmax(row)) for row in self.C]
        m = design.model
        self._kp, self._d0, self._T, self._nsub = m._p, m._d0, m.T, m.nsub
        self._fd = np.empty(4)
        self._ext = np.zeros(self.n_aug)
        self.reset()

    def reset(self) -> None:
        self.z = None
        self.xbar = np.concatenate([self.design.x0, np.zeros(self.q)])
        self.innovation = np.zeros(self.p)
        self.residual = np.zeros(self.p)
        self._corrected = False

    def correct(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take the measurement y_k (order of measured_outputs); return (xhat, fhat, r)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self.p,) or not np.all(np.isfinite(y)):
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        if self.z is None:
            # start from the first measurement (assumed fault-free), the operating point elsewhere
            for i, j in enumerate(self._meas_state):
                self.xbar[j] = y[i]
            self.z = self.xbar - self.G @ y
        self.xbar = self.z + self.G @ y
        self.innovation = y - self.Cbar @ self.xbar
        self.residual = y - self.C @ self.xbar[:4]
        self._y = y
        self._corrected = True
        return self.xbar[:4], self.xbar[4:], self.residual

    def predict(self, u: float) -> None:
        """Propagate with the pump command u_k applied over [t_k, t_k+1)."""
        if not self._corrected:
            raise RuntimeError("predict() called before correct() for this sample")
        if not math.isfinite(u):
            raise ValueError(f"pump command must be finite, got {u!r}")
        rk4_step(self.xbar[:4].copy(), float(u), 0.0, self._T, self._nsub, self._kp, self._d0, self._fd)
        self._ext[:4] = self._fd
        self.z = self.Sinv @ self._ext + self.K @ self.innovation
        self._corrected = False


@dataclass
class ResidualGateParams:
    """alpha = clip((m - low) / (high - low), 0, 1), m = first-order filtered |r| of the channel.

    ``low``/``high`` come from fault-free runs (synthesize_gains calibrates them: low =
    margin x the largest filtered |r| seen fault-free, high = 2 low).
    """

    threshold_low: list
    threshold_high: list
    filter_time_constant_s: float = 0.005
    release_time_constant_s: float = 0.2
    arm_after_s: float = 0.5           # alpha stays 0 while the observer converges from its initial state

    def __post_init__(self) -> None:
        lo, hi = list(self.threshold_low), list(self.threshold_high)
        if len(lo) != len(hi) or not lo:
            raise ConfigError("residual_gate: threshold_low and threshold_high need one value per faulty sensor")
        for a, b in zip(lo, hi):
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise ConfigError(f"residual_gate: need 0 <= threshold_low < threshold_high, got {a}, {b}")
        for name in ("filter_time_constant_s", "release_time_constant_s", "arm_after_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"residual_gate.{name} must be a finite number >= 0, got {v!r}")
        if self.filter_time_constant_s <= 0 or self.release_time_constant_s <= 0:
            raise ConfigError("residual_gate: filter and release time constants must be > 0")

    def to_dict(self) -> dict:
        return {"threshold_low": [float(v) for v in self.threshold_low],
                "threshold_high": [float(v) for v in self.threshold_high],
                "filter_time_constant_s": float(self.filter_time_constant_s),
                "release_time_constant_s": float(self.release_time_constant_s),
                "arm_after_s": float(self.arm_after_s)}


class ResidualGate:
    """Fault residual coefficient alpha per faulty channel, from the residual r_k (Eq. 40)."""

    def __init__(self, params: ResidualGateParams, sample_period_s: float):
        self.params = params
        self.a_att = sample_period_s / (params.filter_time_constant_s + sample_period_s)
        self.a_rel = sample_period_s / (params.release_time_constant_s + sample_period_s)
        self.arm_samples = int(round(params.arm_after_s / sample_period_s))
        self.lo = np.asarray(params.threshold_low, dtype=float)
        self.hi = np.asarray(params.threshold_high, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.level = np.zeros_like(self.lo)
        self.alpha = np.zeros_like(self.lo)
        self.k = 0

    def step(self, r_faulty: np.ndarray) -> np.ndarray:
        """Update with the residual of each faulty channel; return alpha (0 = no compensation)."""
        a = np.abs(np.asarray(r_faulty, dtype=float))
        self.k += 1
        if self.k <= self.arm_samples:
            return self.alpha
        rate = np.where(a > self.level, self.a_att, self.a_rel)  # fast attack, slow release
        self.level = self.level + rate * (a - self.level)
        self.alpha = np.clip((self.level - self.lo) / (self.hi - self.lo), 0.0, 1.0)
        return self.alpha

    @property
    def detected(self) -> np.ndarray:
        return self.level > self.lo
