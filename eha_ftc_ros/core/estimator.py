"""Fault estimator runtime: the observer (paper Eq. 14, filter form), the residual gate that sets
the compensation coefficient alpha, the healthy baseline and the divergence monitor.

One sample is two calls, so that a ROS node can run them on two topics:

    correct(y_k)  -> xhat_k, fhat_k, r_k    innov = y_k - Cbar xbar^-_k,  xbar_k = Pi(xbar^-_k + K innov),
                                            r_k = y_k - C xhat_k  (Eq. 40)
    predict(u_k)                            xbar^-_{k+1} = Pi([f_d(xhat_k, u_k); fhat_k])

f_d is the exact nonlinear sample map of the estimator's own plant model (discrete.py), the fault
a random walk, K the robust H2 gain of synthesis.py, Pi the projection onto the physical box
(the stroke, with inelastic end stops; twice the pump-limited speed; 0..1.5 x relief pressure;
the fault within the sensor's full scale).  In the paper's notation x_hat = z - G y with G = -K, H = I + G Cbar, z = H xbar^-.
The first two measurements and the first command initialise the state consistently (velocity
from the head-chamber flow balance, position from the force balance), so a run that starts in
fast motion does not start with a 40 mm/s velocity error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .faults import SENSOR_NAMES, full_scale
from .params import ConfigError
from .plant import rk4_step
from .synthesis import Design

#: position margin beyond the half stroke (m: 0 = the estimate stops at the end stop) and pressure
#: ceiling factor (x relief) of the projection
POSITION_MARGIN_M = 0.0
PRESSURE_CEILING_FACTOR = 1.5
#: fault estimates are clipped to +- the transducer's full scale (sensor units, core.faults.SENSOR_RANGES)
FAULT_LIMIT = {s: full_scale(s) for s in SENSOR_NAMES}


@numba.njit(cache=True)
def _correct_kernel(prior, y, K, Cbar, C, lo, hi, update, xbar, innov, resid):
    """innov = y - Cbar prior; xbar = clip(prior + update K innov, lo, hi); resid = y - C xbar[:4].
    Returns the number of clipped entries, or -1 if y is not finite."""
    nb, p = K.shape
    for i in range(p):
        if not math.isfinite(y[i]):
            return -1
    for i in range(p):
        a = y[i]
        for j in range(nb):
            a -= Cbar[i, j] * prior[j]
        innov[i] = a if update else 0.0
    clipped = 0
    for i in range(nb):
        acc = prior[i]
        for j in range(p):
            acc += K[i, j] * innov[j]
        if not (acc >= lo[i]):
            acc = lo[i]
            clipped += 1
        elif acc > hi[i]:
            acc = hi[i]
            clipped += 1
        xbar[i] = acc
    for i in range(p):
        b = y[i]
        for j in range(4):
            b -= C[i, j] * xbar[j]
        resid[i] = b
    return clipped


@numba.njit(cache=True)
def _predict_kernel(xbar, u, kp, d0, T, nsub, lo, hi, prior_out):
    """prior_out = clip([f_d(xbar[:4], u); xbar[4:]], lo, hi); returns the number of clipped entries."""
    nb = xbar.shape[0]
    x = xbar[:4].copy()
    fd = np.empty(4)
    rk4_step(x, u, 0.0, T, nsub, kp, d0, fd)
    clipped = 0
    for i in range(nb):
        v = fd[i] if i < 4 else xbar[i]
        if not (v >= lo[i]):          # also catches nan
            v = lo[i]
            clipped += 1
        elif v > hi[i]:
            v = hi[i]
            clipped += 1
        prior_out[i] = v
    # the end stops are inelastic for the estimate: at a stop, no velocity into it (the model's stiff
    # contact is outside the certified region; the true piston barely compresses it)
    if prior_out[0] >= hi[0] and prior_out[1] > 0.0:
        prior_out[1] = 0.0
    elif prior_out[0] <= lo[0] and prior_out[1] < 0.0:
        prior_out[1] = 0.0
    return clipped


class UIO:
    """The observer on the augmented state [x; f] (module docstring)."""

    def __init__(self, design: Design, K: np.ndarray):
        self.design = design
        aug = design.aug
        self.K = np.ascontiguousarray(K, dtype=float)
        self.Cbar = np.ascontiguousarray(aug.Cbar)
        self.C = np.ascontiguousarray(design.est.sensors.C)
        self.n_aug = aug.Cbar.shape[1]
        self.p = aug.Cbar.shape[0]
        self.q = self.n_aug - 4
        self._meas_state = [int(np.argmax(row)) for row in self.C]
        m = design.model
        self._kp, self._d0, self._T, self._nsub = m._p, m._d0, m.T, m.nsub
        pp = m.params
        vmax = 2.0 * pp.pump_displacement_m3_per_rad * pp.pump_speed_limit_rad_s / pp.area_rod_m2
        pmax = PRESSURE_CEILING_FACTOR * pp.relief_pressure_pa
        flim = [FAULT_LIMIT[s] for s in design.est.faulty_sensors]
        xmax = pp.half_stroke_m + POSITION_MARGIN_M
        self.lo = np.array([-xmax, -vmax, 0.0, 0.0] + [-f for f in flim])
        self.hi = np.array([xmax, vmax, pmax, pmax] + flim)
        self.reset()

    def reset(self) -> None:
        """Forget the state: the next correct() initialises from its measurement."""
        self.prior = None
        self.xbar = np.concatenate([self.design.x0, np.zeros(self.q)])
        self.innovation = np.zeros(self.p)
        self.residual = np.zeros(self.p)
        self.clipped = 0
        self._corrected = False
        self._init = 0          # 0: no sample yet, 1: first sample taken, 2: initialised
        self._y0 = self._u0 = None

    def _state_from(self, y, v: float) -> np.ndarray:
        """A state consistent with the measurement y and velocity v: measured states from y, the
        position (if not measured) from the quasi-static force balance of the model."""
        x = self.design.x0.copy()
        x[1] = v
        for i, j in enumerate(self._meas_state):
            x[j] = y[i]
        if 0 not in self._meas_state:
            pp = self.design.model.params
            f = pp.area_head_m2 * x[2] - pp.area_rod_m2 * x[3]
            f -= pp.payload_force_n + pp.viscous_damping_n_s_per_m * v + pp.coulomb_friction_n * math.tanh(
                v / pp.friction_velocity_m_s)
            if pp.spring_stiffness_n_per_m > 0:
                x[0] = min(max(f / pp.spring_stiffness_n_per_m, self.lo[0]), self.hi[0])
        return x

    def _initial_state(self, y1) -> np.ndarray:
        """x_0 from (y_0, u_0, y_1): the velocity that makes the model's head pressure at sample 1
        match y_1 (secant on the sample map), the rest from _state_from."""
        m = self.design.model
        jh = 2 if 2 in self._meas_state else None
        if jh is None:
            return self._state_from(self._y0, 0.0)
        ih = self._meas_state.index(jh)

        def miss(v):
            return m.step(self._state_from(self._y0, v), self._u0)[2] - y1[ih]
        v0, v1 = 0.0, 0.01
        f0, f1 = miss(v0), miss(v1)
        for _ in range(8):
            if f1 == f0 or not math.isfinite(f1):
                break
            v0, v1, f0 = v1, v1 - f1 * (v1 - v0) / (f1 - f0), f1
            v1 = min(max(v1, self.lo[1]), self.hi[1])
            f1 = miss(v1)
            if abs(f1) < 1.0:
                break
        return self._state_from(self._y0, v1 if math.isfinite(f1) else 0.0)

    def correct(self, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take the measurement y_k (order of measured_outputs); return (xhat, fhat, r)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self.p,):
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        if self._init < 2 and not np.all(np.isfinite(y)):
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        if self._init == 0:
            # first sample (assumed fault-free): a provisional state at rest, refined at sample 1
            self.prior = np.concatenate([self._state_from(y, 0.0), np.zeros(self.q)])
            self._y0 = y.copy()
        elif self._init == 1 and self._u0 is not None:
            x0 = self._initial_state(y)
            self.prior = np.empty(self.n_aug)
            _predict_kernel(np.concatenate([x0, np.zeros(self.q)]), self._u0, self._kp, self._d0, self._T,
                            self._nsub, self.lo, self.hi, self.prior)
        xbar, innov, resid = np.empty(self.n_aug), np.empty(self.p), np.empty(self.p)
        # sample 0 takes the measurement as it is (no correction yet); the posterior stays physical
        # too (an absurd reading cannot push it out of the box)
        c = _correct_kernel(self.prior, y, self.K, self.Cbar, self.C, self.lo, self.hi, self._init > 0,
                            xbar, innov, resid)
        if c < 0:
            raise ValueError(f"measurement must be {self.p} finite values, got {y!r}")
        self.clipped += c
        self._init = min(self._init + 1, 2)
        self.xbar, self.innovation, self.residual = xbar, innov, resid
        self._corrected = True
        return xbar[:4], xbar[4:], resid

    def predict(self, u: float) -> None:
        """Propagate with the pump command u_k applied over [t_k, t_k+1)."""
        if not self._corrected:
            raise RuntimeError("predict() called before correct() for this sample")
        if not math.isfinite(u):
            raise ValueError(f"pump command must be finite, got {u!r}")
        if self._init == 1:
            self._u0 = float(u)
        prior = np.empty(self.n_aug)
        self.clipped += _predict_kernel(self.xbar, float(u), self._kp, self._d0, self._T, self._nsub,
                                        self.lo, self.hi, prior)
        self.prior = prior
        self._corrected = False


@dataclass
class ResidualGateParams:
    """alpha = clip((m - low) / (high - low), 0, 1), m = fast-attack / slow-release filtered |fhat - b|
    of the channel, b = the healthy baseline (mean fault estimate over the ``baseline_window_s``
    before arming: the offset that model error makes look like a fault).

    The thresholds adapt to the measured noise (constant false-alarm rate): at arming, low grows by
    ``noise_multiplier`` x ``fault_noise_gain`` x the innovation std of the channel measured over the
    same window, high by that times high/low.  ``threshold_low``/``threshold_high`` are then the noise-free floors (model
    uncertainty); both parts come from the Monte Carlo calibration.

    ``low``/``high`` come from a Monte Carlo of fault-free runs over the declared noise and model
    uncertainty (core/calibration.py, run by synthesize_gains).
    """

    threshold_low: list
    threshold_high: list
    filter_time_constant_s: float = 0.005
    release_time_constant_s: float = 0.2
    arm_after_s: float = 0.5           # alpha stays 0 while the observer converges from its initial state
    baseline_window_s: float = 0.3     # the healthy baseline is the mean fault estimate over this window before arming
    noise_multiplier: float = 0.0      # thresholds += this x the fault estimate's noise std (measured in the window)
    fault_noise_gain: float = 0.0      # fault-estimate noise std per unit innovation std (certificate)

    def __post_init__(self) -> None:
        lo, hi = list(self.threshold_low), list(self.threshold_high)
        if len(lo) != len(hi) or not lo:
            raise ConfigError("residual_gate: threshold_low and threshold_high need one value per faulty sensor")
        for a, b in zip(lo, hi):
            if not (isinstance(a, (int, float)) and isinstance(b, (int, float)) and math.isfinite(a)
                    and math.isfinite(b) and 0 <= a < b):
                raise ConfigError(f"residual_gate: need 0 <= threshold_low < threshold_high, got {a}, {b}")
        for name in ("filter_time_constant_s", "release_time_constant_s", "arm_after_s", "baseline_window_s",
                     "noise_multiplier", "fault_noise_gain"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"residual_gate.{name} must be a finite number >= 0, got {v!r}")
        if self.filter_time_constant_s <= 0 or self.release_time_constant_s <= 0:
            raise ConfigError("residual_gate: filter and release time constants must be > 0")
        if self.baseline_window_s > self.arm_after_s:
            raise ConfigError("residual_gate: baseline_window_s must not exceed arm_after_s")

    def to_dict(self) -> dict:
        return {"threshold_low": [float(v) for v in self.threshold_low],
                "threshold_high": [float(v) for v in self.threshold_high],
                "filter_time_constant_s": float(self.filter_time_constant_s),
                "release_time_constant_s": float(self.release_time_constant_s),
                "arm_after_s": float(self.arm_after_s),
                "baseline_window_s": float(self.baseline_window_s),
                "noise_multiplier": float(self.noise_multiplier),
                "fault_noise_gain": float(self.fault_noise_gain)}


@numba.njit(cache=True)
def _gate_kernel(r, level, alpha, lo, hi, a_att, a_rel):
    """Fast-attack / slow-release filter of |r| (in place on ``level``), then the alpha ramp."""
    for i in range(level.shape[0]):
        a = abs(r[i])
        rate = a_att if a > level[i] else a_rel
        level[i] = level[i] + rate * (a - level[i])
        v = (level[i] - lo[i]) / (hi[i] - lo[i])
        alpha[i] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


@numba.njit(cache=True)
def _gate_rel_kernel(fhat, base, level, lo, hi, a_att, a_rel, level_out, alpha_out, fr_out):
    """fr = fhat - base, then _gate_kernel on |fr| (level_out, alpha_out: new arrays)."""
    for i in range(level.shape[0]):
        fr = fhat[i] - base[i]
        fr_out[i] = fr
        a = abs(fr)
        lv = level[i]
        lv = lv + (a_att if a > lv else a_rel) * (a - lv)
        level_out[i] = lv
        v = (lv - lo[i]) / (hi[i] - lo[i])
        alpha_out[i] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


class ResidualGate:
    """Fault residual coefficient alpha per faulty channel (0 = no compensation)."""

    def __init__(self, params: ResidualGateParams, sample_period_s: float):
        self.params = params
        self.a_att = sample_period_s / (params.filter_time_constant_s + sample_period_s)
        self.a_rel = sample_period_s / (params.release_time_constant_s + sample_period_s)
        self.arm_samples = int(round(params.arm_after_s / sample_period_s))
        self.lo = np.asarray(params.threshold_low, dtype=float)
        self.hi = np.asarray(params.threshold_high, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget the level and disarm: alpha = 0 for the next arm_after_s."""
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

    def adapt(self, innovation_std: np.ndarray) -> None:
        """Constant false-alarm rate: thresholds = the calibrated floors + noise_multiplier x
        fault_noise_gain x the measured innovation std of each channel (high keeps its ratio to low)."""
        p = self.params
        lo0, hi0 = np.asarray(p.threshold_low, dtype=float), np.asarray(p.threshold_high, dtype=float)
        extra = p.noise_multiplier * p.fault_noise_gain * np.asarray(innovation_std, dtype=float)
        ratio = np.where(lo0 > 0, hi0 / np.where(lo0 > 0, lo0, 1.0), 2.0)
        self.lo, self.hi = lo0 + extra, hi0 + ratio * extra

    def step_relative(self, fhat: np.ndarray, baseline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """step(fhat - baseline) in one compiled call; returns (fhat - baseline, alpha)."""
        self.k += 1
        fr = np.empty_like(self.level)
        if self.k <= self.arm_samples:
            np.subtract(fhat, baseline, out=fr)
            return fr, self.alpha
        level, alpha = np.empty_like(self.level), np.empty_like(self.level)
        _gate_rel_kernel(fhat, baseline, self.level, self.lo, self.hi, self.a_att, self.a_rel, level, alpha, fr)
        self.level, self.alpha = level, alpha
        return fr, alpha

    @property
    def armed(self) -> bool:
        return self.k > self.arm_samples

    @property
    def detected(self) -> np.ndarray:
        return self.level > self.lo


@dataclass
class MonitorParams:
    """Divergence monitor: the observer has diverged when the innovation of a healthy (not
    faultable) channel stays beyond ``innovation_bound`` (sensor units, one per measured output;
    the faultable channels' entries are ignored: a fault is not a divergence) for ``samples``
    consecutive samples.  The bound is calibrated (synthesize_gains) on fault-free runs."""

    innovation_bound: list
    samples: int = 20

    def __post_init__(self) -> None:
        b = list(self.innovation_bound)
        if not b or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                            for v in b):
            raise ConfigError(f"monitor.innovation_bound must be finite numbers > 0, got {b!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or not 1 <= self.samples <= 100000:
            raise ConfigError(f"monitor.samples must be an integer in [1, 100000], got {self.samples!r}")

    def to_dict(self) -> dict:
        return {"innovation_bound": [float(v) for v in self.innovation_bound], "samples": int(self.samples)}


@dataclass(slots=True)
class Estimate:
    """One corrected sample: state estimate (4,), fault estimate relative to the healthy baseline
    (q,), residual y - C xhat (p,), alpha (q,), and whether the monitor reset the observer now."""

    xhat: np.ndarray
    fhat: np.ndarray
    residual: np.ndarray
    alpha: np.ndarray
    reset: bool


class FaultEstimator:
    """Observer + healthy baseline + residual gate + divergence monitor: what the estimator node
    runs and what core/simulate.run runs, one ``correct``/``predict`` pair per sample."""

    def __init__(self, design: Design, K: np.ndarray, gate: ResidualGateParams, monitor: MonitorParams | None,
                 sample_period_s: float):
        self.uio = UIO(design, K)
        self.gate = ResidualGate(gate, sample_period_s)
        est = design.est
        self.monitor = monitor
        if monitor is not None and len(monitor.innovation_bound) != self.uio.p:
            raise ConfigError(f"monitor.innovation_bound has {len(monitor.innovation_bound)} values for "
                              f"{self.uio.p} measured outputs")
        self.healthy = [i for i, s in enumerate(est.measured_outputs) if s not in est.faulty_sensors]
        self.bound = [float(v) for v in monitor.innovation_bound] if monitor else None
        self.arm_k = self.gate.arm_samples
        self.base_k0 = self.arm_k - int(round(gate.baseline_window_s / sample_period_s))
        self.fidx = [est.measured_outputs.index(s) for s in est.faulty_sensors]
        self.reset()

    def reset(self) -> None:
        """Start over (a new run): observer, baseline, gate and counters."""
        self.uio.reset()
        self.gate.reset()
        self.k = 0
        self.baseline = np.zeros(self.uio.q)
        self._base_sum = np.zeros(self.uio.q)
        self._base_sq = np.zeros(self.uio.q)
        self._base_nu = np.zeros(self.uio.q)
        self._base_n = 0
        self.noise_std = np.zeros(self.uio.q)
        self.gate.adapt(self.noise_std)
        self.beyond = 0
        self.resets = 0
        self.last_event = ""

    def correct(self, y) -> Estimate:
        xhat, fhat, r = self.uio.correct(y)
        k = self.k
        self.k += 1
        if self.base_k0 <= k < self.arm_k:
            nu = self.uio.innovation[self.fidx]
            self._base_sum += fhat
            self._base_nu += nu
            self._base_sq += nu * nu
            self._base_n += 1
            if k == self.arm_k - 1:
                n = self._base_n
                self.baseline = self._base_sum / n
                self.noise_std = np.sqrt(np.maximum(self._base_sq / n - (self._base_nu / n) ** 2, 0.0))
                self.gate.adapt(self.noise_std)
        reset = False
        if self.bound is not None and self.healthy:
            nu = self.uio.innovation
            beyond = False
            for i in self.healthy:
                if not abs(nu[i]) <= self.bound[i]:   # also catches nan
                    beyond = True
            self.beyond = self.beyond + 1 if beyond else 0
            if self.beyond >= self.monitor.samples:
                reset = True
                self.resets += 1
                self.last_event = (f"observer diverged at sample {k}: innovation {nu.tolist()} beyond "
                                   f"{self.bound} for {self.beyond} samples; reset from the measurement")
                self.beyond = 0
                self.uio.reset()
                self.gate.reset()
                xhat, fhat, r = self.uio.correct(y)
        fr, alpha = self.gate.step_relative(fhat, self.baseline)
        return Estimate(xhat, fr, r, alpha, reset)

    def predict(self, u: float) -> None:
        self.uio.predict(u)
