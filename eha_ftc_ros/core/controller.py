"""Reference generator, position control *through pressure*, and fault compensation.

Pressure mode (the paper's configuration, Fig. 2).  The load spring makes the piston position
a function of the load force, so a force (load-pressure) reference is made from the position
reference with the controller's plant model, and the loop closes on measured -- or compensated
-- chamber pressures only (Eq. 37, P_load = A_h P_h - A_r P_r):

    F_ref  = m a_r + B_v v_r + F_c tanh(v_r / v_s) + K_sp x_r + F_0
    F_meas = A_h P_h,c - A_r P_r,c,     P_c = P - alpha fhat   (compensation, FTC on)
    e      = F_ref - F_meas,            e_f <- e_f + (1 - exp(-w_f T)) (e - e_f)
    omega  = [A_h v_r + C_i (P_h,ref - P_a) + V_h(x_r) / beta * dP_h,ref/dt] / mu_p
             + k_p min(1, V_h(x_r) / V_h(0)) e + k_lp e_f

The unfiltered k_p e damps the hydraulic resonance (it acts like a leakage); the low-passed
k_lp e_f gives the low-frequency force (hence position) stiffness without exciting it.  k_p is
scheduled down with the head-chamber volume: near the retracted end the chamber is up to 3x
stiffer and the unscheduled loop went unstable at x <= -26 mm (-27 mm nominal, -26 mm with
beta + 10 %).
Position mode (for comparison): omega = A_h (v_r + k_x (x_r - x_meas)) / mu_p + k_p e.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import ConfigError, PlantParams, read_ros_params, yaml_float_hint

MODES = ("pressure", "position")


@dataclass(frozen=True)
class ReferenceParams:
    """x_ref(t) = offset + amplitude sin(frequency t) (paper Eq. 38, scaled to the stroke)."""

    amplitude_m: float = 0.02
    frequency_rad_s: float = 1.25
    offset_m: float = 0.0

    def __post_init__(self) -> None:
        for k in ("amplitude_m", "frequency_rad_s", "offset_m"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"reference.{k} must be a finite number, got {v!r}{yaml_float_hint(v)}")
        if abs(self.offset_m) + abs(self.amplitude_m) > 0.03:
            raise ConfigError("reference: |offset_m| + |amplitude_m| must stay within the 30 mm half stroke")

    def at(self, t: float) -> tuple[float, float, float, float]:
        """(x, v, a, jerk) of the reference at time t."""
        w, A = self.frequency_rad_s, self.amplitude_m
        s, c = math.sin(w * t), math.cos(w * t)
        return self.offset_m + A * s, A * w * c, -A * w * w * s, -A * w ** 3 * c


@dataclass(frozen=True)
class ControllerParams:
    mode: str = "pressure"
    ftc_enabled: bool = True
    force_p_rad_s_per_n: float = 0.1
    force_lowpass_gain_rad_s_per_n: float = 5.0
    force_lowpass_cutoff_rad_s: float = 5.0
    position_p_per_s: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"controller.mode must be one of {MODES}, got {self.mode!r}")
        if not isinstance(self.ftc_enabled, bool):
            raise ConfigError(f"controller.ftc_enabled must be true or false, got {self.ftc_enabled!r}")
        for k in ("force_p_rad_s_per_n", "force_lowpass_gain_rad_s_per_n", "force_lowpass_cutoff_rad_s",
                  "position_p_per_s"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"controller.{k} must be a finite number >= 0, got {v!r}")


def load_controller_config(path) -> tuple[ControllerParams, ReferenceParams]:
    sec = read_ros_params(path, "controller")
    try:
        ref = ReferenceParams(**sec.get("reference", {}))
        gains = dict(sec.get("gains", {}))
        return ControllerParams(mode=sec.get("mode", "pressure"), ftc_enabled=sec.get("ftc_enabled", True),
                                **gains), ref
    except TypeError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


class Controller:
    """One ``step`` per sample: measured sensors (+ fault estimates) -> pump speed (rad/s)."""

    def __init__(self, model: PlantParams, params: ControllerParams, reference: ReferenceParams,
                 sample_period_s: float, faulty_sensors=("rod_pressure",)):
        self.m = model
        self.params = params
        self.reference = reference
        self.T = float(sample_period_s)
        self.faulty_sensors = tuple(faulty_sensors)
        self._idx = [("position", "head_pressure", "rod_pressure").index(s) for s in self.faulty_sensors]
        self._a_f = 1.0 - math.exp(-params.force_lowpass_cutoff_rad_s * self.T)
        self.ftc_enabled = params.ftc_enabled
        m = model   # derived constants of the (frozen) model, once: they are properties computed per access
        self._Ah, self._Ar, self._Vh0 = m.area_head_m2, m.area_rod_m2, m.volume_head_mid_m3
        self.reset()

    def reset(self) -> None:
        self.e_filt = 0.0
        self.last = {}
        self._ff = None

    def force_reference(self, t: float) -> tuple[float, float, float]:
        """(F_ref, dF_ref/dt, x_ref, v_ref) from the reference and the controller's model."""
        m = self.m
        x, v, a, j = self.reference.at(t)
        th = math.tanh(v / m.friction_velocity_m_s)
        F = m.mass_kg * a + m.viscous_damping_n_s_per_m * v + m.coulomb_friction_n * th \
            + m.spring_stiffness_n_per_m * x + m.payload_force_n
        dF = m.mass_kg * j + m.viscous_damping_n_s_per_m * a \
            + m.coulomb_friction_n * (1 - th * th) * a / m.friction_velocity_m_s + m.spring_stiffness_n_per_m * v
        return F, dF, x, v

    def _feedforward(self, t: float) -> tuple:
        """The part of a step that depends on t alone: (t, F_ref, x_ref, v_ref, q_ff / D_p, k_p)."""
        m, Ah, Ar = self.m, self._Ah, self._Ar
        F_ref, dF_ref, x_r, v_r = self.force_reference(t)
        ph_ref = (F_ref + Ar * m.accumulator_pressure_pa) / Ah
        vh = self._Vh0 + Ah * x_r
        q_ff = Ah * v_r + m.leakage_coefficient_m3_per_s_pa * (ph_ref - m.accumulator_pressure_pa) \
            + vh / m.bulk_modulus_pa * dF_ref / Ah
        # the pressure loop's gain is k_p mu beta A_h / V_h: where the head chamber is smaller than at
        # mid-stroke, lower k_p so that the loop gain (and the 120+ Hz mode's damping) stays that of mid-stroke
        kp = self.params.force_p_rad_s_per_n * min(1.0, max(vh, 0.0) / self._Vh0)
        return t, F_ref, x_r, v_r, q_ff / m.pump_displacement_m3_per_rad, kp

    def prepare(self, t: float) -> None:
        """Compute the measurement-free part of the step at ``t`` ahead (the node: right after it
        published the previous command, off the loop's critical path); ``step(t)`` uses it.  The
        same operations in the same order, so the same numbers as without it."""
        self._ff = self._feedforward(t)

    def step(self, t: float, y, fhat=None, alpha=None) -> float:
        """y = (position_m, head_pressure_pa, rod_pressure_pa) readings; fhat/alpha per faulty sensor."""
        if len(y) != 3:
            raise ValueError(f"controller needs 3 finite sensor readings, got {y!r}")
        yc = [float(y[0]), float(y[1]), float(y[2])]
        if not (math.isfinite(yc[0]) and math.isfinite(yc[1]) and math.isfinite(yc[2])):
            raise ValueError(f"controller needs 3 finite sensor readings, got {y!r}")
        if self.ftc_enabled and fhat is not None:
            for j, i in enumerate(self._idx):
                a = 1.0 if alpha is None else float(alpha[j])
                yc[i] = yc[i] - a * float(fhat[j])
        m = self.m
        Ah, Ar = self._Ah, self._Ar
        ff = self._ff
        if ff is None or ff[0] != t:
            ff = self._feedforward(t)
        _, F_ref, x_r, v_r, w_ff, kp = ff
        F_meas = Ah * yc[1] - Ar * yc[2]
        e = F_ref - F_meas
        self.e_filt += self._a_f * (e - self.e_filt)
        p = self.params
        if p.mode == "pressure":
            w = w_ff + kp * e + p.force_lowpass_gain_rad_s_per_n * self.e_filt
        else:
            q = Ah * (v_r + p.position_p_per_s * (x_r - yc[0]))
            w = q / m.pump_displacement_m3_per_rad + kp * e
        lim = m.pump_speed_limit_rad_s
        w = max(-lim, min(lim, w))
        self.last = {"force_ref_n": F_ref, "force_meas_n": F_meas, "x_ref_m": x_r, "v_ref_m_s": v_r,
                     "compensated": yc}
        return w
