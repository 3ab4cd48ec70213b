"""The fault estimator at run time: consistent start-up, healthy baseline, constant-false-alarm
thresholds, projection onto the physical box, divergence monitor, and the calibration's refusal
of a diverging gain."""
import numpy as np
import pytest

from eha_ftc_ros.core.calibration import CalibrationError, calibrate, load_envelope, load_uncertainty
from eha_ftc_ros.core.simulate import Scenario, load_setup, run

from pathlib import Path

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _setup(**doc):
    base = {"name": "t", "duration_s": 2.0, "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
            "faults": []}
    d = {**base, **doc}
    d.setdefault("windows_s", [[0.0, d["duration_s"]]])  # a window past the run's end is refused
    return load_setup(Scenario.from_dict(d))


def test_start_up_in_fast_motion_is_consistent():
    # x_ref = 8 mm sin(5 t): the plant starts at 40 mm/s; the estimator must not start at v = 0
    s = _setup(reference={"amplitude_m": 0.008, "frequency_rad_s": 5.0}, duration_s=1.0)
    log = run(s, ftc=True)
    assert abs(log.x[1, 1]) > 0.039
    assert np.max(np.abs(log.xhat[1:, 1] - log.x[1:, 1])) < 2e-3          # < 2 mm/s from sample 1 on
    assert np.max(np.abs(log.xhat[1:, 3] - log.x[1:, 3])) < 2e3           # rod pressure within 2 kPa
    assert log.resets == 0 and np.max(np.abs(log.fhat[600:, 0])) < 200.0


def test_healthy_baseline_absorbs_a_constant_model_error():
    # accumulator +5 % in the plant only: the model predicts the rod side 15 kPa too low, for ever
    s = _setup(plant_overrides={"accumulator_pressure_pa": {"scale": 1.05}})
    fe = s.fault_estimator()
    log = run(s, ftc=True)
    assert np.max(np.abs(log.fhat[log.t >= 0.5, 0])) < 100.0      # published f-hat: relative to the baseline
    assert np.all(log.alpha == 0.0)
    # the raw estimate carries the offset: the baseline is what removes it
    for k in range(600):
        x = log.x[k]
        fe.correct([x[2], x[3]])
        fe.predict(log.u[k])
    assert 1.2e4 < fe.baseline[0] < 1.8e4          # ~5 % of the 3-bar accumulator


def test_thresholds_rise_with_the_measured_noise():
    quiet = _setup(duration_s=1.0)
    noisy = _setup(duration_s=1.0, sensor_noise={"rod_pressure": {"noise": "uniform", "amplitude": 2000.0, "seed": 3}})
    los = []
    for s in (quiet, noisy):
        fe = s.fault_estimator()
        run_log = run(s, ftc=False)
        for k in range(600):
            fe.correct([run_log.y[k, 1], run_log.y[k, 2]])
            fe.predict(run_log.u[k])
        los.append(float(fe.gate.lo[0]))
    g = quiet.gate_params
    assert los[0] == pytest.approx(g.threshold_low[0], rel=0.05)
    # +- 2 kPa uniform: innovation std ~ 1155 Pa -> + 6 x 0.18 x 1155 ~ 1.25 kPa
    assert los[1] - los[0] == pytest.approx(g.noise_multiplier * g.fault_noise_gain * 2000 / np.sqrt(3), rel=0.25)


def test_absurd_readings_are_projected_and_a_divergence_is_reset():
    s = _setup(duration_s=1.0)
    fe = s.fault_estimator()
    log = run(s, ftc=False)
    for k in range(600):
        fe.correct([log.y[k, 1], log.y[k, 2]])
        fe.predict(log.u[k])
    assert fe.resets == 0
    # the head-side reading (a healthy channel) jumps by 50 bar and stays: the model cannot explain it
    M = s.monitor_params.samples
    resets_at = None
    for k in range(600, 700):
        e = fe.correct([log.y[k, 1] + 5e6, log.y[k, 2]])
        assert np.all(np.isfinite(e.xhat)) and np.all(fe.uio.lo <= fe.uio.xbar) and np.all(fe.uio.xbar <= fe.uio.hi)
        if e.reset and resets_at is None:
            resets_at = k
        if e.reset or resets_at is not None:
            assert np.all(e.alpha == 0.0)            # a diverged estimate never reaches the control law
        fe.predict(log.u[k])
    assert resets_at is not None and resets_at - 600 <= M + 1
    assert "observer diverged" in fe.last_event


def test_calibration_refuses_a_diverging_gain():
    s = _setup()
    env, unc = load_envelope(CONFIG / "envelope.yaml"), load_uncertainty(CONFIG / "uncertainty.yaml")
    import yaml
    cal = yaml.safe_load((CONFIG / "estimator.yaml").read_text())["estimator"]["ros__parameters"]["calibration"]
    bad_K = -3.0 * s.gains["K"]                 # destabilising gain: the error grows
    with pytest.raises(CalibrationError, match="diverged|NaN"):
        calibrate(s.design, bad_K, s.plant_cfg, s.ctrl_params, cal, env, unc, 0.18, n_runs=4, duration_s=1.0,
                  workers=1)
