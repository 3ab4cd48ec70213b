"""Tests of eha_ftc_ros.core.sensors: noise, quantisation, determinism, validation."""
import math

import numpy as np
import pytest

from eha_ftc_ros.core.faults import SENSOR_NAMES
from eha_ftc_ros.core.sensors import SensorNoise, SensorSuite

TRUTH = (0.0123, 2.5e5, 3.1e5)  # position (m), head and rod pressure (Pa)


def readings(suite, n, truth=TRUTH):
    return np.array([suite.measure(*truth) for _ in range(n)])


def test_ideal_suite_returns_truth_exactly():
    s = SensorSuite.from_dict(None)
    assert s.is_ideal
    out = s.measure(*TRUTH)
    assert out == TRUTH and all(type(v) is float for v in out)
    assert SensorSuite.from_dict({}).measure(*TRUTH) == TRUTH
    assert SensorSuite.from_dict({"position": {"noise": "none"}}).measure(*TRUTH) == TRUTH


def test_uniform_noise_on_one_sensor_only():
    cfg = {"position": {"noise": "none"},
           "rod_pressure": {"noise": "uniform", "amplitude": 500.0, "seed": 1, "quantization": 0.0}}
    s = SensorSuite.from_dict(cfg)
    r = readings(s, 20000)
    assert np.all(r[:, 0] == TRUTH[0]) and np.all(r[:, 1] == TRUTH[1])
    n = r[:, 2] - TRUTH[2]
    amp = cfg["rod_pressure"]["amplitude"]
    assert np.all(np.abs(n) <= amp) and np.max(np.abs(n)) > 0.99 * amp
    assert abs(n.mean()) < 0.02 * amp
    assert n.std() == pytest.approx(amp / math.sqrt(3.0), rel=0.02)


def test_gaussian_noise_std():
    cfg = {"head_pressure": {"noise": "gaussian", "amplitude": 800.0, "seed": 5}}
    n = readings(SensorSuite.from_dict(cfg), 40000)[:, 1] - TRUTH[1]
    assert n.std() == pytest.approx(cfg["head_pressure"]["amplitude"], rel=0.02)
    assert abs(n.mean()) < 15.0


def test_noise_is_deterministic_per_seed_and_reset():
    cfg = {"position": {"noise": "gaussian", "amplitude": 1e-5, "seed": 9}}
    a = readings(SensorSuite.from_dict(cfg), 5000)  # longer than one pre-generated block
    b = readings(SensorSuite.from_dict(cfg), 5000)
    np.testing.assert_array_equal(a, b)
    s = SensorSuite.from_dict(cfg)
    readings(s, 100)
    s.reset()
    np.testing.assert_array_equal(readings(s, 5000), a)
    c = readings(SensorSuite.from_dict({"position": {"noise": "gaussian", "amplitude": 1e-5, "seed": 10}}), 5000)
    assert not np.array_equal(a, c)


def test_default_seeds_differ_between_sensors():
    cfg = {n: {"noise": "uniform", "amplitude": 0.01 if n == "position" else 1.0} for n in SENSOR_NAMES}
    s = SensorSuite.from_dict(cfg)
    assert [s.config[n].seed for n in SENSOR_NAMES] == [0, 1, 2]
    r = readings(s, 1000, truth=(0.0, 0.0, 0.0))
    assert abs(np.corrcoef(r[:, 0], r[:, 1])[0, 1]) < 0.15
    assert abs(np.corrcoef(r[:, 1], r[:, 2])[0, 1]) < 0.15


def test_quantization_rounds_to_nearest_multiple():
    q = 100.0
    s = SensorSuite.from_dict({"head_pressure": {"quantization": q}, "position": {"quantization": 1e-5}})
    assert not s.is_ideal
    assert s.measure(0.012344, 249_949.0, 0.0)[:2] == pytest.approx((0.01234, 249_900.0))
    assert s.measure(0.012346, 249_951.0, 0.0)[:2] == pytest.approx((0.01235, 250_000.0))
    assert s.measure(0.0, 250.0, 0.0)[1] == 300.0  # halves round up
    assert s.measure(-0.0123449, 1e5, 0.0)[0] == pytest.approx(-0.01234)   # negative values round too
    # healthy readings saturate at the transducer's range as faulted ones do: 0..250 bar, +-35 mm
    assert s.measure(0.0, -249.0, 0.0)[1] == 0.0
    assert s.measure(0.05, 3e7, 0.0)[:2] == (0.035, 2.5e7)


def test_noise_then_quantization():
    cfg = {"rod_pressure": {"noise": "uniform", "amplitude": 450.0, "quantization": 100.0, "seed": 3}}
    r = readings(SensorSuite.from_dict(cfg), 2000)[:, 2]
    np.testing.assert_allclose(r / 100.0, np.round(r / 100.0), atol=1e-9)
    assert set(np.round(r - TRUTH[2]).tolist()) <= {-500.0, -400.0, -300.0, -200.0, -100.0, 0.0, 100.0, 200.0,
                                                    300.0, 400.0, 500.0}
    # the quantised noise is the noise of the same seed without quantisation, rounded
    raw = readings(SensorSuite.from_dict({"rod_pressure": {**cfg["rod_pressure"], "quantization": 0.0}}), 2000)[:, 2]
    np.testing.assert_allclose(r, np.floor(raw / 100.0 + 0.5) * 100.0)


def test_none_with_amplitude_is_ideal():
    s = SensorSuite.from_dict({"position": {"noise": "none", "amplitude": 1.0}})  # unused: no range check
    assert s.is_ideal and s.measure(*TRUTH) == TRUTH


