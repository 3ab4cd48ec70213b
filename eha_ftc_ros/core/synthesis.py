"""Offline LMI synthesis of the UIO gain, independent verification, certificate, YAML I/O.

Error dynamics of the observer (see discrete.AugmentedSystem), in scaled coordinates:

    e_{k+1} = N e_k + H dPhi_k + D zeta_k,      N = S^-1 Abar0 - K Cbar,   ||dPhi|| <= phi ||e||

With V = e' P e, R = P K and the S-procedure (multiplier tau >= 0) for the Lipschitz bound, V_{k+1} - rho^2 V_k
+ ||W e||^2 - gamma^2 ||zeta||^2 < 0 for all admissible dPhi holds iff (Schur complement)

    [ -rho^2 P + tau phi^2 I + W'W  0    0        (P A - R C)' ]
    [  0                       -tau I    0        (P H)'       ]
    [  0                          0   -gamma^2 I  (P D)'       ]   <  0,     P > 0
    [  P A - R C                 P H    P D       -P           ]

(the intent of the paper's Theorems 1-2, Eqs. 24 and 36; differences in docs/method.md).
We minimise gamma^2 (the paper's epsilon) with cvxpy + Clarabel, then verify in numpy.
"""
from __future__ import annotations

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

GAINS_FORMAT_VERSION = 1
SCALING_KEYS = ("position_m", "velocity_m_s", "head_pressure_pa", "rod_pressure_pa", "fault_pa",
                "disturbance_n")


class SynthesisError(RuntimeError):
    """The LMI has no verified solution for this configuration."""


class GainsError(ConfigError):
    """A gains file is malformed or does not belong to the configuration in use."""


@dataclass(frozen=True)
class EstimatorConfig:
    """Design inputs of the estimator (config/estimator.yaml, node ``estimator``)."""

    measured_outputs: tuple[str, ...] = ("head_pressure", "rod_pressure")
    faulty_sensors: tuple[str, ...] = ("rod_pressure",)
    lipschitz_phi: float = 0.02
    rho_max: float = 1.0
    fault_weight: float = 1.0
    state_weight: float = 0.0
    min_pbh_margin: float = 1e-3
    operating_position_m: float = 0.0
    scaling: dict = field(default_factory=lambda: {
        "position_m": 0.02, "velocity_m_s": 0.025, "head_pressure_pa": 1e5, "rod_pressure_pa": 1e5,
        "fault_pa": 1e4, "disturbance_n": 1.0})

    def __post_init__(self) -> None:
        def num(name, v, lo, hi):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"estimator.{name} must be a finite number in [{lo}, {hi}], got {v!r}")
        num("lipschitz_phi", self.lipschitz_phi, 0.0, 1e3)
        num("rho_max", self.rho_max, 1e-3, 1.0)
        num("fault_weight", self.fault_weight, 0.0, 1e6)
        num("state_weight", self.state_weight, 0.0, 1e6)
        num("min_pbh_margin", self.min_pbh_margin, 0.0, 1.0)
        num("operating_position_m", self.operating_position_m, -1.0, 1.0)
        missing = [k for k in SCALING_KEYS if k not in self.scaling]
        extra = [k for k in self.scaling if k not in SCALING_KEYS]
        if missing or extra:
            raise ConfigError(f"estimator.scaling needs exactly {list(SCALING_KEYS)}; "
                              f"missing {missing}, unknown {extra}")
        for k, v in self.scaling.items():
            num(f"scaling.{k}", v, 1e-12, 1e12)
            if v <= 0:
                raise ConfigError(f"estimator.scaling.{k} must be > 0, got {v!r}")
        try:
            self.sensors
        except ValueError as exc:
            raise ConfigError(f"estimator: {exc}") from None

    @property
    def sensors(self) -> SensorConfig:
        return SensorConfig(tuple(self.measured_outputs), tuple(self.faulty_sensors))

    def to_dict(self) -> dict:
        return {"measured_outputs": list(self.measured_outputs), "faulty_sensors": list(self.faulty_sensors),
                "design": {"lipschitz_phi": float(self.lipschitz_phi), "rho_max": float(self.rho_max),
                           "fault_weight": float(self.fault_weight), "state_weight": float(self.state_weight),
                           "min_pbh_margin": float(self.min_pbh_margin),
                           "operating_position_m": float(self.operating_position_m),
                           "scaling": {k: float(self.scaling[k]) for k in SCALING_KEYS}}}

    @classmethod
    def from_params(cls, sec: dict, **overrides: Any) -> "EstimatorConfig":
        design = dict(sec.get("design", {}))
        known = {"lipschitz_phi", "rho_max", "fault_weight", "state_weight", "min_pbh_margin",
                 "operating_position_m", "scaling"}
        unknown = sorted(set(design) - known)
        if unknown:
            raise ConfigError(f"unknown estimator.design parameter(s): {', '.join(unknown)}")
        kw = dict(measured_outputs=tuple(sec.get("measured_outputs", cls.measured_outputs)),
                  faulty_sensors=tuple(sec.get("faulty_sensors", cls.faulty_sensors)), **design)
        kw.update(overrides)
        if "scaling" in kw:
            kw["scaling"] = {k: float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
                             for k, v in dict(kw["scaling"]).items()}
        for k in ("measured_outputs", "faulty_sensors"):
            kw[k] = tuple(kw[k])
        return cls(**kw)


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
    """The model an estimator runs with: operating point, augmented system, scaling."""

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


