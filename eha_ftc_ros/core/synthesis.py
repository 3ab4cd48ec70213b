"""Offline synthesis of the fault-estimator gain: robust H2 LMI over the operating region,
independent verification on a denser grid, certificate, YAML I/O.

Observer (core/estimator.py, the paper's Eq. 14 in filter form): prior xbar^-_k from the model,
posterior xbar_k = xbar^-_k + K (y_k - Cbar xbar^-_k), prior xbar^-_{k+1} = [f_d(xhat_k, u_k); fhat_k].
Its posterior error e_k = xbar_k - xbarhat_k obeys, with the mean-value Jacobian Abar(s) of the
sample map between the state and its estimate,

    e_{k+1} = N(s) e_k + (I - K Cbar) B_w w_k - K v_{k+1},      N(s) = (I - K Cbar) Abar(s)

where w is the fault random walk and model error, v the measurement noise.  In scaled
coordinates, with R = P K, the robust (guaranteed-cost) H2 design is, for every grid point i of
the certified region,

    [ rho^2 P - W'W      (P Abar_i - R Cbar Abar_i)' ]
    [ P Abar_i - R Cbar Abar_i         P             ]  >  0,    P > 0

    [ Z                          (P B_c)'  ]
    [ P B_c = [P B_w - R Cbar B_w, -R S_v]   P ]  >  0,     minimise trace Z

so that e' P e contracts at rate rho at every frozen point (quadratic stability) and the
weighted estimate error W e has H2 norm below sqrt(trace Z) at every frozen point, for white
w, v of the configured intensities (noise-aware).  The LMI is affine in Abar, so the same P, K
hold on the convex hull of the grid's Jacobians, which contains the mean-value Jacobian of
any segment inside the region: the certificate covers the nonlinear error dynamics there.  We
solve with cvxpy + Clarabel, then verify in numpy on a grid >= 10x denser than the design grid.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .analysis import Analysis, analyze, require_well_posed
from .discrete import AugmentedSystem, DiscreteModel, SensorConfig, augment, scaling_vectors
from .params import ConfigError, PlantConfig, config_hash, read_ros_params

GAINS_FORMAT_VERSION = 2
SCALING_KEYS = ("position_m", "velocity_m_s", "head_pressure_pa", "rod_pressure_pa", "fault_pa",
                "disturbance_n")
NOISE_KEYS = ("position_m", "head_pressure_pa", "rod_pressure_pa")
MODEL_ERROR_KEYS = ("position_m", "velocity_m_s", "head_pressure_pa", "rod_pressure_pa")
REGION_KEYS = ("position_m", "velocity_m_s", "head_pressure_offset_pa", "rod_pressure_offset_pa")
SENSOR_NOISE_KEY = {"position": "position_m", "head_pressure": "head_pressure_pa", "rod_pressure": "rod_pressure_pa"}


class SynthesisError(RuntimeError):
    """The LMI has no verified solution for this configuration."""


class GainsError(ConfigError):
    """A gains file is malformed or does not belong to the configuration in use."""


def _default_region() -> dict:
    return {"position_m": [-0.028, 0.028], "velocity_m_s": [-0.045, 0.045],
            "head_pressure_offset_pa": [-1.0e5, 1.0e5], "rod_pressure_offset_pa": [-1.0e4, 1.0e4],
            "design_points": [7, 7, 3, 3], "verify_points": [14, 14, 5, 5]}


@dataclass(frozen=True)
class EstimatorConfig:
    """Design inputs of the estimator (config/estimator.yaml, node ``estimator``).

    ``region``: the certified region, a box in (position m, velocity m/s) on the steady-motion
    manifold plus offsets of the two chamber pressures from it (Pa); ``design_points`` /
    ``verify_points``: grid points per axis.  ``noise_std``: design measurement-noise std per sensor
    (m, Pa); ``fault_bandwidth_hz``: bandwidth of the fault estimate for that noise (sets the
    random-walk intensity); ``model_error_std``: model error per sample on each state (process
    noise: how much the estimator trusts its model).
    """

    measured_outputs: tuple[str, ...] = ("head_pressure", "rod_pressure")
    faulty_sensors: tuple[str, ...] = ("rod_pressure",)
    rho_max: float = 0.9995
    fault_weight: float = 1.0
    state_weight: float = 1e-3
    min_pbh_margin: float = 1e-3
    operating_position_m: float = 0.0
    fault_bandwidth_hz: float = 10.0
    noise_std: dict = field(default_factory=lambda: {"position_m": 1e-5, "head_pressure_pa": 1000.0,
                                                     "rod_pressure_pa": 1000.0})
    model_error_std: dict = field(default_factory=lambda: {"position_m": 1e-7, "velocity_m_s": 1e-5,
                                                           "head_pressure_pa": 200.0, "rod_pressure_pa": 200.0})
    region: dict = field(default_factory=_default_region)
    scaling: dict = field(default_factory=lambda: {
        "position_m": 0.02, "velocity_m_s": 0.025, "head_pressure_pa": 1e5, "rod_pressure_pa": 1e5,
        "fault_pa": 1e4, "disturbance_n": 1.0})

    def __post_init__(self) -> None:
        def num(name, v, lo, hi):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"estimator.{name} must be a finite number in [{lo}, {hi}], got {v!r}")
        num("rho_max", self.rho_max, 0.5, 1.0)
        num("fault_weight", self.fault_weight, 0.0, 1e6)
        num("state_weight", self.state_weight, 0.0, 1e6)
        num("min_pbh_margin", self.min_pbh_margin, 0.0, 1.0)
        num("operating_position_m", self.operating_position_m, -1.0, 1.0)
        num("fault_bandwidth_hz", self.fault_bandwidth_hz, 1e-3, 100.0)
        for group, keys, lo, hi in (("scaling", SCALING_KEYS, 1e-12, 1e12), ("noise_std", NOISE_KEYS, 1e-12, 1e7),
                                    ("model_error_std", MODEL_ERROR_KEYS, 0.0, 1e7)):
            d = getattr(self, group)
            missing = [k for k in keys if k not in d]
            extra = [k for k in d if k not in keys]
            if missing or extra:
                raise ConfigError(f"estimator.{group} needs exactly {list(keys)}; missing {missing}, unknown {extra}")
            for k, v in d.items():
                num(f"{group}.{k}", v, lo, hi)
        r = self.region
        extra = [k for k in r if k not in REGION_KEYS + ("design_points", "verify_points")]
        if extra or any(k not in r for k in REGION_KEYS):
            raise ConfigError(f"estimator.region needs {list(REGION_KEYS)} + design_points, verify_points; "
                              f"unknown {extra}")
        for k in REGION_KEYS:
            v = r[k]
            if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(
                    isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in v)
                    and v[0] <= v[1]):
                raise ConfigError(f"estimator.region.{k} must be [low, high] with low <= high, got {v!r}")
        for k in ("design_points", "verify_points"):
            v = r.get(k)
            if not (isinstance(v, (list, tuple)) and len(v) == 4 and all(
                    isinstance(a, int) and not isinstance(a, bool) and 1 <= a <= 200 for a in v)):
                raise ConfigError(f"estimator.region.{k} must be 4 integers in [1, 200], got {v!r}")
        if int(np.prod(r["verify_points"])) < 10 * int(np.prod(r["design_points"])):
            raise ConfigError("estimator.region.verify_points must give at least 10x the design grid's points")
        try:
            self.sensors
        except ValueError as exc:
            raise ConfigError(f"estimator: {exc}") from None

    @property
    def sensors(self) -> SensorConfig:
        return SensorConfig(tuple(self.measured_outputs), tuple(self.faulty_sensors))

    def to_dict(self) -> dict:
        return {"measured_outputs": list(self.measured_outputs), "faulty_sensors": list(self.faulty_sensors),
                "design": {"rho_max": float(self.rho_max), "fault_weight": float(self.fault_weight),
                           "state_weight": float(self.state_weight), "min_pbh_margin": float(self.min_pbh_margin),
                           "operating_position_m": float(self.operating_position_m),
                           "fault_bandwidth_hz": float(self.fault_bandwidth_hz),
                           "noise_std": {k: float(self.noise_std[k]) for k in NOISE_KEYS},
                           "model_error_std": {k: float(self.model_error_std[k]) for k in MODEL_ERROR_KEYS},
                           "region": {**{k: [float(a) for a in self.region[k]] for k in REGION_KEYS},
                                      "design_points": [int(a) for a in self.region["design_points"]],
                                      "verify_points": [int(a) for a in self.region["verify_points"]]},
                           "scaling": {k: float(self.scaling[k]) for k in SCALING_KEYS}}}

    @classmethod
    def from_params(cls, sec: dict, **overrides: Any) -> "EstimatorConfig":
        design = dict(sec.get("design", {}))
        known = {"rho_max", "fault_weight", "state_weight", "min_pbh_margin", "operating_position_m",
                 "fault_bandwidth_hz", "noise_std", "model_error_std", "region", "scaling"}
        unknown = sorted(set(design) - known)
        if unknown:
            raise ConfigError(f"unknown estimator.design parameter(s): {', '.join(unknown)}")
        kw = dict(measured_outputs=sec.get("measured_outputs", cls.measured_outputs),
                  faulty_sensors=sec.get("faulty_sensors", cls.faulty_sensors), **design)
        kw.update(overrides)
        for k in ("measured_outputs", "faulty_sensors"):
            check_sensor_list(f"estimator.{k}", kw[k])
        for g in ("scaling", "noise_std", "model_error_std"):
            if g in kw:
                if not isinstance(kw[g], dict):
                    raise ConfigError(f"estimator.design.{g} must be a mapping, got {kw[g]!r}")
                kw[g] = {k: float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
                         for k, v in dict(kw[g]).items()}
        if "region" in kw:
            if not isinstance(kw["region"], dict):
                raise ConfigError(f"estimator.design.region must be a mapping, got {kw['region']!r}")
            kw["region"] = {**_default_region(), **kw["region"]}
        for k in ("measured_outputs", "faulty_sensors"):
            kw[k] = tuple(kw[k])
        return cls(**kw)


def check_sensor_list(what: str, v: Any) -> None:
    """``v`` is a list of sensor names (strings): one line naming ``what`` otherwise (a bare string
    was read letter by letter: "unknown sensor 'p'" for ``position``; null: "'NoneType' object is
    not iterable")."""
    if isinstance(v, str) or not isinstance(v, (list, tuple)) or not all(isinstance(s, str) for s in v):
        raise ConfigError(f"{what} must be a list of sensor names (of position, head_pressure, rod_pressure), "
                          f"got {v!r}")


def load_estimator_config(path: str | Path, **overrides: Any) -> EstimatorConfig:
    sec = read_ros_params(path, "estimator")
    try:
        return EstimatorConfig.from_params(sec, **overrides)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f"{path}: {exc}") from None


