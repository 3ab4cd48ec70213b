import math

import numpy as np
from scipy.integrate import solve_ivp

from eha_ftc_ros.core.params import kernel_vector
from eha_ftc_ros.core.plant import Plant, derivatives, equilibrium


def test_equilibrium_balances_forces_and_flows(plant_cfg):
    p = plant_cfg.plant
    x = equilibrium(p, 0.01, 0.02)
    out = np.empty(4)
    # the pump speed that holds it is part of the solution; check the force balance directly
    f = p.area_head_m2 * x[2] - p.area_rod_m2 * x[3]
    want = (p.spring_stiffness_n_per_m * 0.01 + p.payload_force_n + p.viscous_damping_n_s_per_m * 0.02
            + p.coulomb_friction_n * math.tanh(0.02 / p.friction_velocity_m_s))
    assert abs(f - want) < 1e-6
    # rod side sits below the accumulator by the make-up flow through the open check valve
    dp = (p.area_head_m2 - p.area_rod_m2) * 0.02 / p.check_valve_conductance_m3_per_s_pa
    assert abs((p.accumulator_pressure_pa - x[3]) - dp) < 0.02 * dp
    derivatives(equilibrium(p), 0.0, 0.0, kernel_vector(p), out)
    assert abs(out[1]) < 1e-9


def test_rk4_matches_solve_ivp_over_one_second(plant_cfg):
    p = plant_cfg.plant
    T = plant_cfg.sample_period_s
    plant = Plant(p, T, x0=equilibrium(p, 0.0, 0.0), with_disturbance=False)
    pv = kernel_vector(p)
    out = np.empty(4)
    x = plant.x.copy()
    worst, travel = 0.0, 0.0
    for k in range(1000):
        u = 60.0 * math.sin(2 * math.pi * k * T)      # a pump sweep through the valve regimes
        plant.step(u)

        def f(t, s):
            derivatives(s, u, 0.0, pv, out)
            return out.copy()
        x = solve_ivp(f, (0, T), x, method="DOP853", rtol=1e-10, atol=[1e-13, 1e-12, 1e-5, 1e-5]).y[:, -1]
        worst = max(worst, abs(x[0] - plant.x[0]))
        travel = max(travel, abs(plant.x[0]))
    assert worst < 1e-9          # well under the 1 um acceptance bound
    assert travel > 1e-3         # and the piston did move (mm)


def test_pump_speed_limit_and_nan_rejected(plant_cfg):
    p = plant_cfg.plant
    a = Plant(p, plant_cfg.sample_period_s)
    b = Plant(p, plant_cfg.sample_period_s)
    a.step(1e4)
    b.step(p.pump_speed_limit_rad_s)
    assert np.array_equal(a.x, b.x)
    try:
        a.step(float("nan"))
    except ValueError as exc:
        assert "finite" in str(exc)
    else:
        raise AssertionError("NaN command accepted")


def test_euler_is_unstable_but_sample_map_is_not(plant_cfg):
    """NOTES: Euler at 1 ms is unstable for this plant; the exact map is stable."""
    from eha_ftc_ros.core.discrete import DiscreteModel
    m = DiscreteModel(plant_cfg.plant, plant_cfg.sample_period_s)
    x0, u0 = m.operating_point()
    A, B, D = m.continuous_jacobians(x0, u0, np.array([0.02, 0.025, 1e5, 1e5]))
    euler = np.eye(4) + plant_cfg.sample_period_s * A
    assert np.max(np.abs(np.linalg.eigvals(euler))) > 1.5
    Ad, _, _ = m.linearize(x0, u0, np.array([0.02, 0.025, 1e5, 1e5]))
    assert np.max(np.abs(np.linalg.eigvals(Ad))) < 1.0
