"""Tests of eha_ftc_ros.core.metrics: window maxima, eta, fault-estimate error, results.json."""
import json
import math

import numpy as np
import pytest

from eha_ftc_ros.core import metrics as M
from eha_ftc_ros.core.faults import PAPER_EQ39_BREAKPOINTS, paper_eq39_pa
from eha_ftc_ros.core.metrics import (PAPER_NOISE_MEAN_ABS_MM, PAPER_TABLE1, PAPER_TABLE2_ETA_PERCENT,
                                      PAPER_WINDOWS_S, build_results, detection_delay_s, eta_pos_percent,
                                      fault_estimate_max_error, format_table, mean_abs, rmse, run_metrics,
                                      slope_change_times, window_max_abs, write_results)

T = 0.001


def test_paper_constants():
    assert PAPER_WINDOWS_S == ((0, 6), (6, 12), (12, 18.5), (18.5, 19.5), (19.5, 25))
    assert PAPER_TABLE1 == {"no_ftc_e_max_mm": [0.8405, 2.3003, 1.0510, 1.2006, 1.4143],
                            "ftc_e_max_mm": [0.08040, 0.06410, 0.06401, 0.04556, 0.06384]}
    assert PAPER_TABLE2_ETA_PERCENT == [90.4, 97.21, 93.9, 96.2, 95.5]
    assert PAPER_NOISE_MEAN_ABS_MM == {"no_ftc": 1.08265, "ftc": 0.0212}


def test_paper_table2_follows_from_table1():
    eta = eta_pos_percent(PAPER_TABLE1["no_ftc_e_max_mm"], PAPER_TABLE1["ftc_e_max_mm"])
    np.testing.assert_allclose(eta, PAPER_TABLE2_ETA_PERCENT, atol=0.05)


def test_window_max_abs_boundaries():
    t = np.array([0.0, 1.0, 2.0, 2.5, 3.0, 4.0])
    e = np.array([1.0, -5.0, 2.0, -7.0, 3.0, 9.0])
    # [0,2): {1,-5} -> 5; [2,3): {2,-7} -> 7; last window [3,4] inclusive of 4: {3, 9} -> 9
    assert window_max_abs(t, e, [(0, 2), (2, 3), (3, 4)]) == [5.0, 7.0, 9.0]
    # the first window here excludes its end (t = 4), the last one includes it (t = 1)
    assert window_max_abs(t, e, [(3, 4), (0, 1)]) == [3.0, 5.0]
    out = window_max_abs(t, e, [(10, 11)])
    assert len(out) == 1 and math.isnan(out[0])


def test_window_max_abs_paper_windows():
    t = np.arange(0, 25001) * T
    e = np.sin(t)
    out = window_max_abs(t, e, PAPER_WINDOWS_S)
    for (lo, hi), v in zip(PAPER_WINDOWS_S, out):
        sel = (t >= lo) & (t <= hi)
        assert v == pytest.approx(np.max(np.abs(e[sel])), abs=1e-3)
    assert out[0] == pytest.approx(1.0, abs=1e-6)  # |sin| peaks at pi/2 in the first window


def test_eta_pos_percent_is_signed():
    # FTC worse (4 -> 6 mm) must read -50 %, not the paper's |...| = +50 %
    assert eta_pos_percent([2.0, 1.0, 4.0], [0.5, 1.0, 6.0]) == pytest.approx([75.0, 0.0, -50.0])
    out = eta_pos_percent([0.0, math.nan, 1.0], [1.0, 1.0, math.nan])
    assert all(math.isnan(v) for v in out)
    assert M.worse_windows([2.0, 1.0, 4.0], [0.5, 1.0, 6.0]) == [2]
    assert M.worse_windows([2.0, 1.0, 4.0], [0.5, 1.01, 4.01], tolerance=0.02) == []


def test_false_alarms_and_missed_detection():
    ff = np.array([True, True, True, True, False, False])
    det = np.array([False, True, False, False, True, True])
    assert M.false_alarm_rate(ff, det) == pytest.approx(0.25)
    assert math.isnan(M.false_alarm_rate(np.zeros(3, bool), np.ones(3, bool)))
    active = np.array([False, False, False, False, True, True])
    assert M.missed_detection(active, det) is False
    assert M.missed_detection(active, np.zeros(6, bool)) is True
    assert M.missed_detection(np.zeros(6, bool), det) is None