def design_hash(plant_cfg: PlantConfig, est: EstimatorConfig) -> str:
    """Hash of everything the gains depend on."""
    return config_hash(plant_cfg.to_dict(), est.to_dict())


@dataclass
class Design:
    """The model an estimator runs with: nominal operating point, augmented system, scaling."""

    plant_cfg: PlantConfig
    est: EstimatorConfig
    model: DiscreteModel
    x0: np.ndarray
    u0: float
    A_d: np.ndarray
    B_d: np.ndarray
    D_d: np.ndarray
    aug: AugmentedSystem
    sxbar: np.ndarray
    sy: np.ndarray
    analysis: Analysis

    @property
    def Tx(self) -> np.ndarray:
        return np.diag(self.sxbar)

    @property
    def C_scaled(self) -> np.ndarray:
        """Cbar in scaled coordinates (p, n+q)."""
        return np.diag(1.0 / self.sy) @ self.aug.Cbar @ self.Tx

    def scaled_abar(self, A_d: np.ndarray) -> np.ndarray:
        """diag(A_d, I_q) in scaled coordinates."""
        q = len(self.est.faulty_sensors)
        Ab = np.eye(4 + q)
        Ab[:4, :4] = A_d
        return np.linalg.solve(self.Tx, Ab @ self.Tx)

    def grid_states(self, which: str = "design") -> list[np.ndarray]:
        """The states (4,) of the design or verification grid of the certified region."""
        r = self.est.region
        counts = r["design_points" if which == "design" else "verify_points"]
        axes = [np.linspace(r[k][0], r[k][1], c) for k, c in zip(REGION_KEYS, counts)]
        out = []
        for x, v in itertools.product(axes[0], axes[1]):
            try:
                base = self.model.operating_point(float(x), float(v))[0]
            except RuntimeError as exc:   # e.g. a pump too small for the region's speed: was a traceback
                m = self.plant_cfg.plant
                vmax = m.pump_displacement_m3_per_rad * m.pump_speed_limit_rad_s / m.area_head_m2
                raise SynthesisError(
                    f"estimator.design.region: the plant has no steady state at x = {x * 1e3:+.1f} mm, v = "
                    f"{v * 1e3:+.1f} mm/s ({' '.join(str(exc).split()).split(': ', 1)[-1]}); the pump-limited speed "
                    f"of this plant is {vmax * 1e3:.1f} mm/s (displacement x speed limit / head area): shrink "
                    f"region.velocity_m_s (now {r['velocity_m_s']})") from None
            for dh, dr in itertools.product(axes[2], axes[3]):
                out.append(base + np.array([0.0, 0.0, dh, dr]))
        return out

    def grid_jacobians(self, which: str = "design") -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(states, scaled Abar at each state): the frozen Jacobians of the grid."""
        sx = self.sxbar[:4]
        states = self.grid_states(which)
        mats = [self.scaled_abar(self.model.linearize(s, self.model.steady_input(s), sx)[0]) for s in states]
        return states, mats


def build_design(plant_cfg: PlantConfig, est: EstimatorConfig) -> Design:
    model = DiscreteModel(plant_cfg.plant, plant_cfg.sample_period_s)
    x0, u0 = model.operating_point(est.operating_position_m)
    s = est.scaling
    sx = np.array([s["position_m"], s["velocity_m_s"], s["head_pressure_pa"], s["rod_pressure_pa"]])
    A_d, B_d, D_d = model.linearize(x0, u0, sx)
    sensors = est.sensors
    aug = augment(A_d, B_d, D_d, sensors)
    sxbar, sy = scaling_vectors(s, sensors)
    a = analyze(aug, sensors, sxbar, sy, D_d)
    return Design(plant_cfg, est, model, x0, u0, A_d, B_d, D_d, aug, sxbar, sy, a)


def noise_channels(design: Design) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B_w, S_v, W) in scaled coordinates: process-noise input (n+q, n+q) = model error on the
    states and the fault random walk, measurement-noise std (p, p), error weight (n+q, n+q).

    The random-walk std per sample is chosen so that a scalar fault observed with the design noise
    std sigma_v has the steady-state Kalman gain k = 2 pi f_b T (bandwidth f_b): q/r = k^2/(1-k).
    """
    est = design.est
    T = design.plant_cfg.sample_period_s
    q = len(est.faulty_sensors)
    nb = 4 + q
    k = min(2.0 * math.pi * est.fault_bandwidth_hz * T, 0.9)
    sig_x = np.array([est.model_error_std[kk] for kk in MODEL_ERROR_KEYS]) / design.sxbar[:4]
    sig_f = [est.noise_std[SENSOR_NOISE_KEY[s]] * math.sqrt(k * k / (1.0 - k)) for s in est.faulty_sensors]
    Bw = np.diag(np.concatenate([sig_x, np.array(sig_f) / design.sxbar[4:]]))
    Sv = np.diag([est.noise_std[SENSOR_NOISE_KEY[s]] / sy for s, sy in zip(est.measured_outputs, design.sy)])
    W = np.zeros((nb, nb))
    W[:4, :4] = est.state_weight * np.eye(4)
    W[4:, 4:] = est.fault_weight * np.eye(q)
    return Bw, Sv, W