def _scaled(design: Design):
    Tx = np.diag(design.sxbar)
    A = np.linalg.solve(Tx, design.aug.Aobs @ Tx)
    C = np.diag(1.0 / design.sy) @ design.aug.Cbar @ Tx
    H = np.linalg.solve(Tx, design.aug.Hphi @ np.diag(design.sxbar[:4]))
    Dz = np.linalg.solve(Tx, design.aug.Sinv @ design.aug.Dbar) * design.est.scaling["disturbance_n"]
    nb, q = A.shape[0], len(design.est.faulty_sensors)
    W = np.zeros((nb, nb))
    W[:4, :4] = design.est.state_weight * np.eye(4)
    W[4:, 4:] = design.est.fault_weight * np.eye(q)
    return A, C, H, Dz.reshape(-1, 1), W


def lmi_matrix(P, R, gamma2, tau, A, C, H, Dz, W, phi, rho):
    """The LMI matrix of the module docstring, for numeric P, R (numpy)."""
    nb, nphi, nz = A.shape[0], H.shape[1], Dz.shape[1]
    PA = P @ A - R @ C
    M = np.block([
        [-rho ** 2 * P + tau * phi ** 2 * np.eye(nb) + W.T @ W, np.zeros((nb, nphi)), np.zeros((nb, nz)), PA.T],
        [np.zeros((nphi, nb)), -tau * np.eye(nphi), np.zeros((nphi, nz)), (P @ H).T],
        [np.zeros((nz, nb)), np.zeros((nz, nphi)), -gamma2 * np.eye(nz), (P @ Dz).T],
        [PA, P @ H, P @ Dz, -P]])
    return 0.5 * (M + M.T)


@dataclass
class Gains:
    K: np.ndarray            # physical units, shape (n+q, p)
    K_scaled: np.ndarray
    certificate: dict


def solve_lmi(design: Design, margin: float = 1e-7) -> Gains:
    """Solve the observer LMI with cvxpy/Clarabel and verify the result independently."""
    import cvxpy as cp

    require_well_posed(design.analysis, design.est.min_pbh_margin)
    A, C, H, Dz, W = _scaled(design)
    nb, p = A.shape[0], C.shape[0]
    phi, rho = design.est.lipschitz_phi, design.est.rho_max
    P = cp.Variable((nb, nb), symmetric=True)
    R = cp.Variable((nb, p))
    g2 = cp.Variable(nonneg=True)
    tau = cp.Variable(nonneg=True)
    PA = P @ A - R @ C
    nphi = H.shape[1]
    M = cp.bmat([
        [-rho ** 2 * P + tau * phi ** 2 * np.eye(nb) + W.T @ W, np.zeros((nb, nphi)), np.zeros((nb, 1)), PA.T],
        [np.zeros((nphi, nb)), -tau * np.eye(nphi), np.zeros((nphi, 1)), (P @ H).T],
        [np.zeros((1, nb)), np.zeros((1, nphi)), -cp.reshape(g2, (1, 1), order="F"), (P @ Dz).T],
        [PA, P @ H, P @ Dz, -P]])
    Ms = 0.5 * (M + M.T)
    dim = Ms.shape[0]
    cons = [Ms << -margin * np.eye(dim), P >> margin * np.eye(nb)]
    prob = cp.Problem(cp.Minimize(g2), cons)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SynthesisError(f"Clarabel failed: {exc}") from None
    solve_time = time.perf_counter() - t0
    if prob.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        raise SynthesisError(
            f"LMI infeasible for phi = {phi}, rho_max = {rho} (solver status '{prob.status}'). "
            "Lower estimator.design.lipschitz_phi, raise rho_max, or change the sensor configuration.")
    Pv, Rv, g2v, tauv = P.value, R.value, float(g2.value), float(tau.value)
    Pv = 0.5 * (Pv + Pv.T)
    Ks = np.linalg.solve(Pv, Rv)
    cert = verify(design, Pv, Ks, g2v, tauv)
    cert.update({"solver": "CLARABEL", "status": prob.status, "solve_time_s": round(solve_time, 6),
                 "epsilon_gamma": math.sqrt(max(g2v, 0.0))})
    if not cert["verified"]:
        raise SynthesisError("solver reported '%s' but verification failed: %s" % (prob.status, cert["reasons"]))
    Tx = np.diag(design.sxbar)
    K = Tx @ Ks @ np.diag(1.0 / design.sy)
    return Gains(K=K, K_scaled=Ks, certificate=cert)


