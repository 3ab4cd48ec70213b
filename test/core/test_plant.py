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


# --------------------------------------------------------------------------------------------
# physical limits: end stops, cavitation floor, relief, an integrator that stays finite (#9 item 4)
# --------------------------------------------------------------------------------------------
import json  # noqa: E402
import os  # noqa: E402

import pytest  # noqa: E402
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: the piston may press into a stop by at most this much (1e8 N/m stop: ~80 um at 8 kN)
CONTACT_MARGIN_M = 1e-3


def _pressure_margin(p):
    """Relief overshoot at full pump flow (Q_max / k_relief, ~3.8 bar) plus a factor 2."""
    return 2.0 * p.pump_displacement_m3_per_rad * p.pump_speed_limit_rad_s / p.relief_conductance_m3_per_s_pa


def _drive(p, T, commands_and_steps):
    """Run the core Plant through [(omega, n_steps), ...]; return worst |x|, min and max pressure."""
    plant = Plant(p, T)
    wx, pmin, pmax, contacts = 0.0, math.inf, -math.inf, set()
    for u, n in commands_and_steps:
        for _ in range(n):
            x = plant.step(u)
            assert np.all(np.isfinite(x)), (u, x)
            a = abs(x[0])
            if a > wx:
                wx = a
            lo, hi = min(x[2], x[3]), max(x[2], x[3])
            pmin, pmax = min(pmin, lo), max(pmax, hi)
        contacts.add(plant.contact)
    return wx, pmin, pmax, contacts


@pytest.mark.parametrize("omega", [300.0, -300.0, 100.0, -100.0])
def test_constant_pump_ends_at_the_end_stop_finite(plant_cfg, omega):
    """#9 item 4: a constant +-300 / +-100 rad/s for 1e5 steps went non-finite after 595-4799 steps."""
    p = plant_cfg.plant
    wx, pmin, pmax, contacts = _drive(p, plant_cfg.sample_period_s, [(omega, 100_000)])
    assert p.half_stroke_m < wx <= p.half_stroke_m + CONTACT_MARGIN_M      # it did reach the stop, and stopped
    assert contacts == {1 if omega > 0 else -1}
    assert pmin >= p.cavitation_pressure_pa
    assert p.relief_pressure_pa < pmax <= p.relief_pressure_pa + _pressure_margin(p)  # the relief valve holds


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@seed(9)
@given(st.lists(st.tuples(st.one_of(st.sampled_from([300.0, -300.0, 1e6, -1e6, 0.0]),
                                    st.floats(-1e4, 1e4, allow_nan=False)),
                          st.integers(1, 5000)), min_size=1, max_size=60))
def test_random_pump_commands_stay_within_physics(plant_cfg, segments):
    """Property: any bounded pump sequence (incl. beyond the speed limit) for 1e5 steps stays finite,
    within stroke + contact margin, with pressures in [cavitation floor, relief + margin]."""
    p = plant_cfg.plant
    total, segs, done, i = 100_000, [], 0, 0
    while done < total:                             # repeat the drawn pattern up to 1e5 steps
        u, n = segments[i % len(segments)]
        segs.append((u, min(n, total - done)))
        done += segs[-1][1]
        i += 1
    wx, pmin, pmax, _ = _drive(p, plant_cfg.sample_period_s, segs)
    figs = _FIGS.setdefault("worst", {"steps": 0, "examples": 0, "worst_abs_position_m": 0.0,
                                      "min_pressure_pa": math.inf, "max_pressure_pa": -math.inf})
    figs["steps"] += total
    figs["examples"] += 1
    figs["worst_abs_position_m"] = max(figs["worst_abs_position_m"], wx)
    figs["min_pressure_pa"] = min(figs["min_pressure_pa"], pmin)
    figs["max_pressure_pa"] = max(figs["max_pressure_pa"], pmax)
    print("plant property figures:", json.dumps(figs))
    if os.environ.get("EHA_PLANT_FIGURES"):
        with open(os.environ["EHA_PLANT_FIGURES"], "w") as fh:
            json.dump(figs, fh)
    assert wx <= p.half_stroke_m + CONTACT_MARGIN_M
    assert pmin >= p.cavitation_pressure_pa
    assert pmax <= p.relief_pressure_pa + _pressure_margin(p)


_FIGS: dict = {}


def test_contact_force_pushes_only_beyond_the_stroke(plant_cfg):
    from eha_ftc_ros.core.plant import contact_force
    p = plant_cfg.plant
    pv = kernel_vector(p)
    xs = p.half_stroke_m
    assert contact_force(xs - 1e-6, 1.0, pv) == 0.0 and contact_force(-xs + 1e-6, -1.0, pv) == 0.0
    assert contact_force(xs + 1e-4, 0.0, pv) == pytest.approx(-p.end_stop_stiffness_n_per_m * 1e-4)
    assert contact_force(-xs - 1e-4, 0.0, pv) == pytest.approx(p.end_stop_stiffness_n_per_m * 1e-4)
    # leaving the stop fast: the damper would pull, the contact does not (no sticking)
    assert contact_force(xs + 1e-6, -10.0, pv) == 0.0
    assert contact_force(-xs - 1e-6, 10.0, pv) == 0.0


def test_cavitation_floor_holds_a_drained_chamber(plant_cfg):
    """Pump out of the rod side with the piston blocked at the stop: P_r sits at the floor, not below."""
    p = plant_cfg.plant.replace(check_valve_conductance_m3_per_s_pa=0.0)   # no make-up flow from the accumulator
    plant = Plant(p, plant_cfg.sample_period_s)
    out = np.empty(4)
    x = np.array([0.0, 0.0, 5e5, p.cavitation_pressure_pa])
    derivatives(x, 300.0, 0.0, kernel_vector(p), out)       # the pump drains the rod side
    assert out[3] == 0.0
    x[3] = 2.0 * p.cavitation_pressure_pa
    derivatives(x, 300.0, 0.0, kernel_vector(p), out)       # above the floor it does fall
    assert out[3] < 0.0
    plant.x[:] = x
    low = math.inf
    for _ in range(300):
        plant.step(300.0)
        low = min(low, plant.x[3])
    assert low == p.cavitation_pressure_pa                  # it reached the floor and stayed on it


def test_stuck_head_pressure_fault_ends_at_the_end_stop():
    """#9 item 4: a stuck head_pressure sensor drove the true piston to -56 mm; now the stop holds it."""
    from eha_ftc_ros.core.simulate import Scenario, load_setup, run
    doc = {"name": "stuck_head", "duration_s": 6.0, "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
           "faults": [{"kind": "stuck", "sensor": "head_pressure", "onset_s": 1.0}], "windows_s": [[0.0, 6.0]]}
    setup = load_setup(Scenario.from_dict(doc))
    log = run(setup, ftc=False)
    hs = setup.true_plant.half_stroke_m
    assert np.all(np.isfinite(log.x))
    assert np.max(np.abs(log.x[:, 0])) > hs                      # it does run into a stop ...
    assert np.max(np.abs(log.x[:, 0])) <= hs + CONTACT_MARGIN_M  # ... and the stop holds it