@dataclass
class Gains:
    K: np.ndarray            # filter gain, physical units, shape (n+q, p)
    K_scaled: np.ndarray
    P: np.ndarray            # Lyapunov matrix (scaled coordinates)
    certificate: dict


def solve_lmi(design: Design, margin: float = 1e-7, progress=None) -> Gains:
    """Solve the robust H2 LMI of the module docstring with cvxpy/Clarabel and verify the result
    independently on the verification grid.  Raises IllPosedError (ill-posed configuration) or
    SynthesisError (infeasible, or a solution that fails the numpy check)."""
    import cvxpy as cp

    require_well_posed(design.analysis, design.est.min_pbh_margin)
    t0 = time.perf_counter()
    _, mats = design.grid_jacobians("design")
    C = design.C_scaled
    Bw, Sv, W = noise_channels(design)
    nb, p = C.shape[1], C.shape[0]
    rho = design.est.rho_max
    P = cp.Variable((nb, nb), symmetric=True)
    R = cp.Variable((nb, p))
    Z = cp.Variable((nb + p, nb + p), symmetric=True)
    cons = [P >> margin * np.eye(nb)]
    WW = W.T @ W
    for A in mats:
        PA = P @ A - R @ (C @ A)
        M = cp.bmat([[rho ** 2 * P - WW, PA.T], [PA, P]])
        cons.append(0.5 * (M + M.T) >> margin * np.eye(2 * nb))
    PB = cp.hstack([P @ Bw - R @ (C @ Bw), -R @ Sv])
    M2 = cp.bmat([[Z, PB.T], [PB, P]])
    cons.append(0.5 * (M2 + M2.T) >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(Z)), cons)
    t1 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SynthesisError(f"Clarabel failed ({exc}); the region may be too large for one quadratic "
                             "Lyapunov function: shrink estimator.design.region or lower rho_max") from None
    solve_time = time.perf_counter() - t1
    if prob.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        raise SynthesisError(
            f"LMI infeasible over the region {({k: design.est.region[k] for k in REGION_KEYS})} with rho_max = "
            f"{rho} (solver status '{prob.status}'). Shrink estimator.design.region, raise rho_max, or change "
            "the sensor configuration.")
    Pv = 0.5 * (P.value + P.value.T)
    Pv = Pv / float(np.min(np.linalg.eigvalsh(Pv)))        # normalise: min eig P = 1 (margins comparable)
    Ks = np.linalg.solve(P.value, R.value)
    h2_bound = math.sqrt(max(float(prob.value), 0.0))
    cert = verify(design, Pv, Ks, progress=progress, h2_bound=h2_bound)
    cert.update({"solver": "CLARABEL", "status": prob.status, "solve_time_s": round(solve_time, 6),
                 "setup_time_s": round(t1 - t0, 6), "h2_bound_scaled": h2_bound})
    if not cert["verified"]:
        raise SynthesisError("solver reported '%s' but verification failed: %s" % (prob.status, cert["reasons"]))
    K = design.Tx @ Ks @ np.diag(1.0 / design.sy)
    return Gains(K=K, K_scaled=Ks, P=Pv, certificate=cert)


