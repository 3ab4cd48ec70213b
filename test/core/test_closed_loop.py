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


def test_a_fault_during_the_healthy_baseline_is_flagged():
    """A fault active in the baseline window (0.2-0.5 s) is taken for model error: a 6000-Pa bias
    from 0.3 s is estimated as ~2300 Pa, and as ~-3700 Pa once it has ended (alpha > 0 for the rest of
    the run).  results.json says so in `warnings` and the table prints it; a fault from the arming
    time (0.5 s) on is not flagged."""
    setup, early = _bias_run(0.3)
    assert len(early["warnings"]) == 1 and "healthy-baseline window 0.2-0.5 s" in early["warnings"][0]
    assert "WARNING fault 1 (bias on rod_pressure, from 0.3 s)" in metrics.format_table(early)
    assert early["ftc"]["fault_estimate_max_error_pa"] > 3000          # masked: what the warning is about
    assert early["ftc"]["false_alarm_rate"] > 0.5
    at = _bias_run(0.5)[1]
    assert at["warnings"] == [] and "WARNING" not in metrics.format_table(at)
    assert at["ftc"]["fault_estimate_max_error_pa"] < 400 and at["ftc"]["false_alarm_rate"] == 0.0


def test_a_reference_faster_than_the_pump_is_refused_when_the_setup_is_loaded():
    # 12 mm x 5 rad/s = 60 mm/s: beyond the pump-limited 47.5 mm/s (0.8 cc/rev x 300 rad/s / 8.04 cm^2).
    # The loader took it and run() died with a RuntimeError traceback from the steady-state root finder
    import pytest
    from eha_ftc_ros.core.params import ConfigError
    from eha_ftc_ros.core.simulate import pump_limited_speed_m_s
    doc = {"name": "too_fast", "duration_s": 2.0, "windows_s": [[0.0, 2.0]],
           "reference": {"amplitude_m": 0.012, "frequency_rad_s": 5.0}}
    with pytest.raises(ConfigError, match=r"60\.0 mm/s is not below the plant's pump-limited speed 47\.5 mm/s"):
        load_setup(Scenario.from_dict(doc))
    # a pump 20 % weaker in the simulated plant only (plant_overrides) lowers the limit for the same reference
    doc["reference"] = {"amplitude_m": 0.009, "frequency_rad_s": 5.0}           # 45 mm/s: runs with the nominal pump
    s = load_setup(Scenario.from_dict(doc))
    assert abs(pump_limited_speed_m_s(s.true_plant) - 0.0475) < 0.0002
    doc["plant_overrides"] = {"pump_speed_limit_rad_s": {"scale": 0.8}}
    with pytest.raises(ConfigError, match="pump-limited speed 38.0 mm/s"):
        load_setup(Scenario.from_dict(doc))


def _doc(name, duration, faults):
    return {"name": name, "duration_s": duration, "windows_s": [[0.0, duration]], "faults": faults,
            "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25}}


def test_a_power_up_fault_is_missed_without_a_detection_delay():
    # a 6 kPa bias from t = 0 to 1.5 s is taken into the healthy baseline (docs/method.md 6): alpha stays 0
    # while it is active and rises only after it ends (the baseline is then 6 kPa off: false alarms).
    # Before, the report said 'delay 1.51 s from onset' next to 'missed True'.
    s = load_setup(Scenario.from_dict(_doc("power_up", 4.0, [
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.0, "duration_s": 1.5, "magnitude": 6000.0}])))
    b = run(s, ftc=True)
    res = results_for(s, run(s, ftc=False), b)["ftc"]
    assert not np.any(b.alpha[b.t < 1.5] > 0) and np.any(b.alpha[b.t > 1.5] > 0)
    assert res["missed_detection"] is True and res["detection_delay_s"] is None
    assert res["fault_episodes"] == 1 and res["missed_episodes"] == 1
    assert res["false_alarm_rate"] > 0.9


def test_a_missed_second_fault_is_reported_after_a_detected_first():
    # 6 kPa at 1-2 s is detected in 6 ms; 0.5 kPa at 3.5-5 s is below the minimum detectable 1.8 kPa and never
    # raises alpha.  Before, missed_detection was False for this run.
    s = load_setup(Scenario.from_dict(_doc("two_faults", 6.0, [
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 1.0, "duration_s": 1.0, "magnitude": 6000.0},
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 3.5, "duration_s": 1.5, "magnitude": 500.0}])))
    b = run(s, ftc=True)
    res = results_for(s, run(s, ftc=False), b)["ftc"]
    assert not np.any(b.alpha[(b.t >= 3.5) & (b.t < 5.0)] > 0)
    assert res["missed_detection"] is True
    assert res["fault_episodes"] == 2 and res["missed_episodes"] == 1
    assert 0.0 <= res["detection_delay_s"] < 0.02 and res["detection_delays_s"][1] is None


