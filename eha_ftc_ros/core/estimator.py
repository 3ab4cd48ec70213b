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

import numba
import numpy as np

from .params import ConfigError
from .plant import rk4_step
from .synthesis import Design


@numba.njit(cache=True)
def _correct_kernel(z, y, G, Cbar, C, xbar, innov, resid):
    """xbar = z + G y; innov = y - Cbar xbar; resid = y - C xbar[:4].  False if y is not finite."""
    nb, p = G.shape
    for i in range(p):
        if not math.isfinite(y[i]):
            return False
    for i in range(nb):
        acc = z[i]
        for j in range(p):
            acc += G[i, j] * y[j]
        xbar[i] = acc
    for i in range(p):
        a = y[i]
        b = y[i]
        for j in range(nb):
            a -= Cbar[i, j] * xbar[j]
        for j in range(4):
            b -= C[i, j] * xbar[j]
        innov[i] = a
        resid[i] = b
    return True


@numba.njit(cache=True)
def _predict_kernel(xbar, u, Sinv, K, innov, kp, d0, T, nsub, z_out):
    """z_out = Sinv [f_d(xbar[:4], u); 0] + K innov (f_d: the plant's RK4 sample map)."""
    nb, p = K.shape
    x = xbar[:4].copy()
    fd = np.empty(4)
    rk4_step(x, u, 0.0, T, nsub, kp, d0, fd)
    for i in range(nb):
        acc = 0.0
        for j in range(4):
            acc += Sinv[i, j] * fd[j]
        for j in range(p):
            acc += K[i, j] * innov[j]
        z_out[i] = acc


class UIO:
    """Unknown input observer on the augmented state [x; f]."""

    def __init__(self, design: Design, K: np.ndarray):
        self.design = design
        aug = design.aug
        self.K = np.ascontiguousarray(K, dtype=float)
        self.G = np.ascontiguousarray(aug.G)
        self.Sinv = np.ascontiguousarray(aug.Sinv)
        self.Cbar = np.ascontiguousarray(aug.Cbar)
        self.C = np.ascontiguousarray(design.est.sensors.C)
        self.n_aug = aug.Cbar.shape[1]
        self.p = aug.Cbar.shape[0]
        self.q = self.n_aug - 4
        self._meas_state = [int(np.argmax(row)) for row in self.C]
        m = design.model
        self._kp, self._d0, self._T, self._nsub = m._p, m._d0, m.T, m.nsub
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
        if y.shape != (self.p,):
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        if self.z is None:
            if not np.all(np.isfinite(y)):
                raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
            # start from the first measurement (assumed fault-free), the operating point elsewhere
            for i, j in enumerate(self._meas_state):
                self.xbar[j] = y[i]
            self.z = self.xbar - self.G @ y
        xbar, innov, resid = np.empty(self.n_aug), np.empty(self.p), np.empty(self.p)
        if not _correct_kernel(self.z, y, self.G, self.Cbar, self.C, xbar, innov, resid):
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        self.xbar, self.innovation, self.residual = xbar, innov, resid
        self._corrected = True
        return xbar[:4], xbar[4:], resid

    def predict(self, u: float) -> None:
        """Propagate with the pump command u_k applied over [t_k, t_k+1)."""
        if not self._corrected:
            raise RuntimeError("predict() called before correct() for this sample")
        if not math.isfinite(u):
            raise ValueError(f"pump command must be finite, got {u!r}")
        z = np.empty(self.n_aug)
        _predict_kernel(self.xbar, float(u), self.Sinv, self.K, self.innovation, self._kp, self._d0, self._T,
                        self._nsub, z)
        self.z = z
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


@numba.njit(cache=True)
def _gate_kernel(r, level, alpha, lo, hi, a_att, a_rel):
    """Fast-attack / slow-release filter of |r| (in place on ``level``), then the alpha ramp."""
    for i in range(level.shape[0]):
        a = abs(r[i])
        rate = a_att if a > level[i] else a_rel
        level[i] = level[i] + rate * (a - level[i])
        v = (level[i] - lo[i]) / (hi[i] - lo[i])
        alpha[i] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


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
        self.k += 1
        if self.k <= self.arm_samples:
            return self.alpha
        level, alpha = self.level.copy(), np.empty_like(self.level)
        _gate_kernel(np.asarray(r_faulty, dtype=float), level, alpha, self.lo, self.hi, self.a_att, self.a_rel)
        self.level, self.alpha = level, alpha
        return alpha

    @property
    def detected(self) -> np.ndarray:
        return self.level > self.lo