def closed_error_matrix(design: Design, K_scaled: np.ndarray, A_scaled: np.ndarray) -> np.ndarray:
    """N = (I - K Cbar) Abar (scaled): the posterior error dynamics at one frozen Jacobian."""
    C = design.C_scaled
    return (np.eye(C.shape[1]) - K_scaled @ C) @ A_scaled


def verify(design: Design, P: np.ndarray, K_scaled: np.ndarray, progress=None, h2_bound: float | None = None) -> dict:
    """Independent numpy check on the verification grid (>= 10x the design grid): P > 0 and
    N_i' P N_i - P < 0 at every point (quadratic stability), N_i' P N_i - rho_max^2 P < 0 (the
    contraction rate the LMI asked for), worst frozen rho(N_i) < 1, the weighted error's H2 norm at
    every point (discrete Lyapunov equation) below the solver's ``h2_bound`` when given, plus the
    Lipschitz margin phi covered.  Before, the rate and the H2 bound were the solver's word only."""
    from scipy.linalg import solve_discrete_lyapunov
    states, mats = design.grid_jacobians("verify")
    p_min = float(np.min(np.linalg.eigvalsh(P)))
    worst, worst_i, worst_rho, worst_rho_i, phi = -math.inf, 0, 0.0, 0, math.inf
    C = design.C_scaled
    nb = C.shape[1]
    H = (np.eye(nb) - K_scaled @ C)[:, :4]          # how a model error dPhi (scaled) enters
    Linv = np.linalg.inv(np.linalg.cholesky(P))     # P-norm: ||M||_P = ||L' M L^-T||
    Lt = np.linalg.cholesky(P).T
    h_norm = float(np.linalg.norm(Lt @ H, 2))
    rho2 = design.est.rho_max ** 2
    Bw, Sv, W = noise_channels(design)
    IKC = np.eye(nb) - K_scaled @ C
    Bc = np.hstack([IKC @ Bw, -K_scaled @ Sv])
    rate, rate_i, h2, h2_i = -math.inf, 0, 0.0, 0
    for i, A in enumerate(mats):
        N = closed_error_matrix(design, K_scaled, A)
        NPN = N.T @ P @ N
        e = float(np.max(np.linalg.eigvalsh(NPN - P)))
        er = float(np.max(np.linalg.eigvalsh(NPN - rho2 * P)))
        if er > rate:
            rate, rate_i = er, i
        if h2_bound is not None:
            with np.errstate(all="ignore"):
                X = solve_discrete_lyapunov(N, Bc @ Bc.T)
            hv = math.sqrt(max(float(np.trace(W @ X @ W.T)), 0.0))
            if not math.isfinite(hv) or hv > h2:
                h2, h2_i = (hv if math.isfinite(hv) else math.inf), i
        r = float(np.max(np.abs(np.linalg.eigvals(N))))
        if e > worst:
            worst, worst_i = e, i
        if r > worst_rho:
            worst_rho, worst_rho_i = r, i
        n_norm = float(np.linalg.norm(Lt @ N @ Linv.T, 2))
        phi = min(phi, (1.0 - n_norm) / h_norm)
        if progress is not None:
            progress(i + 1, len(mats))
    A0 = design.scaled_abar(design.A_d)
    rho_nom = float(np.max(np.abs(np.linalg.eigvals(closed_error_matrix(design, K_scaled, A0)))))
    reasons = []
    if not p_min > 0:
        reasons.append(f"P not positive definite (min eig {p_min:.3e})")
    if not worst < 0:
        reasons.append(f"N'PN - P not negative definite at {_state_str(states[worst_i])} (max eig {worst:.3e})")
    if not worst_rho < 1:
        reasons.append(f"spectral radius of N = {worst_rho:.6f} >= 1 at {_state_str(states[worst_rho_i])}")
    if not rate < 0:
        reasons.append(f"N'PN - rho_max^2 P not negative definite at {_state_str(states[rate_i])} (max eig "
                       f"{rate:.3e}): e'Pe does not contract at the rate rho_max = {design.est.rho_max} there")
    if h2_bound is not None and not h2 <= h2_bound * (1.0 + 1e-6):
        reasons.append(f"H2 norm of the weighted error {h2:.6g} at {_state_str(states[h2_i])} exceeds the "
                       f"solver's bound {h2_bound:.6g}")
    r = design.est.region
    return {"verified": not reasons, "reasons": reasons, "p_min_eig": p_min,
            "quadratic_stability_max_eig": worst, "worst_margin_state": _state_str(states[worst_i]),
            "worst_rho_N": worst_rho, "worst_rho_state": _state_str(states[worst_rho_i]),
            "rho_N": rho_nom, "rho_max": design.est.rho_max, "lipschitz_phi_covered": float(max(phi, 0.0)),
            "rate_max_eig": rate, "worst_rate_state": _state_str(states[rate_i]),
            **({"h2_verified_max": h2, "h2_worst_state": _state_str(states[h2_i])} if h2_bound is not None else {}),
            "region": {k: [float(a) for a in r[k]] for k in REGION_KEYS},
            "design_grid_points": int(np.prod(r["design_points"])),
            "verify_grid_points": len(mats)}