def test_a_fault_on_a_sensor_the_estimator_does_not_estimate_is_a_missed_detection():
    # the default configuration estimates a rod-side fault only; a 6 kPa head-side bias at 1-3 s moves the
    # piston by ~1 mm and alpha stays 0.  Before, the report said 'missed n/a (no fault)' and counted its
    # samples as fault-free.
    s = load_setup(Scenario.from_dict(_doc("head_fault_rod_estimator", 4.0, [
        {"kind": "bias", "sensor": "head_pressure", "onset_s": 1.0, "duration_s": 2.0, "magnitude": 6000.0}])))
    a, b = run(s, ftc=False), run(s, ftc=True)
    res = results_for(s, a, b)
    assert res["no_ftc"]["e_max_mm"][0] > 0.8 and not np.any(b.alpha > 0)
    assert res["ftc"]["missed_detection"] is True and res["ftc"]["fault_episodes"] == 1
    # 0.5-1 s is the only fault-free stretch (3-4 s is the 1-s recovery after the fault)
    assert res["ftc"]["false_alarm_rate"] == 0.0


def test_a_detected_fault_on_one_sensor_does_not_hide_a_missed_one_on_another_soon_after():
    # rod 6 kPa at 1-1.5 s (detected), head 6 kPa at 2-4 s (the rod-side estimator cannot see it): 0.5 s
    # apart, less than the 1-s recovery. Before, the two were one detected episode: missed False
    s = load_setup(Scenario.from_dict(_doc("rod_then_head", 5.0, [
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 1.0, "duration_s": 0.5, "magnitude": 6000.0},
        {"kind": "bias", "sensor": "head_pressure", "onset_s": 2.0, "duration_s": 2.0, "magnitude": 6000.0}])))
    b = run(s, ftc=True)
    res = results_for(s, run(s, ftc=False), b)["ftc"]
    assert not np.any(b.alpha[(b.t >= 2.0) & (b.t < 4.0)] > 0)
    assert res["fault_episodes"] == 2 and res["missed_episodes"] == 1 and res["missed_detection"] is True
    assert 0.0 <= res["detection_delay_s"] < 0.02 and res["detection_delays_s"][1] is None


def test_a_fault_the_estimator_cannot_see_is_missed_also_while_another_sensors_alarm_is_raised():
    # rod 6 kPa at 1-3 s (detected), head 6 kPa at 1.5-2.5 s inside it: the rod alarm was counted
    # for the head fault ('alarm at onset', not missed); the rod-side estimator has no head alarm
    s = load_setup(Scenario.from_dict(_doc("head_inside_rod", 4.0, [
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 1.0, "duration_s": 2.0, "magnitude": 6000.0},
        {"kind": "bias", "sensor": "head_pressure", "onset_s": 1.5, "duration_s": 1.0, "magnitude": 6000.0}])))
    b = run(s, ftc=True)
    res = results_for(s, run(s, ftc=False), b)["ftc"]
    assert np.any(b.alpha[(b.t >= 1.5) & (b.t < 2.5)] > 0)           # the rod alarm is raised meanwhile
    assert res["fault_episodes"] == 2 and res["missed_episodes"] == 1 and res["missed_detection"] is True
    assert res["alarm_at_onset_episodes"] == 0 and res["detection_delays_s"][1] is None


def test_a_fault_starting_as_the_gate_arms_has_its_onset_transient_excluded_from_the_estimate_error():
    # a 6 kPa bias at 0.5 s (= arm_after_s): its step is at the first scored sample.  Before, it was not found as
    # a change and the estimate's 50-ms convergence was scored: 5622 Pa, against 218 Pa for an onset at 0.55 s
    errs = []
    for on in (0.5, 0.55):
        s = load_setup(Scenario.from_dict(_doc("arming_onset", 1.5, [
            {"kind": "bias", "sensor": "rod_pressure", "onset_s": on, "duration_s": 0.5, "magnitude": 6000.0}])))
        b = run(s, ftc=True)
        errs.append(results_for(s, b, b)["ftc"]["fault_estimate_max_error_pa"])
    assert errs[0] < 500.0 and abs(errs[0] - errs[1]) < 100.0


def test_the_table_says_how_many_fault_episodes_were_missed():
    s = load_setup(Scenario.from_dict(_doc("two_faults", 6.0, [
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 1.0, "duration_s": 1.0, "magnitude": 6000.0},
        {"kind": "bias", "sensor": "rod_pressure", "onset_s": 3.5, "duration_s": 1.5, "magnitude": 500.0}])))
    text = metrics.format_table(results_for(s, run(s, ftc=False), run(s, ftc=True)))
    assert "missed True (1 of 2 fault episodes)" in text


def test_an_evaluation_window_without_a_sample_is_refused():
    # [0.3 ms, 0.8 ms] at T = 1 ms holds no sample: its table row was 'n/a n/a n/a' (null in results.json)
    import pytest
    from eha_ftc_ros.core.params import ConfigError
    doc = _doc("empty_window", 2.0, [])
    doc["windows_s"] = [[0.0003, 0.0008], [0.0, 2.0]]
    with pytest.raises(ConfigError, match=r"windows_s\[0\] = \[0.0003, 0.0008\] holds no sample"):
        load_setup(Scenario.from_dict(doc))
    doc["windows_s"] = [[0.0003, 0.0011], [2.0 - 0.0005, 2.0]]   # one sample each (1 ms; the last includes 2.0 s)
    load_setup(Scenario.from_dict(doc))