def test_mean_abs_and_rmse():
    e = [3.0, -4.0, 0.0, 1.0]
    assert mean_abs(e) == pytest.approx(2.0)
    assert rmse(e) == pytest.approx(math.sqrt(26.0 / 4.0))
    assert math.isnan(mean_abs([])) and math.isnan(rmse([]))


def test_run_metrics_in_mm():
    t = np.arange(0, 25001) * T
    x_ref = 0.02 * np.sin(1.25 * t)
    err_m = np.where(t < 6.0, 1e-4, -2e-4)  # 0.1 mm, then -0.2 mm
    m = run_metrics(t, x_ref - err_m, x_ref, PAPER_WINDOWS_S)
    assert m["e_max_mm"] == pytest.approx([0.1, 0.2, 0.2, 0.2, 0.2])
    n0 = np.count_nonzero(t < 6.0)
    assert m["mean_abs_error_mm"] == pytest.approx((0.1 * n0 + 0.2 * (t.size - n0)) / t.size)
    assert m["rmse_mm"] == pytest.approx(math.sqrt((0.01 * n0 + 0.04 * (t.size - n0)) / t.size))
    assert set(m) == {"e_max_mm", "mean_abs_error_mm", "rmse_mm"}


def test_slope_change_times_of_paper_profile():
    t = np.arange(0, 26001) * T
    f = paper_eq39_pa(t)
    got = slope_change_times(t, f)
    bp = PAPER_EQ39_BREAKPOINTS
    slope = [(bp[i + 1][1] - bp[i][1]) / (bp[i + 1][0] - bp[i][0]) for i in range(len(bp) - 1)] + [0.0]
    # interior breakpoints where the slope changes (t = 25 s joins two flat pieces)
    expected = [bp[i][0] for i in range(1, len(bp)) if slope[i] != slope[i - 1]]
    assert len(expected) == 7
    # every breakpoint is found (within one sample) and nothing else is flagged
    for b in expected:
        assert min(abs(g - b) for g in got) <= T + 1e-12
    for g in got:
        assert min(abs(g - b) for b in expected) <= T + 1e-12
    assert slope_change_times(t, np.full(t.shape, 5.0)) == []
    assert slope_change_times(t, 3.0 * t) == []  # a straight line has no change


def test_fault_estimate_max_error_excludes_transients():
    t = np.arange(0, 25001) * T
    f = paper_eq39_pa(t)
    # estimator that lags the truth by 20 samples: large errors only right after slope changes
    lag = 20
    f_hat = np.concatenate([np.zeros(lag), f[:-lag]])
    err_all = float(np.max(np.abs(f_hat - f)))
    assert err_all == pytest.approx(6000.0 / 0.05 * lag * T)  # 20 ms lag on the 50 ms ramps of 6000 Pa
    # lagging by 20 ms with a 50 ms exclusion leaves only the slow ramps: 9000 Pa/s * 0.02 s and 5500 Pa/s * 0.02 s
    got = fault_estimate_max_error(t, f, f_hat, exclude_after_change_s=0.05)
    assert got == pytest.approx(9000.0 * lag * T, rel=1e-6)
    bps = [b for b, _ in PAPER_EQ39_BREAKPOINTS]
    assert fault_estimate_max_error(t, f, f_hat, 0.05, breakpoints=bps) == pytest.approx(got, rel=1e-9)
    # no exclusion: the full error
    assert fault_estimate_max_error(t, f, f_hat, 0.0) == pytest.approx(err_all)
    # an additive constant estimation error survives the exclusion
    assert fault_estimate_max_error(t, f, f + 25.0) == pytest.approx(25.0)


def test_fault_estimate_max_error_step_and_empty():
    t = np.arange(0, 1001) * T
    f = np.where(t >= 0.5, 6000.0, 0.0)
    f_hat = np.where(t >= 0.52, 6000.0, 0.0) + 1.0
    assert fault_estimate_max_error(t, f, f_hat, 0.05) == pytest.approx(1.0)
    assert math.isnan(fault_estimate_max_error(t, f, f_hat, 10.0, breakpoints=[0.0]))


