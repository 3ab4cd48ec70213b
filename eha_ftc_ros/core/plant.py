"""Nonlinear EHA plant, paper Eqs. (1)-(6), and its sample-period integrator.

State x = [x_p (m), v (m/s), P_h (Pa), P_r (Pa)], input u = pump speed omega (rad/s),
unknown input zeta (N).  Continuous model (signs as in Eqs. 3-4; Eq. 6 prints +A_h X2,
a typo, see docs/method.md):

    m v'   = A_h P_h - A_r P_r - B_v v - F_frc(v) - K_sp x_p - F_0 - zeta          (1, 2)
    P_h'   = beta / (V_ch + A_h x_p)  (Q_pump + Q_1v - Q_3v - Q_i - A_h v)          (3)
    P_r'   = beta / (V_cr - A_r x_p)  (-Q_pump + Q_2v - Q_4v + Q_i + A_r v)         (4)
    Q_pump = mu_p sat(omega)                                                        (5)

Q_1v, Q_2v: pilot-operated check valves from the accumulator, Q_3v, Q_4v: relief valves,
Q_i: internal leakage head -> rod.  The input is held over a sample (zero-order hold) and the
ODE is integrated with fixed RK4 substeps; the kernels are compiled with numba.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .params import PlantParams, kernel_vector

STATE_NAMES = ("position_m", "velocity_m_s", "head_pressure_pa", "rod_pressure_pa")
N_STATE = 4

# indices into the kernel parameter vector (params.KERNEL_FIELDS)
_AH, _AR, _VH, _VR, _M, _B, _FC, _VS, _K, _F0, _BETA, _MU, _WMAX, _PACC, _KCV, _DPC, \
    _PPIL, _DPPIL, _PREL, _KREL, _CL, _VDEAD = range(22)


@numba.njit(cache=True, fastmath=False)
def _clip01(a):
    return 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)


@numba.njit(cache=True)
def valve_flows(ph, pr, p):
    """Flows (m^3/s) into the head and rod chambers from valves and leakage (Q_13i, Q_24i)."""
    pacc = p[_PACC]
    open_h = _clip01(max((pacc - ph) / p[_DPC], (pr - p[_PPIL]) / p[_DPPIL]))
    open_r = _clip01(max((pacc - pr) / p[_DPC], (ph - p[_PPIL]) / p[_DPPIL]))
    q1 = p[_KCV] * open_h * (pacc - ph)
    q2 = p[_KCV] * open_r * (pacc - pr)
    q3 = p[_KREL] * max(ph - p[_PREL], 0.0)
    q4 = p[_KREL] * max(pr - p[_PREL], 0.0)
    qi = p[_CL] * (ph - pr)
    return q1 - q3 - qi, q2 - q4 + qi


@numba.njit(cache=True)
def derivatives(x, omega, zeta, p, out):
    """Right-hand side of Eq. (6) (with the signs of Eqs. 3-4) into ``out``."""
    xp = x[0]
    v = x[1]
    ph = x[2]
    pr = x[3]
    w = omega
    if w > p[_WMAX]:
        w = p[_WMAX]
    elif w < -p[_WMAX]:
        w = -p[_WMAX]
    q = p[_MU] * w
    # chamber volumes never shrink below a fifth of the dead volume (end-stop guard)
    vh = max(p[_VH] + p[_AH] * xp, 0.2 * p[_VDEAD])
    vr = max(p[_VR] - p[_AR] * xp, 0.2 * p[_VDEAD])
    q13, q24 = valve_flows(ph, pr, p)
    ffr = p[_FC] * math.tanh(v / p[_VS])
    out[0] = v
    out[1] = (p[_AH] * ph - p[_AR] * pr - p[_B] * v - ffr - p[_K] * xp - p[_F0] - zeta) / p[_M]
    out[2] = p[_BETA] / vh * (q + q13 - p[_AH] * v)
    out[3] = p[_BETA] / vr * (-q + q24 + p[_AR] * v)


@numba.njit(cache=True)
def disturbance(t, d):
    """zeta(t) = bias + amplitude sin(2 pi f t), with d = [bias, amplitude, frequency]."""
    return d[0] + d[1] * math.sin(2.0 * math.pi * d[2] * t)


@numba.njit(cache=True)
def rk4_step(x, omega, t0, T, nsub, p, d, out):
    """Advance ``x`` over one sample [t0, t0 + T] with ``nsub`` RK4 substeps, omega held."""
    h = T / nsub
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    xt = np.empty(4)
    for i in range(4):
        out[i] = x[i]
    t = t0
    for _ in range(nsub):
        z0 = disturbance(t, d)
        zm = disturbance(t + 0.5 * h, d)
        z1 = disturbance(t + h, d)
        derivatives(out, omega, z0, p, k1)
        for i in range(4):
            xt[i] = out[i] + 0.5 * h * k1[i]
        derivatives(xt, omega, zm, p, k2)
        for i in range(4):
            xt[i] = out[i] + 0.5 * h * k2[i]
        derivatives(xt, omega, zm, p, k3)
        for i in range(4):
            xt[i] = out[i] + h * k3[i]
        derivatives(xt, omega, z1, p, k4)
        for i in range(4):
            out[i] = out[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        t += h


class Plant:
    """The simulated EHA: ``step(omega)`` advances one sample period and returns the state.

    State is explicit (``x``, ``t``) so that a node or the offline loop can own it.
    """

    def __init__(self, params: PlantParams, sample_period_s: float, x0=None, with_disturbance=True):
        self.params = params
        self.sample_period_s = float(sample_period_s)
        self._p = kernel_vector(params)
        self._d = np.array([params.disturbance_bias_n, params.disturbance_amplitude_n,
                            params.disturbance_frequency_hz]) if with_disturbance else np.zeros(3)
        self.x = np.array(equilibrium(params) if x0 is None else x0, dtype=np.float64)
        self.t = 0.0
        self.k = 0
        self._out = np.empty(4)

    def step(self, omega_rad_s: float) -> np.ndarray:
        if not math.isfinite(omega_rad_s):
            raise ValueError(f"pump command must be finite, got {omega_rad_s!r}")
        rk4_step(self.x, float(omega_rad_s), self.t, self.sample_period_s, self.params.substeps,
                 self._p, self._d, self._out)
        self.x[:] = self._out
        self.k += 1
        self.t = self.k * self.sample_period_s
        return self.x

    def disturbance_n(self, t: float) -> float:
        return float(disturbance(t, self._d))

    def load_force_n(self) -> float:
        p = self.params
        return p.area_head_m2 * self.x[2] - p.area_rod_m2 * self.x[3]


def equilibrium(params: PlantParams, position_m: float = 0.0, velocity_m_s: float = 0.0) -> np.ndarray:
    """Steady state at ``position_m`` moving at constant ``velocity_m_s`` (zeta = 0).

    Unknowns P_h, P_r and the pump speed omega solve dv/dt = dP_h/dt = dP_r/dt = 0 on the full
    valve model (scipy fsolve).  At rest the rod side sits near the accumulator pressure (its
    check valve is pilot-opened by the loaded head side) and the head side carries spring plus
    payload.  Used to start a run on the reference trajectory.
    """
    from scipy.optimize import fsolve

    p = kernel_vector(params)
    out = np.empty(4)
    ps = 1e5  # pressure scale for the root finder

    def res(z):
        x = np.array([position_m, velocity_m_s, z[0] * ps, z[1] * ps])
        derivatives(x, z[2], 0.0, p, out)
        # force (N) and chamber flow balances (cm^3/s at mid-stroke volumes)
        return [out[1] * params.mass_kg, out[2] * params.volume_head_mid_m3 / params.bulk_modulus_pa * 1e6,
                out[3] * params.volume_rod_mid_m3 / params.bulk_modulus_pa * 1e6]

    m = params
    f = (m.spring_stiffness_n_per_m * position_m + m.payload_force_n + m.viscous_damping_n_s_per_m * velocity_m_s
         + m.coulomb_friction_n * math.tanh(velocity_m_s / m.friction_velocity_m_s))
    ph0 = (f + m.area_rod_m2 * m.accumulator_pressure_pa) / m.area_head_m2
    w0 = m.area_head_m2 * velocity_m_s / m.pump_displacement_m3_per_rad
    sol, info, ier, msg = fsolve(res, [ph0 / ps, m.accumulator_pressure_pa / ps, w0], xtol=1e-13, full_output=True)
    if np.max(np.abs(res(sol))) > 1e-9:
        raise RuntimeError(f"no steady state at x = {position_m} m, v = {velocity_m_s} m/s: {msg}")
    return np.array([position_m, velocity_m_s, sol[0] * ps, sol[1] * ps])
