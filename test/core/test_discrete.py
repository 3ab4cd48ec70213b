import numpy as np

from eha_ftc_ros.core.discrete import DiscreteModel, SensorConfig, augment
from eha_ftc_ros.core.estimator import ResidualGate, ResidualGateParams

SCALE = np.array([0.02, 0.025, 1e5, 1e5])


def test_zoh_linearisation_equals_jacobian_of_sample_map(plant_cfg):
    m = DiscreteModel(plant_cfg.plant, plant_cfg.sample_period_s)
    x0, u0 = m.operating_point()
    Ad, Bd, _ = m.linearize(x0, u0, SCALE)
    J = np.zeros((4, 4))
    for i in range(4):
        h = np.zeros(4)
        h[i] = 1e-5 * SCALE[i]
        J[:, i] = (m.step(x0 + h, u0) - m.step(x0 - h, u0)) / (2 * h[i])
    # compare in scaled coordinates (rows and columns of very different units)
    Js, As = J * SCALE / SCALE[:, None], Ad * SCALE / SCALE[:, None]
    assert np.max(np.abs(Js - As)) < 1e-4
    jb = (m.step(x0, u0 + 1e-2) - m.step(x0, u0 - 1e-2)) / 2e-2
    assert np.allclose(jb / SCALE, Bd / SCALE, atol=1e-6)
    # the operating point is a fixed point of the sample map (pump feeds the leakage)
    assert np.allclose((m.step(x0, u0) - x0) / SCALE, 0, atol=1e-9)


def test_random_walk_augmentation():
    s = SensorConfig(("head_pressure", "rod_pressure"), ("rod_pressure",))
    Ad = np.arange(16.0).reshape(4, 4)
    aug = augment(Ad, np.ones(4), np.ones(4), s)
    assert np.array_equal(aug.Abar[:4, :4], Ad) and aug.Abar[4, 4] == 1.0
    assert not aug.Abar[4, :4].any() and not aug.Abar[:4, 4].any()     # the fault is a random walk
    # y = C x + F_s f: the rod reading carries the fault, the head reading does not
    xb = np.array([0.01, 0.02, 8e5, 3e5, 6e3])
    assert np.allclose(aug.Cbar @ xb, [8e5, 3e5 + 6e3])


def test_steady_input_holds_steady_motion(plant_cfg):
    m = DiscreteModel(plant_cfg.plant, plant_cfg.sample_period_s)
    x0, u0 = m.operating_point(0.01, 0.03)
    x1 = m.step(x0, u0)
    # moving at 30 mm/s the piston advances v T and the pressures hold (to the volume change)
    assert abs(x1[0] - x0[0] - 0.03 * plant_cfg.sample_period_s) < 1e-8
    assert abs(x1[2] - x0[2]) < 30.0 and abs(x1[3] - x0[3]) < 30.0


def test_residual_gate_ramp_and_arming():
    g = ResidualGate(ResidualGateParams([50.0], [100.0], 0.005, 0.2, arm_after_s=0.01, baseline_window_s=0.005), 0.001)
    for _ in range(10):                       # not armed yet: alpha stays 0 whatever r is
        assert g.step(np.array([1e4]))[0] == 0.0
    for _ in range(200):
        a = g.step(np.array([75.0]))
    assert abs(g.level[0] - 75.0) < 1e-6 and abs(a[0] - 0.5) < 1e-6
    for _ in range(200):
        a = g.step(np.array([1e4]))
    assert a[0] == 1.0 and g.detected[0]