def verify(design: Design, P: np.ndarray, K_scaled: np.ndarray, gamma2: float, tau: float) -> dict:
    """Independent numpy check: P > 0, max eig of the LMI matrix < 0, rho(N) < 1 (and <= rho_max)."""
    A, C, H, Dz, W = _scaled(design)
    phi, rho = design.est.lipschitz_phi, design.est.rho_max
    M = lmi_matrix(P, P @ K_scaled, gamma2 * (1 + 1e-9), tau, A, C, H, Dz, W, phi, rho)
    lmi_max = float(np.max(np.linalg.eigvalsh(M)))
    p_min = float(np.min(np.linalg.eigvalsh(P)))
    N = A - K_scaled @ C
    rho_n = float(np.max(np.abs(np.linalg.eigvals(N))))
    reasons = []
    if not p_min > 0:
        reasons.append(f"P not positive definite (min eig {p_min:.3e})")
    if not lmi_max < 0:
        reasons.append(f"LMI matrix not negative definite (max eig {lmi_max:.3e})")
    if not rho_n < 1:
        reasons.append(f"spectral radius of N = {rho_n:.6f} >= 1")
    if not rho_n <= rho + 1e-9:
        reasons.append(f"spectral radius of N = {rho_n:.6f} > rho_max {rho}")
    return {"verified": not reasons, "reasons": reasons, "lmi_max_eig": lmi_max, "p_min_eig": p_min,
            "rho_N": rho_n, "lipschitz_phi": phi, "rho_max": rho, "s_procedure_tau": tau}


def sampled_lipschitz(design: Design, n_pairs: int = 400, seed: int = 0) -> float:
    """Largest sampled ||dPhi|| / ||dx|| (scaled) over the operating envelope (for the record).

    Phi(x) = f_d(x, u0) - A_d x; pairs are drawn over +-1 scaling unit around the operating point
    (position +-20 mm, velocity +-25 mm/s, pressures +-1 bar).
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


# --------------------------------------------------------------------------------- YAML I/O
def gains_to_params(design: Design, gains: Gains, calibration: dict | None = None) -> dict:
    """ROS 2 parameter-file document for the estimator node."""
    cert = dict(gains.certificate)
    cert.pop("reasons", None)
    cert["config_hash"] = design_hash(design.plant_cfg, design.est)
    cert["sampled_lipschitz_scaled"] = sampled_lipschitz(design)
    cert["pbh_margin"] = float(design.analysis.pbh_margin)
    cert["format_version"] = GAINS_FORMAT_VERSION
    cert["scaling"] = {k: float(v) for k, v in design.est.scaling.items()}
    params = {
        "measured_outputs": list(design.est.measured_outputs),
        "faulty_sensors": list(design.est.faulty_sensors),
        "gains": {"K": [float(v) for v in gains.K.ravel()], "K_rows": int(gains.K.shape[0]),
                  "K_cols": int(gains.K.shape[1]),
                  "K_scaled": [float(v) for v in gains.K_scaled.ravel()]},
        "certificate": {k: (float(v) if isinstance(v, (np.floating,)) else v) for k, v in cert.items()},
    }
    if calibration:
        params["residual_gate"] = calibration
    return {"estimator": {"ros__parameters": params}}


def write_gains(path: str | Path, doc: dict, header: str = "") -> None:
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    Path(path).write_text(header + text)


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
    if (rows, cols) != (nb, p) or K.size != rows * cols:
        raise GainsError(f"{where}: gain K has shape ({rows}, {cols}) with {K.size} values, expected ({nb}, {p})")
    if not np.all(np.isfinite(K)):
        raise GainsError(f"{where}: gain K contains NaN or inf")
    K = K.reshape(rows, cols)
    Tx = np.diag(design.sxbar)
    Ks = np.linalg.solve(Tx, K @ np.diag(design.sy))
    N = np.linalg.solve(Tx, design.aug.Aobs @ Tx) - Ks @ (np.diag(1.0 / design.sy) @ design.aug.Cbar @ Tx)
    rho_n = float(np.max(np.abs(np.linalg.eigvals(N))))
    if not rho_n < 1.0 or abs(rho_n - float(cert.get("rho_N", -1))) > 1e-6:
        raise GainsError(f"{where}: gain K gives rho(N) = {rho_n:.9f}, certificate says "
                         f"{cert.get('rho_N')}: the file was edited; regenerate it")
    out = dict(sec)
    out["K"] = K
    return out