def _state_str(x) -> str:
    return (f"x = {x[0] * 1e3:+.1f} mm, v = {x[1] * 1e3:+.1f} mm/s, P_h = {x[2] / 1e5:.2f} bar, "
            f"P_r = {x[3] / 1e5:.2f} bar")


def sampled_lipschitz(design: Design, n_pairs: int = 400, seed: int = 0) -> float:
    """Largest sampled ||dPhi|| / ||dx|| (scaled) of the nonlinear part Phi(x) = f_d(x, u0) - A_d x
    (for the record: the Lipschitz constant a single-point linear design would have to cover).

    Pairs are drawn over +-1 scaling unit around the nominal operating point.
    """
    rng = np.random.default_rng(seed)
    sx = design.sxbar[:4]
    best = 0.0
    for _ in range(n_pairs):
        a = design.x0 + sx * rng.uniform(-1, 1, 4)
        b = a + sx * rng.uniform(-0.05, 0.05, 4)
        pa = design.model.step(a, design.u0) - design.A_d @ a
        pb = design.model.step(b, design.u0) - design.A_d @ b
        r = np.linalg.norm((pa - pb) / sx) / np.linalg.norm((a - b) / sx)
        best = max(best, float(r))
    return best


def steady_fault_noise_gain(design: Design, K: np.ndarray) -> float:
    """RMS of the fault-estimate error per unit RMS of white noise on the faulty channel, at the
    nominal point (linear, from the discrete Lyapunov equation): the noise attenuation of f-hat."""
    from scipy.linalg import solve_discrete_lyapunov
    C = design.aug.Cbar
    nb = C.shape[1]
    N = (np.eye(nb) - K @ C) @ design.aug.Abar
    j = design.est.measured_outputs.index(design.est.faulty_sensors[0])
    Bv = -K[:, [j]]
    import warnings
    with warnings.catch_warnings():   # the slow leakage mode (|lambda| = 0.99999) makes the solve ill-conditioned,
        warnings.simplefilter("ignore")   # not the fault entry, which is checked against simulation (tests)
        X = solve_discrete_lyapunov(N, Bv @ Bv.T)
    return float(math.sqrt(max(X[4, 4], 0.0)))