def test_a_fault_active_at_no_sample_of_the_run_is_refused():
    # each ran fault-free and was reported 'missed n/a (no fault)'
    import pytest
    from eha_ftc_ros.core.params import ConfigError
    for f in ({"onset_s": 30.0},                          # after the 5-s run
              {"onset_s": 2.0, "duration_s": 0.0},          # zero duration
              {"onset_s": 2.0001, "duration_s": 0.0005}):   # between the samples at 2.000 and 2.001 s
        doc = _doc("no_fault_sample", 5.0, [{"kind": "bias", "sensor": "rod_pressure", "magnitude": 6000.0, **f}])
        with pytest.raises(ConfigError, match=r"faults\[0\] \(bias on rod_pressure.*is active at no sample of the run"):
            load_setup(Scenario.from_dict(doc))
    # one sample is enough: 2.0001-2.0011 s holds t = 2.001 s; an onset at the run's last sample too
    for f in ({"onset_s": 2.0001, "duration_s": 0.001}, {"onset_s": 5.0}):
        load_setup(Scenario.from_dict(_doc("one_sample", 5.0, [{"kind": "bias", "sensor": "rod_pressure",
                                                                 "magnitude": 6000.0, **f}])))


def test_a_fault_that_starts_during_a_false_alarm_has_no_detection_delay():
    # pump -2 %, leakage x2 (paper_mismatch, outside the declared uncertainty): the model error raises alpha
    # from 1.626 s to 3.682 s without any fault.  A 6 kPa bias from 2.5 s found the alarm raised: before,
    # 'delay 0.000 s from onset', as if it had been detected at once.
    sc = Scenario.from_yaml(CONFIG / "scenarios" / "paper_mismatch.yaml")
    sc.duration_s, sc.windows_s = 4.0, [[0.0, 4.0]]
    sc.faults = [{"kind": "bias", "sensor": "rod_pressure", "onset_s": 2.5, "duration_s": 1.0, "magnitude": 6000.0}]
    s = load_setup(sc)
    b = run(s, ftc=True)
    assert b.alpha[int(round(2.499 / 0.001)), 0] > 0
    res = results_for(s, run(s, ftc=False), b)["ftc"]
    assert res["detection_delay_s"] is None
    assert res["alarm_at_onset_episodes"] == 1 and res["missed_detection"] is False
    assert res["false_alarm_rate"] > 0.1


def test_the_paper_profile_from_t0_is_not_flagged_but_a_profile_nonzero_in_the_window_is():
    """The paper scenario's Eq. (39) fault starts at t = 0 (no onset_s) but injects nothing before
    4.95 s: nothing is active in the baseline window, so no warning (the README's main job printed
    one, on every paper_* scenario).  A piecewise profile nonzero from 0.3 s is flagged; one that is
    zero until 1 s is not."""
    from eha_ftc_ros.core.simulate import baseline_warnings
    sc = Scenario.from_dict({"name": "p", "duration_s": 2.0, "windows_s": [[0.0, 2.0]],
                             "faults": [{"kind": "paper_eq39", "sensor": "rod_pressure"}]})
    assert baseline_warnings(load_setup(sc)) == []

    def pw(points):
        return load_setup(Scenario.from_dict({"name": "pw", "duration_s": 2.0, "windows_s": [[0.0, 2.0]],
                                              "faults": [{"kind": "piecewise", "sensor": "rod_pressure",
                                                          "points": points}]}))
    assert baseline_warnings(pw([[0.0, 0.0], [1.0, 0.0], [1.5, 3000.0]])) == []
    w = baseline_warnings(pw([[0.0, 0.0], [0.3, 0.0], [0.4, 3000.0]]))
    assert len(w) == 1 and "piecewise on rod_pressure" in w[0]


def test_controller_prepare_ahead_gives_the_same_commands_in_both_modes(paper_setup):
    """The graph's controller computes the next sample's feedforward right after it published a
    command (Controller.prepare); the commands must be those of computing it in step: bit for bit,
    also across a reset and when the prepared time is not the one stepped (a skipped sample)."""
    import dataclasses

    from eha_ftc_ros.core.controller import Controller
    log = run(paper_setup, True)
    T = paper_setup.plant_cfg.sample_period_s
    for mode in ("pressure", "position"):
        params = dataclasses.replace(paper_setup.ctrl_params, ftc_enabled=True, mode=mode)
        a, b = (Controller(paper_setup.plant_cfg.plant, params, paper_setup.scenario.reference, T,
                           log.faulty_sensors) for _ in range(2))
        ua, ub = [], []
        for k in range(0, len(log.t), 7):
            y, fh, al = log.y[k], log.fhat[k], log.alpha[k]
            if k == 700:
                a.reset(), b.reset()
            ua.append(a.step(k * T, y, fh, al))
            ub.append(b.step(k * T, y, fh, al))
            b.prepare((k + 7 if k % 2 else k + 1) * T)  # right, or a sample that never comes
        assert ua == ub
        assert max(abs(u) for u in ua) > 1.0  # real commands, not zeros