def test_to_dict_round_trip():
    cfg = {"rod_pressure": {"noise": "uniform", "amplitude": 500.0, "seed": 1, "quantization": 10.0}}
    s = SensorSuite.from_dict(cfg)
    d = s.to_dict()
    assert d["rod_pressure"] == {"noise": "uniform", "amplitude": 500.0, "quantization": 10.0, "seed": 1}
    assert d["position"] == {"noise": "none", "amplitude": 0.0, "quantization": 0.0, "seed": 0}
    np.testing.assert_array_equal(readings(SensorSuite.from_dict(d), 100), readings(s, 100))


def test_sensor_noise_direct_construction():
    n = SensorNoise("gaussian", 2, 0, 4)
    assert n.amplitude == 2.0 and isinstance(n.amplitude, float)
    s = SensorSuite(rod_pressure=n)
    assert s.config["rod_pressure"] is n and s.config["head_pressure"].seed == 1


@pytest.mark.parametrize("cfg, msg", [
    ({"speed": {"noise": "none"}}, "unknown sensor\\(s\\) 'speed'"),
    ({"position": {"noise": "cauchy"}}, "sensor 'position': noise must be one of none, uniform, gaussian"),
    ({"position": {"noise": "uniform", "amplitude": -1.0}}, "sensor 'position': amplitude must be >= 0"),
    ({"position": {"noise": "uniform", "amplitude": math.nan}}, "sensor 'position': amplitude must be finite"),
    ({"head_pressure": {"noise": "uniform", "amplitude": math.inf}}, "sensor 'head_pressure': amplitude must be finite"),
    ({"rod_pressure": {"quantization": -1.0}}, "sensor 'rod_pressure': quantization must be >= 0"),
    ({"rod_pressure": {"quantization": math.nan}}, "sensor 'rod_pressure': quantization must be finite"),
    ({"rod_pressure": {"amplitude": "500"}}, "sensor 'rod_pressure': amplitude must be a number"),
    ({"rod_pressure": {"seed": -3}}, "sensor 'rod_pressure': seed must be an integer >= 0"),
    ({"rod_pressure": {"seed": 1.5}}, "sensor 'rod_pressure': seed must be an integer >= 0"),
    ({"rod_pressure": {"noise": "uniform", "amplitud": 5.0}}, "sensor 'rod_pressure': unknown field\\(s\\) 'amplitud'"),
    ({"rod_pressure": "uniform"}, "sensor 'rod_pressure': expected a mapping"),
    (["position"], "sensors: expected a mapping"),
    # bounded: a reading divided by a subnormal step overflowed math.floor, and a 1e308 amplitude
    # overflowed numpy's uniform (the plant node died in its timer callback)
    ({"rod_pressure": {"quantization": 1e-320}}, "sensor 'rod_pressure': quantization 9.99989e-321 Pa is outside "
                                                 "\\[2.5e-05, 2.5e\\+07\\] Pa"),
    ({"position": {"quantization": 0.5}}, "sensor 'position': quantization 0.5 m is outside \\[7e-14, 0.07\\] m"),
    ({"rod_pressure": {"noise": "uniform", "amplitude": 1e308}}, "sensor 'rod_pressure': amplitude 1e\\+308 Pa is "
                                                                 "above 5e\\+07 Pa"),
    ({"head_pressure": {"noise": "gaussian", "amplitude": 5.0000001e7}}, "sensor 'head_pressure': amplitude"),
])
def test_validation_errors(cfg, msg):
    with pytest.raises(ValueError, match=msg):
        SensorSuite.from_dict(cfg)


def test_a_suite_built_directly_checks_the_ranges_too():
    with pytest.raises(ValueError, match="sensor 'rod_pressure': quantization 1e-300 Pa is outside"):
        SensorSuite(rod_pressure=SensorNoise("none", 0.0, 1e-300))
    with pytest.raises(ValueError, match="sensor 'position': amplitude 0.2 m is above 0.14 m"):
        SensorSuite(position=SensorNoise("gaussian", 0.2))


def test_the_largest_allowed_noise_and_the_finest_and_coarsest_steps_give_finite_readings():
    s = SensorSuite.from_dict({"position": {"quantization": 0.07 * 1e-12},
                               "head_pressure": {"noise": "uniform", "amplitude": 5e7, "quantization": 2.5e7},
                               "rod_pressure": {"noise": "gaussian", "amplitude": 5e7, "quantization": 2.5e-5}})
    r = np.array([s.measure(0.034, 2.4e7, 1e5) for _ in range(5000)])
    assert np.all(np.isfinite(r))
    assert set(np.unique(r[:, 1])) <= {0.0, 2.5e7}   # saturated to the range, on the steps
    assert r[:, 2].min() == 0.0 and r[:, 2].max() == 2.5e7 and 0 < np.mean(r[:, 2] == 0.0) < 1


# --------------------------------------------------------------------------------------------
# measurement ranges (#9 "sensors have a full scale and saturate")
# --------------------------------------------------------------------------------------------
def test_sensor_ranges_cover_the_stroke_and_the_relief_pressure(plant_cfg):
    from eha_ftc_ros.core.sensors import SENSOR_RANGES, in_range
    p = plant_cfg.plant
    lo, hi = SENSOR_RANGES["position"]
    assert lo == -hi and hi == pytest.approx(p.half_stroke_m + 0.005)
    for s in ("head_pressure", "rod_pressure"):
        lo, hi = SENSOR_RANGES[s]
        assert lo == 0.0 and hi == 2.5e7 > p.relief_pressure_pa
    assert in_range("position", 0.035) and not in_range("position", 0.0351) and not in_range("position", -1.0)
    assert in_range("rod_pressure", 3e5) and not in_range("rod_pressure", -1.0)
    assert not in_range("head_pressure", 1e308) and not in_range("head_pressure", math.nan)
    assert not in_range("head_pressure", math.inf)