# --------------------------------------------------------------------------------- YAML I/O
def gains_to_params(design: Design, gains: Gains, calibration: dict | None = None,
                    monitor: dict | None = None) -> dict:
    """ROS 2 parameter-file document for the estimator node."""
    cert = dict(gains.certificate)
    cert.pop("reasons", None)
    cert["config_hash"] = design_hash(design.plant_cfg, design.est)
    cert["sampled_lipschitz_scaled"] = sampled_lipschitz(design)
    cert["pbh_margin"] = float(design.analysis.pbh_margin)
    cert["fault_noise_gain"] = steady_fault_noise_gain(design, gains.K)
    cert["format_version"] = GAINS_FORMAT_VERSION
    cert["P_scaled"] = [float(v) for v in gains.P.ravel()]   # the Lyapunov matrix: lets anyone re-check the grid
    cert["design"] = design.est.to_dict()["design"]           # the design inputs (replay with other gains)
    cert["scaling"] = {k: float(v) for k, v in design.est.scaling.items()}
    params = {
        "measured_outputs": list(design.est.measured_outputs),
        "faulty_sensors": list(design.est.faulty_sensors),
        "gains": {"K": [float(v) for v in gains.K.ravel()], "K_rows": int(gains.K.shape[0]),
                  "K_cols": int(gains.K.shape[1]),
                  "K_scaled": [float(v) for v in gains.K_scaled.ravel()]},
        "certificate": _plain(cert),
    }
    if calibration:
        params["residual_gate"] = calibration
    if monitor:
        params["monitor"] = monitor
    return {"estimator": {"ros__parameters": params}}


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_gains(path: str | Path, doc: dict, header: str = "") -> None:
    """Write atomically (temp file + rename): a half-written gains file never looks valid."""
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(header + text)
    tmp.replace(path)


