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

Physical limits (docs/model.md): mechanical end stops at +-half_stroke (a spring-damper contact
force that only pushes), the cavitation floor (a chamber cannot be drained below
cavitation_pressure_pa: its pressure rate is cut there and the state is held at the floor), the
relief valves.  A substep whose local stiffness estimate (``stiffness``) is beyond RK4's
stability region is split into shorter steps, so that no bounded input can make the integrator
produce NaN or inf; in the paper's operating range no substep is split.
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
    _PPIL, _DPPIL, _PREL, _KREL, _CL, _VDEAD, _XS, _KC, _CC, _PCAV = range(26)

#: a substep is split when h * stiffness exceeds this (RK4's real-axis stability limit is 2.785)
SPLIT_ABOVE = 2.5
#: ... into pieces with h * stiffness <= this
SPLIT_TARGET = 1.0
#: at most this many pieces per substep (the stiffness bound is conservative; ~1e6/s needs ~100)
MAX_SPLIT = 4096
#: numerical guard only: pressures are clipped to this multiple of the relief pressure (the relief
#: valves hold them ~4 bar above cracking at full pump flow; the guard is never reached in tests)
PRESSURE_GUARD_FACTOR = 10.0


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
    out[1] = (p[_AH] * ph - p[_AR] * pr - p[_B] * v - ffr - p[_K] * xp - p[_F0] - zeta
              + contact_force(xp, v, p)) / p[_M]
    dph = p[_BETA] / vh * (q + q13 - p[_AH] * v)
    dpr = p[_BETA] / vr * (-q + q24 + p[_AR] * v)
    # cavitation floor: a chamber at the floor cannot be drained further (vapour fills the volume)
    if ph <= p[_PCAV] and dph < 0.0:
        dph = 0.0
    if pr <= p[_PCAV] and dpr < 0.0:
        dpr = 0.0
    out[2] = dph
    out[3] = dpr


@numba.njit(cache=True)
def contact_force(xp, v, p):
    """End-stop force (N) on the piston: k pen + c v beyond +-half_stroke, pushing only (no sticking)."""
    xs = p[_XS]
    if xp > xs:
        f = -(p[_KC] * (xp - xs) + p[_CC] * v)
        return f if f < 0.0 else 0.0
    if xp < -xs:
        f = p[_KC] * (-xs - xp) - p[_CC] * v
        return f if f > 0.0 else 0.0
    return 0.0


@numba.njit(cache=True)
def _valve_slopes(pa, pb, p):
    """|dQ/dP_own|, |dQ/dP_other| (m^3/(s Pa)) of one chamber's valve + leakage flow, chamber at pa."""
    pacc = p[_PACC]
    a_own = (pacc - pa) / p[_DPC]
    a_pil = (pb - p[_PPIL]) / p[_DPPIL]
    a = max(a_own, a_pil)
    g_own = p[_KCV] * _clip01(a) + p[_CL]
    g_oth = p[_CL]
    if pa > p[_PREL]:
        g_own += p[_KREL]
    if 0.0 < a < 1.0:
        if a_own >= a_pil:
            g_own += p[_KCV] * abs(pacc - pa) / p[_DPC]
        else:
            g_oth += p[_KCV] * abs(pacc - pa) / p[_DPPIL]
    return g_own, g_oth


@numba.njit(cache=True)
def stiffness(x, p):
    """Bound (1/s) on the magnitudes of the local Jacobian's eigenvalues at state ``x`` (4,).

    Max of: Gershgorin bound of the pressure block (valves, leakage, relief), the undamped
    mechanical frequency (hydraulic springs beta A^2 / V, load spring, end-stop contact) and the
    mechanical damping rate.  Used to split a substep whose h * stiffness leaves RK4's stable region.
    """
    xp = x[0]
    ph = x[2]
    pr = x[3]
    vh = max(p[_VH] + p[_AH] * xp, 0.2 * p[_VDEAD])
    vr = max(p[_VR] - p[_AR] * xp, 0.2 * p[_VDEAD])
    gh, ghr = _valve_slopes(ph, pr, p)
    gr, grh = _valve_slopes(pr, ph, p)
    lam = max(p[_BETA] / vh * (gh + ghr), p[_BETA] / vr * (gr + grh))
    k = p[_BETA] * (p[_AH] * p[_AH] / vh + p[_AR] * p[_AR] / vr) + p[_K]
    c = p[_B] + p[_FC] / p[_VS]
    if xp > p[_XS] or xp < -p[_XS]:
        k += p[_KC]
        c += p[_CC]
    return max(lam, math.sqrt(k / p[_M]), c / p[_M])


@numba.njit(cache=True)
def disturbance(t, d):
    """zeta(t) = bias + amplitude sin(2 pi f t), with d = [bias, amplitude, frequency]."""
    return d[0] + d[1] * math.sin(2.0 * math.pi * d[2] * t)


@numba.njit(cache=True)
def _rk4(out, omega, t, h, p, d, k1, k2, k3, k4, xt):
    """One classical RK4 step of length h from (t, out), in place; pressures kept >= the floor."""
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
    top = PRESSURE_GUARD_FACTOR * p[_PREL]
    for i in (2, 3):
        if out[i] < p[_PCAV]:
            out[i] = p[_PCAV]
        elif out[i] > top:
            out[i] = top


@numba.njit(cache=True)
def rk4_step(x, omega, t0, T, nsub, p, d, out):
    """Advance ``x`` (4,) over one sample [t0, t0 + T] (s) with ``nsub`` RK4 substeps, omega
    (rad/s) held; result into ``out`` (4,).  A substep with h * stiffness > SPLIT_ABOVE is split
    into up to MAX_SPLIT equal pieces (h * stiffness <= SPLIT_TARGET each)."""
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
        hs = h * stiffness(out, p)
        if hs <= SPLIT_ABOVE:
            _rk4(out, omega, t, h, p, d, k1, k2, k3, k4, xt)
        else:
            m = min(int(math.ceil(hs / SPLIT_TARGET)), MAX_SPLIT)
            hm = h / m
            for j in range(m):
                _rk4(out, omega, t + j * hm, hm, p, d, k1, k2, k3, k4, xt)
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

    @property
    def contact(self) -> int:
        """End-stop contact: +1 beyond +half_stroke, -1 beyond -half_stroke, 0 inside the stroke."""
        xs = self.params.half_stroke_m
        return 1 if self.x[0] > xs else (-1 if self.x[0] < -xs else 0)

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
