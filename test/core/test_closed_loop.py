import numpy as np

from eha_ftc_ros.core import metrics
from eha_ftc_ros.core.controller import ControllerParams, ReferenceParams
from eha_ftc_ros.core.simulate import Scenario, load_setup, results_for, run
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _short(name, duration, **kw):
    sc = Scenario.from_yaml(CONFIG / "scenarios" / name)
    sc.duration_s = duration
    for k, v in kw.items():
        setattr(sc, k, v)
    return load_setup(sc)


def test_compensation_cuts_error_on_first_fault_window():
    s = _short("paper.yaml", 8.0, windows_s=[[0, 4.9], [5.5, 8.0]])
    a, b = run(s, ftc=False), run(s, ftc=True)
    ea = metrics.window_max_abs(a.t, a.x[:, 0] - a.x_ref, s.scenario.windows_s)
    eb = metrics.window_max_abs(b.t, b.x[:, 0] - b.x_ref, s.scenario.windows_s)
    # without FTC the 6 kPa rod-side fault moves the piston by about A_r f / K_sp = 0.72 mm
    p = s.true_plant
    assert abs(ea[1] - p.area_rod_m2 * 6000 / p.spring_stiffness_n_per_m) < 0.15e-3
    assert eb[1] < 0.1e-3 and eb[1] < 0.1 * ea[1]
    # the fault estimate tracks the injected 6 kPa within 10 Pa in the plateau
    m = (b.t > 5.1) & (b.t < 8.0)
    assert np.max(np.abs(b.fhat[m, 0] - b.f_true[m, 0])) < 10.0
    assert np.all(b.alpha[m, 0] == 1.0) and np.all(b.alpha[b.t < 4.9, 0] == 0.0)


def test_paper_scenario_acceptance(paper_setup):
    a, b = run(paper_setup, ftc=False), run(paper_setup, ftc=True)
    res = results_for(paper_setup, a, b)
    assert max(res["ftc"]["e_max_mm"]) <= 0.08                  # at least as good as the paper's Table 1
    for i in (1, 3, 4):   # windows where the fault is active most of the time
        assert res["eta_pos_percent"][i] >= 90.0
    assert res["ftc_worse_windows"] == []
    assert res["ftc"]["fault_estimate_max_error_pa"] <= 0.05 * 9000
    assert res["ftc"]["false_alarm_rate"] == 0.0 and res["ftc"]["missed_detection"] is False
    assert 0.0 <= res["ftc"]["detection_delay_s"] < 0.1 and res["ftc"]["observer_resets"] == 0


def test_noise_on_both_pressures_is_filtered_out_of_the_fault_estimate():
    # +-1 kPa uniform on both pressure sensors (RMS 577 Pa): the fault-estimate RMS error must not exceed it,
    # and FTC must still cut the mean error at least 5x (paper Section 3.3)
    s = _short("paper_noise.yaml", 25.0)
    s.scenario.sensor_noise = {"head_pressure": {"noise": "uniform", "amplitude": 1000.0, "seed": 11},
                               "rod_pressure": {"noise": "uniform", "amplitude": 1000.0, "seed": 12}}
    a, b = run(s, ftc=False), run(s, ftc=True)
    res = results_for(s, a, b)
    assert res["ftc"]["fault_estimate_rms_error_pa"] <= 1000.0 / np.sqrt(3.0)
    assert res["no_ftc"]["mean_abs_error_mm"] >= 5.0 * res["ftc"]["mean_abs_error_mm"]
    assert res["ftc"]["false_alarm_rate"] <= 0.01


def test_position_mode_ignores_pressure_fault():
    s = _short("paper.yaml", 7.0, controller_mode="position")
    a = run(s, ftc=False)
    m = a.t > 5.5
    assert np.max(np.abs(a.x[m, 0] - a.x_ref[m])) < 0.1e-3


def test_reference_and_controller_validation():
    import pytest
    from eha_ftc_ros.core.params import ConfigError
    with pytest.raises(ConfigError, match="half stroke"):
        ReferenceParams(amplitude_m=0.05)
    with pytest.raises(ConfigError, match="mode"):
        ControllerParams(mode="velocity")
    assert ReferenceParams().at(0.0)[1] == 0.02 * 1.25


def _bias_run(onset_s):
    sc = Scenario.from_dict({"name": "early", "duration_s": 3.0, "windows_s": [[0.0, 3.0]],
                             "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
                             "faults": [{"kind": "bias", "sensor": "rod_pressure", "onset_s": onset_s,
                                         "duration_s": 1.0, "magnitude": 6000.0}]})
    setup = load_setup(sc)
    return setup, results_for(setup, run(setup, False), run(setup, True))


def test_fault_during_the_healthy_baseline_is_flagged_and_a_step_at_arming_is_scored_like_any():
    """A fault active in the baseline window (0.2-0.5 s) is taken for model error: a 6000-Pa bias
    from 0.3 s is estimated as ~2300 Pa, and as ~-3700 Pa once it has ended (alpha > 0 for the rest of
    the run).  results.json says so in `warnings` and the table prints it.  A step at exactly
    arm_after_s (0.5 s) was the scored part's first sample, so its 50-ms onset transient was
    scored: 5622 Pa, against ~200 Pa for the same step at 0.6 s."""
    setup, early = _bias_run(0.3)
    assert len(early["warnings"]) == 1 and "healthy-baseline window 0.2-0.5 s" in early["warnings"][0]
    assert "WARNING fault 1 (bias on rod_pressure, from 0.3 s)" in metrics.format_table(early)
    assert early["ftc"]["fault_estimate_max_error_pa"] > 3000          # masked: what the warning is about
    assert early["ftc"]["false_alarm_rate"] > 0.5
    at, late = _bias_run(0.5)[1], _bias_run(0.6)[1]
    assert at["warnings"] == [] and late["warnings"] == []
    fa, fl = at["ftc"]["fault_estimate_max_error_pa"], late["ftc"]["fault_estimate_max_error_pa"]
    assert 100 < fa < 400 and abs(fa - fl) < 50, (fa, fl)
    assert at["ftc"]["false_alarm_rate"] == 0.0