def test_detection_delay():
    t = np.arange(0, 1000) * T
    active = t >= 0.3
    detected = (t >= 0.345) | ((t > 0.1) & (t < 0.12))  # a false alarm before onset is ignored
    assert detection_delay_s(t, active, detected) == pytest.approx(0.045)
    assert math.isnan(detection_delay_s(t, active, np.zeros_like(active)))
    assert math.isnan(detection_delay_s(t, np.zeros_like(active), detected))


@pytest.mark.parametrize("call, msg", [
    (lambda: window_max_abs([0, 1], [0], PAPER_WINDOWS_S), "equal lengths"),
    (lambda: window_max_abs([0, 1], [0, 1], [(1, 0)]), "windows\\[0\\] must have lo < hi"),
    (lambda: window_max_abs([0, 1], [0, 1], [(0, math.nan)]), "windows\\[0\\] hi must be a finite number"),
    (lambda: window_max_abs([0, 1], [0, 1], []), "windows must be a non-empty list"),
    (lambda: window_max_abs([[0, 1]], [[0, 1]], PAPER_WINDOWS_S), "t must be 1-D"),
    (lambda: eta_pos_percent([1, 2], [1]), "equal lengths"),
    (lambda: fault_estimate_max_error([0, 1, 2], [0, 1, 2], [0, 1, 2], -1.0), "exclude_after_change_s"),
    (lambda: slope_change_times([0, 0, 1], [0, 1, 2]), "strictly increasing"),
    (lambda: run_metrics([0, 1], [0, 1], [0], PAPER_WINDOWS_S), "x_ref=1"),
])
def test_metric_validation(call, msg):
    with pytest.raises(ValueError, match=msg):
        call()


# --------------------------------------------------------------------------------------------
# results.json
# --------------------------------------------------------------------------------------------
def _runs():
    no_ftc = {"e_max_mm": [0.8, 2.0, 1.0, 1.2, 1.4], "mean_abs_error_mm": np.float64(1.0), "rmse_mm": 1.1,
              "note": "x"}
    ftc = {"e_max_mm": np.array([0.08, 0.06, 0.0, 0.04, math.nan]), "mean_abs_error_mm": 0.02,
           "rmse_mm": 0.03, "fault_estimate_max_error_pa": 120.5}
    return no_ftc, ftc


def test_build_results_schema():
    no_ftc, ftc = _runs()
    res = build_results("paper", 0.001, PAPER_WINDOWS_S, no_ftc, ftc, extra={"git": "abc", "n": np.int64(3)})
    assert res["scenario"] == "paper" and res["sample_period_s"] == 0.001
    assert res["windows_s"] == [list(map(float, w)) for w in PAPER_WINDOWS_S]
    assert res["no_ftc"]["note"] == "x" and res["no_ftc"]["mean_abs_error_mm"] == 1.0
    assert type(res["no_ftc"]["mean_abs_error_mm"]) is float
    assert res["ftc"]["e_max_mm"] == [0.08, 0.06, 0.0, 0.04, None]
    assert res["ftc"]["fault_estimate_max_error_pa"] == 120.5
    assert res["eta_pos_percent"][:4] == pytest.approx([90.0, 97.0, 100.0, 100.0 * (1.2 - 0.04) / 1.2])
    assert res["eta_pos_percent"][4] is None
    assert res["paper"]["table1"] == PAPER_TABLE1
    assert res["paper"]["table2_eta_percent"] == PAPER_TABLE2_ETA_PERCENT
    assert res["paper"]["noise_mean_abs_mm"] == PAPER_NOISE_MEAN_ABS_MM
    assert res["git"] == "abc" and res["n"] == 3 and type(res["n"]) is int
    json.dumps(res, allow_nan=False)  # plain JSON types only


def test_build_results_fills_missing_fault_estimate():
    no_ftc, ftc = _runs()
    del ftc["fault_estimate_max_error_pa"]
    res = build_results("healthy", 0.001, PAPER_WINDOWS_S, no_ftc, ftc)
    assert res["ftc"]["fault_estimate_max_error_pa"] is None


