"""Discrete model at the sample period and the augmented fault model (paper Eqs. 10-12).

The paper discretises with Euler (Eqs. 8-10); at T = 1 ms that is unstable for this plant
(stiff valve/compressibility mode, tau ~ 0.15 ms).  We use instead

* the exact sample map f_d(x, u) = x(t + T) of the nonlinear ODE with u held, computed with
  the plant's RK4 substeps (zeta = 0), and
* its Jacobian at a state, A_d = df_d/dx, B_d = df_d/du, D_d = df_d/dzeta (zero-order hold of the
  continuous Jacobians; equal to the Jacobian of f_d to the RK4 truncation error).

The sensor model is y = C x + F_s f + v with f the faults of the faultable channels (F_s selects
them) and v the measurement noise.  The fault is a random walk, f_{k+1} = f_k + w_k (its
intensity sets the fault-estimate bandwidth), so the augmented state xbar = [x; f] obeys

    xbar_{k+1} = [f_d(x_k, u_k); f_k] + [0; w_k],     y_k = Cbar xbar_k + v_k,   Cbar = [C  F_s]

with the frozen Jacobian Abar = diag(A_d, I_q).  (The paper's Eq. 12 makes the fault algebraic,
E = diag(I, 0); docs/method.md says why we give it dynamics.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .params import PlantParams, kernel_vector
from .plant import derivatives, equilibrium, rk4_step

SENSOR_NAMES = ("position", "head_pressure", "rod_pressure")
# state index read by each sensor
SENSOR_STATE_INDEX = {"position": 0, "head_pressure": 2, "rod_pressure": 3}
STATE_LABELS = ("position", "velocity", "head_pressure", "rod_pressure")


class DiscreteModel:
    """Exact nonlinear sample map of the plant (zeta = 0) and its linearisation."""

    def __init__(self, params: PlantParams, sample_period_s: float):
        self.params = params
        self.T = float(sample_period_s)
        self.nsub = int(params.substeps)
        self._p = kernel_vector(params)
        self._d0 = np.zeros(3)
        self._out = np.empty(4)

    def step(self, x: np.ndarray, u: float) -> np.ndarray:
        """f_d(x, u): the state one sample later with the pump speed u held."""
        out = np.empty(4)
        rk4_step(np.asarray(x, dtype=np.float64), float(u), 0.0, self.T, self.nsub, self._p, self._d0, out)
        return out

    def steady_input(self, x: np.ndarray) -> float:
        """Pump speed (rad/s) that holds dP_h/dt = 0 at state ``x`` (steady motion, or rest: the
        leakage make-up flow).  Used to linearise at a state the plant can sit on."""
        xd = np.empty(4)
        derivatives(np.asarray(x, dtype=np.float64), 0.0, 0.0, self._p, xd)
        p = self.params
        vh = max(p.volume_head_mid_m3 + p.area_head_m2 * float(x[0]), 1e-12)
        return float(-xd[2] * vh / p.bulk_modulus_pa / p.pump_displacement_m3_per_rad)

    def operating_point(self, position_m: float = 0.0, velocity_m_s: float = 0.0) -> tuple[np.ndarray, float]:
        """Steady state moving at ``velocity_m_s`` through ``position_m`` and the pump speed that holds it."""
        x0 = equilibrium(self.params, position_m, velocity_m_s)
        return x0, self.steady_input(x0)

    def continuous_jacobians(self, x0: np.ndarray, u0: float, scale: np.ndarray):
        """A = df/dx, B = df/du, D = df/dzeta of Eq. (7) by central differences."""
        f = np.empty(4)
        g = np.empty(4)
        A = np.zeros((4, 4))
        for i in range(4):
            h = 1e-6 * scale[i]
            xp = x0.copy()
            xm = x0.copy()
            xp[i] += h
            xm[i] -= h
            derivatives(xp, u0, 0.0, self._p, f)
            derivatives(xm, u0, 0.0, self._p, g)
            A[:, i] = (f - g) / (2 * h)
        derivatives(x0, u0 + 1e-3, 0.0, self._p, f)
        derivatives(x0, u0 - 1e-3, 0.0, self._p, g)
        B = (f - g) / 2e-3
        derivatives(x0, u0, 1e-3, self._p, f)
        derivatives(x0, u0, -1e-3, self._p, g)
        D = (f - g) / 2e-3
        return A, B, D

    def linearize(self, x0: np.ndarray, u0: float, scale: np.ndarray):
        """(A_d, B_d, D_d): exact zero-order-hold discretisation of the Jacobians at (x0, u0).

        Equals the Jacobian of the sample map f_d to the RK4 truncation error (checked in tests).
        """
        A, B, D = self.continuous_jacobians(x0, u0, scale)
        M = np.zeros((6, 6))
        M[:4, :4] = A
        M[:4, 4] = B
        M[:4, 5] = D
        Md = sla.expm(M * self.T)
        return Md[:4, :4], Md[:4, 4], Md[:4, 5]


@dataclass(frozen=True)
class SensorConfig:
    """Which sensors the estimator reads and which of them may be faulty."""

    measured: tuple[str, ...]
    faulty: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in self.measured + self.faulty:
            if name not in SENSOR_NAMES:
                raise ValueError(f"unknown sensor {name!r}; known sensors: {', '.join(SENSOR_NAMES)}")
        if len(set(self.measured)) != len(self.measured) or len(set(self.faulty)) != len(self.faulty):
            raise ValueError("a sensor is listed twice in measured_outputs or faulty_sensors")
        if not self.measured:
            raise ValueError("measured_outputs is empty: the estimator needs at least one sensor")
        missing = [f for f in self.faulty if f not in self.measured]
        if missing:
            raise ValueError(f"faulty sensor(s) {missing} are not in measured_outputs {list(self.measured)}")
        if not self.faulty:
            raise ValueError("faulty_sensors is empty: there is no fault to estimate")

    @property
    def C(self) -> np.ndarray:
        C = np.zeros((len(self.measured), 4))
        for i, name in enumerate(self.measured):
            C[i, SENSOR_STATE_INDEX[name]] = 1.0
        return C

    @property
    def Fs(self) -> np.ndarray:
        F = np.zeros((len(self.measured), len(self.faulty)))
        for j, name in enumerate(self.faulty):
            F[self.measured.index(name), j] = 1.0
        return F


@dataclass
class AugmentedSystem:
    """The augmented fault model linearised at one state (module docstring).

    ``Abar`` = diag(A_d, I_q) (n+q, n+q), ``Cbar`` = [C F_s] (p, n+q), ``Bbar``/``Dbar`` = [B_d; 0] /
    [D_d; 0] (n+q,).  Physical units (m, m/s, Pa; fault in sensor units).
    """

    Abar: np.ndarray
    Bbar: np.ndarray
    Dbar: np.ndarray
    Cbar: np.ndarray

    @property
    def n_aug(self) -> int:
        return self.Abar.shape[0]


def augment(A_d: np.ndarray, B_d: np.ndarray, D_d: np.ndarray, sensors: SensorConfig) -> AugmentedSystem:
    """The augmented random-walk fault model of a sensor configuration at one linearisation."""
    n, q = 4, len(sensors.faulty)
    Abar = np.eye(n + q)
    Abar[:n, :n] = A_d
    Bbar = np.concatenate([B_d, np.zeros(q)])
    Dbar = np.concatenate([D_d, np.zeros(q)])
    Cbar = np.hstack([sensors.C, sensors.Fs])
    return AugmentedSystem(Abar=Abar, Bbar=Bbar, Dbar=Dbar, Cbar=Cbar)


def scaling_vectors(scale: dict, sensors: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal physical scales of xbar = [x; f] and of y, from the estimator's ``scaling``."""
    sx = np.array([scale["position_m"], scale["velocity_m_s"], scale["head_pressure_pa"],
                   scale["rod_pressure_pa"]], dtype=float)
    y_scale = {"position": scale["position_m"], "head_pressure": scale["head_pressure_pa"],
               "rod_pressure": scale["rod_pressure_pa"]}
    f_scale = {"position": scale.get("position_fault_m", scale["position_m"]),
               "head_pressure": scale["fault_pa"], "rod_pressure": scale["fault_pa"]}
    sxbar = np.concatenate([sx, [f_scale[s] for s in sensors.faulty]])
    sy = np.array([y_scale[s] for s in sensors.measured])
    return sxbar, sy
