"""Discrete model at the sample period and the augmented descriptor system (Eqs. 10-12).

The paper discretises with Euler (Eqs. 8-10); at T = 1 ms that is unstable for this plant
(stiff valve/compressibility mode, tau ~ 0.15 ms).  We use instead

* the exact sample map f_d(x, u) = x(t + T) of the nonlinear ODE with u held, computed with
  the plant's RK4 substeps (zeta = 0), and
* its Jacobian at the operating point, A_d = df_d/dx, B_d = df_d/du, D_d = df_d/dzeta,

and split f_d(x, u) = A_d x + B_d u + Phi(x, u) as in Eq. (10).  The sensor model is
y = C x + F_s f with f the faults of the faultable channels (F_s selects them).  With the
augmented state xbar = [x; f] (Eq. 12), E = diag(I_4, 0), Cbar = [C  F_s].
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

    def operating_point(self, position_m: float = 0.0) -> tuple[np.ndarray, float]:
        """Rest state at ``position_m`` and the pump speed that holds it (it feeds the leakage)."""
        x0 = equilibrium(self.params, position_m)
        xd = np.empty(4)
        derivatives(x0, 0.0, 0.0, self._p, xd)
        # head-side flow deficit at rest (leakage) / pump gain -> holding speed
        u0 = -xd[2] * max(self.params.volume_head_mid_m3 + self.params.area_head_m2 * position_m,
                          1e-12) / self.params.bulk_modulus_pa / self.params.pump_displacement_m3_per_rad
        return x0, float(u0)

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
    """Augmented descriptor system (Eq. 12) and the matrices of the observer error dynamics.

    xbar = [x; f],  E xbar_{k+1} = Abar xbar_k + Bbar u_k + Phibar + Dbar zeta_k,  y = Cbar xbar.
    With Lbar = [0; F_s^T], S = E + Lbar Cbar is invertible and S^-1 E xbar_{k+1} is known from
    the model, so the observer error obeys e_{k+1} = (S^-1 Abar0 - K Cbar) e_k + S^-1 [dPhi; 0] + ...
    """

    E: np.ndarray
    Abar0: np.ndarray   # diag(A_d, 0)
    Bbar: np.ndarray
    Dbar: np.ndarray
    Cbar: np.ndarray
    Sinv: np.ndarray
    G: np.ndarray       # S^-1 Lbar: xbar = eta + G y
    Hphi: np.ndarray    # S^-1 [I_4; 0]: how a model error dPhi enters the error dynamics

    @property
    def Aobs(self) -> np.ndarray:
        """S^-1 Abar0: the error dynamics with K = 0."""
        return self.Sinv @ self.Abar0


def augment(A_d: np.ndarray, B_d: np.ndarray, D_d: np.ndarray, sensors: SensorConfig) -> AugmentedSystem:
    """Build the augmented descriptor system of Eq. (12) for a sensor configuration."""
    n, q = 4, len(sensors.faulty)
    C, Fs = sensors.C, sensors.Fs
    nb = n + q
    E = np.zeros((nb, nb))
    E[:n, :n] = np.eye(n)
    Abar0 = np.zeros((nb, nb))
    Abar0[:n, :n] = A_d
    Bbar = np.concatenate([B_d, np.zeros(q)])
    Dbar = np.concatenate([D_d, np.zeros(q)])
    Cbar = np.hstack([C, Fs])
    Lbar = np.vstack([np.zeros((n, C.shape[0])), Fs.T])
    S = E + Lbar @ Cbar
    Sinv = np.linalg.inv(S)
    G = Sinv @ Lbar
    Hphi = Sinv @ np.vstack([np.eye(n), np.zeros((q, n))])
    return AugmentedSystem(E=E, Abar0=Abar0, Bbar=Bbar, Dbar=Dbar, Cbar=Cbar, Sinv=Sinv, G=G, Hphi=Hphi)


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