@pytest.mark.parametrize("mutate, msg", [
    (lambda a: a.update(name=""), "scenario_name"),
    (lambda a: a.update(T=0.0), "sample_period_s must be a finite number > 0"),
    (lambda a: a.update(T=math.nan), "sample_period_s"),
    (lambda a: a["no_ftc"].pop("rmse_mm"), "no_ftc is missing 'rmse_mm'"),
    (lambda a: a["ftc"].update(e_max_mm=[1.0]), "ftc.e_max_mm has 1 values for 5 windows"),
    (lambda a: a.update(extra={"paper": 1}), "collide"),
    (lambda a: a.update(extra={"bad": object()}), "not JSON-serialisable"),
    (lambda a: a.update(ftc=[1, 2]), "ftc must be a dict"),
])
def test_build_results_validation(mutate, msg):
    no_ftc, ftc = _runs()
    args = {"name": "s", "T": 0.001, "no_ftc": no_ftc, "ftc": ftc, "extra": None}
    mutate(args)
    with pytest.raises(ValueError, match=msg):
        build_results(args["name"], args["T"], PAPER_WINDOWS_S, args["no_ftc"], args["ftc"], args["extra"])


def test_write_results_round_trip(tmp_path):
    no_ftc, ftc = _runs()
    res = build_results("paper", 0.001, PAPER_WINDOWS_S, no_ftc, ftc)
    p = write_results(tmp_path / "out" / "results.json", res)
    text = p.read_text()
    assert "NaN" not in text and "null" in text
    assert json.loads(text) == res


def test_write_results_converts_nan(tmp_path):
    p = write_results(tmp_path / "r.json", {"a": math.nan, "b": [np.float32(1.5), math.inf], "c": (1, 2)})
    assert json.loads(p.read_text()) == {"a": None, "b": [1.5, None], "c": [1, 2]}


def test_format_table_shows_ours_and_papers():
    no_ftc, ftc = _runs()
    res = build_results("paper", 0.001, PAPER_WINDOWS_S, no_ftc, ftc)
    txt = format_table(res)
    lines = txt.splitlines()
    assert "paper" in lines[0]
    row = next(line for line in lines if line.strip().startswith("6-12"))
    assert "2.0000" in row and "0.06000" in row and "97.00" in row
    assert f"{PAPER_TABLE1['no_ftc_e_max_mm'][1]:.4f}" in row
    assert f"{PAPER_TABLE1['ftc_e_max_mm'][1]:.5f}" in row
    assert f"{PAPER_TABLE2_ETA_PERCENT[1]:.2f}" in row
    last = next(line for line in lines if line.strip().startswith("19.5-25"))
    assert "n/a" in last  # NaN in our FTC column
    assert f"{PAPER_NOISE_MEAN_ABS_MM['no_ftc']:.5f}" in txt
    assert "120.5" in txt


def test_format_table_other_windows_have_no_paper_numbers():
    w = [(0.0, 1.0), (1.0, 2.0)]
    res = build_results("x", 0.001, w, {"e_max_mm": [1.0, 2.0], "mean_abs_error_mm": 1.0, "rmse_mm": 1.0},
                        {"e_max_mm": [0.5, 0.5], "mean_abs_error_mm": 0.1, "rmse_mm": 0.1})
    rows = [line for line in format_table(res).splitlines() if line.strip().startswith(("0-1", "1-2"))]
    assert len(rows) == 2
    assert all(r.count("n/a") == 3 for r in rows)
    assert "50.00" in rows[0] and "75.00" in rows[1]


def test_module_exports_units():
    assert M.M_TO_MM == 1000.0


def test_fault_episodes_split_on_gaps_longer_than_the_merge_gap():
    a = np.array([0, 1, 1, 0, 1, 0, 0, 0, 1, 1], bool)
    assert M.fault_episodes(a) == [(1, 3), (4, 5), (8, 10)]
    assert M.fault_episodes(a, merge_gap=1) == [(1, 5), (8, 10)]
    assert M.fault_episodes(a, merge_gap=3) == [(1, 10)]
    assert M.fault_episodes(np.zeros(4, bool)) == []