def load_gains(path: str | Path, design: Design) -> dict:
    """Read a gains file and check it belongs to ``design`` (hash, shapes, finiteness).

    Returns the estimator's ros__parameters with ``K`` as an ndarray.
    """
    sec = read_ros_params(path, "estimator")
    return check_gains(sec, design, str(path))


def check_gains(sec: dict, design: Design, where: str = "gains") -> dict:
    try:
        g = sec["gains"]
        cert = sec["certificate"]
        rows, cols = int(g["K_rows"]), int(g["K_cols"])
        K = np.array(g["K"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise GainsError(f"{where}: malformed gains file ({exc!s}); regenerate it with synthesize_gains") from None
    want_hash = design_hash(design.plant_cfg, design.est)
    if cert.get("config_hash") != want_hash:
        raise GainsError(
            f"{where}: gains were made for another plant/estimator configuration (hash "
            f"{str(cert.get('config_hash'))[:12]}... != {want_hash[:12]}...); run synthesize_gains again")
    nb, p = design.aug.Cbar.shape[1], design.aug.Cbar.shape[0]
    if (rows, cols) != (nb, p):
        raise GainsError(f"{where}: gain K is {rows} x {cols} (K_rows, K_cols), expected {nb} x {p}")
    if K.size != rows * cols:
        raise GainsError(f"{where}: gain K has {K.size} values, expected {rows * cols} ({rows} x {cols})")
    if not np.all(np.isfinite(K)):
        raise GainsError(f"{where}: gain K contains NaN or inf")
    K = K.reshape(rows, cols)
    Ks = np.linalg.solve(design.Tx, K @ np.diag(design.sy))
    rho_n = float(np.max(np.abs(np.linalg.eigvals(closed_error_matrix(design, Ks, design.scaled_abar(design.A_d))))))
    if not rho_n < 1.0 or abs(rho_n - float(cert.get("rho_N", -1))) > 1e-6:
        raise GainsError(f"{where}: gain K gives rho(N) = {rho_n:.9f}, certificate says "
                         f"{cert.get('rho_N')}: the file was edited; regenerate it")
    out = dict(sec)
    out["K"] = K
    return out