def test_a_later_missed_episode_is_a_missed_detection():
    # two faults, the first detected, the second never: before, missed_detection was False
    t = np.arange(0, 1000) * T
    active = ((t >= 0.1) & (t < 0.3)) | ((t >= 0.6) & (t < 0.8))
    det = (t >= 0.12) & (t < 0.35)
    assert M.missed_detection(active, det) is True
    assert M.episode_detection_delays_s(t, active, det)[0] == pytest.approx(0.02)
    assert math.isnan(M.episode_detection_delays_s(t, active, det)[1])
    # the same two spans within the merge gap are one episode, detected
    assert M.missed_detection(active, det, merge_gap=400) is False


def test_the_episodes_of_two_fault_sources_are_never_merged():
    # source 0 (rod) 0.1-0.3 s, detected; source 1 (head) 0.6-0.8 s, never: within one merge gap, as
    # one 1-D mask they were one detected episode; as two rows they are two, the second missed
    t = np.arange(0, 1000) * T
    rows = np.stack([(t >= 0.1) & (t < 0.3), (t >= 0.6) & (t < 0.8)])
    det = (t >= 0.12) & (t < 0.35)
    assert M.detection_summary(t, rows.any(axis=0), det, merge_gap=400)["missed_episodes"] == 0
    r = M.detection_summary(t, rows, det, merge_gap=400)
    assert r["fault_episodes"] == 2 and r["missed_episodes"] == 1 and r["missed_detection"] is True
    assert r["detection_delays_s"][0] == pytest.approx(0.02) and math.isnan(r["detection_delays_s"][1])
    # taken in order of onset, whatever the row; a source's own spans still merge
    r = M.detection_summary(t, rows[::-1], det, merge_gap=400)
    assert r["detection_delays_s"][0] == pytest.approx(0.02) and math.isnan(r["detection_delays_s"][1])
    both = np.stack([rows[0] | ((t >= 0.5) & (t < 0.55)), rows[1]])
    assert M.detection_summary(t, both, det, merge_gap=400)["fault_episodes"] == 2
    with pytest.raises(ValueError, match="one row per fault source"):
        M.detection_summary(t, rows[None], det)


def test_an_episode_is_detected_by_its_own_sources_alarm_only():
    # source 1 active 0.15-0.25 s, inside source 0's detected fault (0.1-0.3 s): with one alarm for
    # both it was 'detected' (alarm at its onset); with an alarm per source it is missed
    t = np.arange(0, 1000) * T
    rows = np.stack([(t >= 0.1) & (t < 0.3), (t >= 0.15) & (t < 0.25)])
    det0 = (t >= 0.12) & (t < 0.35)
    assert M.detection_summary(t, rows, det0)["missed_episodes"] == 0
    r = M.detection_summary(t, rows, np.stack([det0, np.zeros_like(det0)]))
    assert r["fault_episodes"] == 2 and r["missed_episodes"] == 1 and r["alarm_at_onset_episodes"] == 0
    r = M.detection_summary(t, rows, np.stack([det0, (t >= 0.2) & (t < 0.4)]))
    assert r["missed_episodes"] == 0 and r["detection_delays_s"][1] == pytest.approx(0.05)
    with pytest.raises(ValueError, match="one alarm per source"):
        M.detection_summary(t, rows, np.stack([det0] * 3))


def test_a_detection_after_the_fault_ended_is_no_detection_delay():
    # fault active 0.1-0.2 s, alpha > 0 only from 0.5 s (a false alarm): before, 'delay 0.4 s' for a missed fault
    t = np.arange(0, 1000) * T
    active = (t >= 0.1) & (t < 0.2)
    det = t >= 0.5
    assert M.missed_detection(active, det) is True
    assert math.isnan(detection_delay_s(t, active, det))


def test_an_alarm_already_raised_at_the_onset_is_no_detection_delay():
    # alpha > 0 from 0.05 s (a false alarm), the fault from 0.1 s: before, a delay of 0.0 s ('detected at once')
    t = np.arange(0, 1000) * T
    active = (t >= 0.1) & (t < 0.3)
    det = t >= 0.05
    assert math.isnan(detection_delay_s(t, active, det))
    assert M.alarm_at_onset(active, det) == [True] and M.missed_episodes(active, det) == 0
    assert M.missed_detection(active, det) is False
    # raised at the onset sample itself: that is a detection, delay 0
    assert detection_delay_s(t, active, t >= 0.1) == pytest.approx(0.0)
    assert M.alarm_at_onset(active, t >= 0.1) == [False]
