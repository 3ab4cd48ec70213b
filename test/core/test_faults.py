"""Tests of eha_ftc_ros.core.faults: profiles, every fault kind, composition, validation."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from eha_ftc_ros.core import faults as F
from eha_ftc_ros.core.faults import (FAULT_KINDS, PAPER_EQ39_BREAKPOINTS, SENSOR_NAMES, FaultSet, injected,
                                     make_fault, paper_eq39_pa, validate_fault_spec)

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "config" / "scenarios"
T = 2.0 ** -10  # sample period of the hand-made runs below (s); exact in binary, so k*T hits window edges


def healthy_rod(k):
    """A healthy rod pressure that changes every sample (Pa)."""
    return 3.0e5 + 1000.0 * math.sin(0.37 * k) + 10.0 * k


def run(fault, n, t0=0.0, dt=T, healthy=healthy_rod, value_in=None):
    """Apply a single fault to n samples; returns (t, healthy, out) lists."""
    ts, hs, outs = [], [], []
    for k in range(n):
        t = t0 + k * dt
        h = healthy(k)
        v = h if value_in is None else value_in(k)
        ts.append(t)
        hs.append(h)
        outs.append(fault.apply(t, v, h))
    return ts, hs, outs


# --------------------------------------------------------------------------------------------
# paper Eq. (39)
# --------------------------------------------------------------------------------------------
def test_sensor_names():
    assert SENSOR_NAMES == ("position", "head_pressure", "rod_pressure")


def test_paper_eq39_breakpoints_are_the_papers():
    assert PAPER_EQ39_BREAKPOINTS == ((0.0, 0.0), (4.95, 0.0), (5.0, 6000.0), (9.95, 6000.0), (10.0, 0.0),
                                      (18.0, 0.0), (19.0, 9000.0), (20.0, 3500.0), (25.0, 3500.0))


@pytest.mark.parametrize("t, v", PAPER_EQ39_BREAKPOINTS)
def test_paper_eq39_at_breakpoints(t, v):
    assert paper_eq39_pa(t) == pytest.approx(v, abs=1e-9)
    assert isinstance(paper_eq39_pa(t), float)


@pytest.mark.parametrize("t, v", [
    (4.975, 3000.0), (9.975, 3000.0), (18.5, 4500.0), (19.5, 6250.0),  # ramp midpoints
    (19.25, 7625.0), (4.96, 1200.0),
    (-1.0, 0.0), (2.0, 0.0), (7.5, 6000.0), (14.0, 0.0), (22.0, 3500.0), (25.0, 3500.0), (40.0, 3500.0),
])
def test_paper_eq39_between_breakpoints(t, v):
    assert paper_eq39_pa(t) == pytest.approx(v, abs=1e-6)


def test_paper_eq39_vectorised():
    t = np.array([[4.975, 19.5], [30.0, 0.0]])
    out = paper_eq39_pa(t)
    assert isinstance(out, np.ndarray) and out.shape == (2, 2)
    np.testing.assert_allclose(out, [[3000.0, 6250.0], [3500.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(paper_eq39_pa([5.0, 9.95]), [6000.0, 6000.0])


def test_paper_eq39_profile_is_continuous():
    t = np.arange(0.0, 26.0, 1e-4)
    v = paper_eq39_pa(t)
    # steepest ramp: 6000 Pa over 0.05 s -> at most 12 Pa per 1e-4 s step
    assert np.max(np.abs(np.diff(v))) <= 6000.0 / 0.05 * 1e-4 + 1e-6


def test_paper_eq39_fault_matches_function_and_scales():
    f = make_fault({"kind": "paper_eq39", "sensor": "rod_pressure"})
    assert f.spec["magnitude"] == 1.0 and f.spec["onset_s"] == 0.0 and f.spec["duration_s"] == math.inf
    for t in (0.0, 4.975, 5.0, 7.0, 9.975, 18.5, 19.0, 19.5, 22.0, 30.0):
        assert f.apply(t, 1.0e5, 1.0e5) - 1.0e5 == pytest.approx(paper_eq39_pa(t), abs=1e-6)
    g = make_fault({"kind": "paper_eq39", "sensor": "head_pressure", "magnitude": -0.5, "onset_s": 2.0})
    assert g.apply(1.9, 7.0, 7.0) == 7.0
    assert g.apply(2.0 + 19.5, 0.0, 0.0) == pytest.approx(-0.5 * 6250.0)


def test_paper_eq39_array_and_fault_sample_by_sample():
    fs = FaultSet.from_specs([{"kind": "paper_eq39", "sensor": "rod_pressure"}])
    t = np.arange(0, 25001) * T
    inj = np.array([fs.apply_array(tk, (0.0, 0.0, 2.0e5))[2] - 2.0e5 for tk in t])
    np.testing.assert_allclose(inj, paper_eq39_pa(t), atol=1e-6)


# --------------------------------------------------------------------------------------------
# window, bias, ramp, gain, piecewise
# --------------------------------------------------------------------------------------------
def test_bias_window_edges():
    f = make_fault({"kind": "bias", "sensor": "rod_pressure", "onset_s": 6.0, "duration_s": 12.0,
                    "magnitude": 6000.0})
    assert not f.is_active(5.999) and f.is_active(6.0) and f.is_active(17.999) and not f.is_active(18.0)
    assert f.apply(5.999, 1.0e5, 1.0e5) == 1.0e5
    assert f.apply(6.0, 1.0e5, 1.0e5) == 1.06e5
    assert f.apply(17.999, 2.0e5, 1.0e5) == 2.06e5  # acts on value_in
    assert f.apply(18.0, 1.0e5, 1.0e5) == 1.0e5


def test_default_duration_is_forever():
    f = make_fault({"kind": "bias", "sensor": "position", "magnitude": 1e-3})
    assert f.is_active(0.0) and f.is_active(1e9)
    assert f.apply(1e6, 0.01, 0.01) == pytest.approx(0.011)


def test_zero_duration_never_active():
    f = make_fault({"kind": "bias", "sensor": "position", "magnitude": 1e-3, "onset_s": 1.0, "duration_s": 0.0})
    assert not f.is_active(1.0)
    assert f.apply(1.0, 0.005, 0.005) == 0.005


def test_null_duration_is_forever():
    assert validate_fault_spec({"kind": "stuck", "sensor": "position", "duration_s": None})["duration_s"] == math.inf


def test_ramp_with_and_without_saturation():
    f = make_fault({"kind": "ramp", "sensor": "rod_pressure", "onset_s": 6.0, "rate": 1000.0, "max_abs": 8000.0})
    assert f.apply(5.0, 1.0, 1.0) == 1.0
    assert f.apply(6.0, 1.0, 1.0) == 1.0
    assert f.apply(7.5, 0.0, 0.0) == pytest.approx(1500.0)
    assert f.apply(14.0, 0.0, 0.0) == pytest.approx(8000.0)
    assert f.apply(20.0, 0.0, 0.0) == pytest.approx(8000.0)
    neg = make_fault({"kind": "ramp", "sensor": "rod_pressure", "rate": -500.0, "max_abs": 1000.0})
    assert neg.apply(1.0, 0.0, 0.0) == pytest.approx(-500.0)
    assert neg.apply(3.0, 0.0, 0.0) == pytest.approx(-1000.0)
    free = make_fault({"kind": "ramp", "sensor": "position", "rate": 1e-5})
    assert free.spec["max_abs"] is None
    assert free.apply(100.0, 0.0, 0.0) == pytest.approx(1e-3)


def test_gain_multiplies_input():
    f = make_fault({"kind": "gain", "sensor": "rod_pressure", "gain": 0.9, "onset_s": 1.0})
    assert f.apply(0.5, 3.0e5, 3.0e5) == 3.0e5
    assert f.apply(1.0, 3.0e5, 3.0e5) == pytest.approx(2.7e5)


def test_piecewise_interpolates_relative_to_onset_and_holds_ends():
    pts = [[0.5, 100.0], [1.5, 300.0], [2.0, -200.0]]
    f = make_fault({"kind": "piecewise", "sensor": "head_pressure", "onset_s": 10.0, "points": pts})
    assert f.apply(9.9, 5.0, 5.0) == 5.0
    assert f.apply(10.0, 0.0, 0.0) == pytest.approx(100.0)  # held at the first value
    assert f.apply(10.5, 0.0, 0.0) == pytest.approx(100.0)
    assert f.apply(11.0, 0.0, 0.0) == pytest.approx(200.0)
    assert f.apply(11.5, 0.0, 0.0) == pytest.approx(300.0)
    assert f.apply(11.75, 0.0, 0.0) == pytest.approx(50.0)
    assert f.apply(12.0, 1.0, 0.0) == pytest.approx(-199.0)
    assert f.apply(99.0, 0.0, 0.0) == pytest.approx(-200.0)  # held at the last value


def test_piecewise_single_point_is_constant():
    f = make_fault({"kind": "piecewise", "sensor": "position", "points": [[1.0, 2e-3]]})
    assert f.apply(0.0, 0.0, 0.0) == pytest.approx(2e-3)
    assert f.apply(5.0, 0.0, 0.0) == pytest.approx(2e-3)


def test_piecewise_reproduces_paper_profile():
    f = make_fault({"kind": "piecewise", "sensor": "rod_pressure", "points": [list(p) for p in PAPER_EQ39_BREAKPOINTS]})
    for t in np.linspace(0.0, 26.0, 261):
        assert f.apply(float(t), 0.0, 0.0) == pytest.approx(paper_eq39_pa(float(t)), abs=1e-6)


# --------------------------------------------------------------------------------------------
# stuck, delay
# --------------------------------------------------------------------------------------------
def test_stuck_freezes_last_healthy_before_onset():
    onset_k, end_k = 100, 300
    f = make_fault({"kind": "stuck", "sensor": "rod_pressure", "onset_s": onset_k * T,
                    "duration_s": (end_k - onset_k) * T})
    # value_in differs from healthy: stuck must use the healthy history
    ts, hs, outs = run(f, 400, value_in=lambda k: healthy_rod(k) + 1.0)
    last_healthy = hs[onset_k - 1]
    assert all(o == healthy_rod(k) + 1.0 for k, o in enumerate(outs[:onset_k]))
    assert all(o == last_healthy for o in outs[onset_k:end_k])
    assert all(o == healthy_rod(k) + 1.0 for k, o in enumerate(outs[end_k:], start=end_k))


def test_stuck_without_prior_sample_freezes_first_value_at_onset():
    f = make_fault({"kind": "stuck", "sensor": "position", "onset_s": 0.0})
    _, hs, outs = run(f, 50)
    assert outs == [hs[0]] * 50


def test_stuck_reset_forgets_frozen_value():
    f = make_fault({"kind": "stuck", "sensor": "position"})
    assert f.apply(0.0, 1.0, 1.0) == 1.0
    assert f.apply(0.001, 2.0, 2.0) == 1.0
    f.reset()
    assert f.apply(0.0, 5.0, 5.0) == 5.0


@pytest.mark.parametrize("n", [1, 3, 20])
def test_delay_by_n_samples(n):
    onset_k = 50
    f = make_fault({"kind": "delay", "sensor": "rod_pressure", "samples": n, "onset_s": onset_k * T,
                    "duration_s": 100 * T})
    _, hs, outs = run(f, 200, value_in=lambda k: -1.0)
    assert outs[:onset_k] == [-1.0] * onset_k          # pass-through of value_in before onset
    for k in range(onset_k, onset_k + 100):            # history was kept before the onset
        assert outs[k] == hs[k - n]
    assert outs[onset_k + 100:] == [-1.0] * (200 - onset_k - 100)


def test_delay_uses_oldest_available_before_enough_history():
    f = make_fault({"kind": "delay", "sensor": "position", "samples": 5})
    _, hs, outs = run(f, 10)
    assert outs[:6] == [hs[0]] * 6
    assert outs[6:] == hs[1:5]
    f.reset()
    assert f.apply(0.0, 42.0, 42.0) == 42.0


# --------------------------------------------------------------------------------------------
# noise, dropout
# --------------------------------------------------------------------------------------------
def _noise(**kw):
    spec = {"kind": "noise", "sensor": "rod_pressure", "magnitude": 2000.0}
    spec.update(kw)
    return make_fault(spec)


def test_noise_uniform_bounded_zero_mean_and_deterministic():
    f = _noise(distribution="uniform", seed=3)
    _, _, a = run(f, 20000, healthy=lambda k: 0.0)
    a = np.array(a)
    assert np.all(np.abs(a) <= 2000.0)
    assert np.max(np.abs(a)) > 1990.0
    assert abs(a.mean()) < 30.0
    assert a.std() == pytest.approx(2000.0 / math.sqrt(3.0), rel=0.02)
    g = _noise(distribution="uniform", seed=3)
    _, _, b = run(g, 20000, healthy=lambda k: 0.0)
    assert np.array_equal(a, b)
    f.reset()
    _, _, c = run(f, 20000, healthy=lambda k: 0.0)
    assert np.array_equal(a, c)
    _, _, d = run(_noise(distribution="uniform", seed=4), 20000, healthy=lambda k: 0.0)
    assert not np.array_equal(a, d)


def test_noise_gaussian_std():
    _, _, a = run(_noise(distribution="gaussian", magnitude=500.0, seed=1), 40000, healthy=lambda k: 0.0)
    a = np.array(a)
    assert a.std() == pytest.approx(500.0, rel=0.02)
    assert abs(a.mean()) < 10.0


def test_noise_default_distribution_and_seed():
    s = _noise().spec
    assert s["distribution"] == "uniform" and s["seed"] == 0


def test_noise_only_inside_window_and_independent_of_samples_before_onset():
    f = _noise(onset_s=100 * T, duration_s=100 * T, seed=7)
    _, hs, outs = run(f, 300)
    assert outs[:100] == hs[:100] and outs[200:] == hs[200:]
    assert all(o != h for o, h in zip(outs[100:200], hs[100:200]))
    g = _noise(onset_s=100 * T, duration_s=100 * T, seed=7)
    _, hs2, outs2 = run(g, 150, t0=100 * T)  # no samples before onset
    np.testing.assert_array_equal(np.subtract(outs2[:100], hs2[:100]), np.subtract(outs[100:200], hs[100:200]))


def _dropout(**kw):
    spec = {"kind": "dropout", "sensor": "rod_pressure", "mean_on_s": 0.05, "mean_off_s": 0.5, "seed": 0}
    spec.update(kw)
    return make_fault(spec)


def _in_spans(t, spans):
    return any(a <= t < b for a, b in spans)


def test_dropout_zero_mode_reads_zero_in_spans():
    f = _dropout(mode="zero", onset_s=1.0, duration_s=10.0)
    ts, hs, outs = run(f, 12000)
    spans = f.spans(12.0)
    assert len(spans) > 5
    assert all(1.0 <= a < b <= 11.0 for a, b in spans)
    for t, h, o in zip(ts, hs, outs):
        assert o == (0.0 if _in_spans(t, spans) else h)


def test_dropout_hold_mode_holds_last_output_before_span():
    f = _dropout(mode="hold")
    ts, hs, outs = run(f, 10000)
    spans = f.spans(10.0)
    assert len(spans) > 5
    n_checked = 0
    for a, b in spans:
        idx = [k for k, t in enumerate(ts) if a <= t < b]
        if not idx:
            continue
        before = outs[idx[0] - 1]
        assert before == hs[idx[0] - 1]   # the sample before a span is healthy
        assert all(outs[k] == before for k in idx)
        n_checked += 1
    assert n_checked > 5
    for t, h, o in zip(ts, hs, outs):
        if not _in_spans(t, spans):
            assert o == h


def test_dropout_duty_cycle_and_determinism():
    f = _dropout(mode="zero", mean_on_s=0.05, mean_off_s=0.2, seed=11)
    _, _, outs = run(f, 200000, healthy=lambda k: 1.0)
    frac = outs.count(0.0) / len(outs)
    assert frac == pytest.approx(0.05 / (0.05 + 0.2), abs=0.03)
    g = _dropout(mode="zero", mean_on_s=0.05, mean_off_s=0.2, seed=11)
    _, _, outs2 = run(g, 200000, healthy=lambda k: 1.0)
    assert outs == outs2
    h = _dropout(mode="zero", mean_on_s=0.05, mean_off_s=0.2, seed=12)
    assert h.spans(200.0) != g.spans(200.0)


def test_dropout_spans_independent_of_sample_rate():
    f = _dropout(mode="zero")
    g = _dropout(mode="zero")
    ts1, _, o1 = run(f, 5000, dt=1e-3, healthy=lambda k: 1.0)
    ts2, _, o2 = run(g, 2500, dt=2e-3, healthy=lambda k: 1.0)
    assert f.spans(5.0) == g.spans(5.0)
    d1 = dict(zip([round(t, 9) for t in ts1], o1))
    assert all(d1[round(t, 9)] == o for t, o in zip(ts2, o2))


def test_dropout_reset_reproduces():
    f = _dropout(mode="zero")
    _, _, a = run(f, 3000)
    f.reset()
    _, _, b = run(f, 3000)
    assert a == b


# --------------------------------------------------------------------------------------------
# composition and FaultSet
# --------------------------------------------------------------------------------------------
def test_composition_order_matters():
    bias_then_gain = FaultSet.from_specs([
        {"kind": "bias", "sensor": "rod_pressure", "magnitude": 1000.0},
        {"kind": "gain", "sensor": "rod_pressure", "gain": 0.5}])
    gain_then_bias = FaultSet.from_specs([
        {"kind": "gain", "sensor": "rod_pressure", "gain": 0.5},
        {"kind": "bias", "sensor": "rod_pressure", "magnitude": 1000.0}])
    assert bias_then_gain.apply_array(0.0, (0.0, 0.0, 1.0e5))[2] == pytest.approx(50500.0)
    assert gain_then_bias.apply_array(0.0, (0.0, 0.0, 1.0e5))[2] == pytest.approx(51000.0)


def test_stuck_after_bias_discards_the_bias_but_bias_after_stuck_adds():
    a = FaultSet.from_specs([{"kind": "bias", "sensor": "position", "magnitude": 0.01},
                             {"kind": "stuck", "sensor": "position", "onset_s": 2 * T}])
    b = FaultSet.from_specs([{"kind": "stuck", "sensor": "position", "onset_s": 2 * T},
                             {"kind": "bias", "sensor": "position", "magnitude": 0.01}])
    out_a = [a.apply_array(k * T, (0.001 * k, 0.0, 0.0))[0] for k in range(5)]
    out_b = [b.apply_array(k * T, (0.001 * k, 0.0, 0.0))[0] for k in range(5)]
    assert out_a == pytest.approx([0.01, 0.011, 0.001, 0.001, 0.001])
    assert out_b == pytest.approx([0.01, 0.011, 0.011, 0.011, 0.011])


def test_faults_on_other_sensors_are_independent():
    fs = FaultSet.from_specs([
        {"kind": "bias", "sensor": "position", "magnitude": 1e-3},
        {"kind": "bias", "sensor": "head_pressure", "magnitude": 100.0, "onset_s": 1.0},
        {"kind": "gain", "sensor": "rod_pressure", "gain": 2.0}])
    out = fs.apply_array(0.5, (0.01, 2.0e5, 3.0e5))
    assert out == pytest.approx((0.011, 2.0e5, 6.0e5))
    assert all(type(v) is float for v in out)
    d = fs.apply(1.0, {"position": 0.01, "head_pressure": 2.0e5, "rod_pressure": 3.0e5})
    assert list(d) == list(SENSOR_NAMES)
    assert d == pytest.approx({"position": 0.011, "head_pressure": 2.001e5, "rod_pressure": 6.0e5})
    assert fs.active_sensors(0.5) == ("position", "rod_pressure")
    assert fs.active_sensors(1.0) == SENSOR_NAMES


def test_empty_faultset_passes_through():
    fs = FaultSet()
    assert len(fs) == 0 and fs.specs() == [] and fs.active_sensors(0.0) == ()
    assert fs.apply_array(0.0, (1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)


def test_add_clear_specs_reset():
    fs = FaultSet()
    f = fs.add({"kind": "bias", "sensor": "rod_pressure", "magnitude": 5.0, "name": "rod_bias"})
    assert f.name == "rod_bias" and len(fs) == 1
    fs.add({"kind": "delay", "sensor": "rod_pressure", "samples": 2})
    specs = fs.specs()
    assert [s["kind"] for s in specs] == ["bias", "delay"]
    assert specs[1]["name"] == "rod_pressure_delay"
    specs[0]["magnitude"] = 1e9  # a copy
    assert fs.faults[0].spec["magnitude"] == 5.0
    # delay discards the bias (acts on healthy history)
    assert [fs.apply_array(k * T, (0.0, 0.0, float(k)))[2] for k in range(4)] == [0.0, 0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="time went backwards"):
        fs.apply_array(0.0, (0.0, 0.0, 0.0))
    fs.reset()
    assert fs.apply_array(0.0, (0.0, 0.0, 7.0))[2] == 7.0
    fs.clear()
    assert len(fs) == 0
    assert fs.apply_array(0.0, (0.0, 0.0, 7.0)) == (0.0, 0.0, 7.0)


def test_apply_dict_requires_known_sensors():
    fs = FaultSet()
    with pytest.raises(ValueError, match="rod_pressure"):
        fs.apply(0.0, {"position": 0.0, "head_pressure": 0.0})
    with pytest.raises(ValueError, match="'speed'"):
        fs.apply(0.0, {"position": 0.0, "head_pressure": 0.0, "rod_pressure": 0.0, "speed": 1.0})


def test_injected():
    assert injected(3.5, 1.0) == 2.5
    assert injected((1.0, 2.0, 10.0), (1.0, 1.5, 4.0)) == (0.0, 0.5, 6.0)
    assert injected({"rod_pressure": 3.0e5 + 6000.0}, {"rod_pressure": 3.0e5}) == {"rod_pressure": 6000.0}
    np.testing.assert_allclose(injected(np.array([2.0, 3.0]), np.array([1.0, 1.0])), [1.0, 2.0])
    with pytest.raises(ValueError, match="3 values"):
        injected((1.0, 2.0, 3.0), (1.0, 2.0))


def test_from_yaml(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"name": "x", "faults": [
        {"kind": "bias", "sensor": "position", "magnitude": 0.002},
        {"kind": "ramp", "sensor": "head_pressure", "rate": 10.0}]}))
    fs = FaultSet.from_yaml(p)
    assert [f.kind for f in fs.faults] == ["bias", "ramp"]
    assert fs.apply_array(2.0, (0.0, 0.0, 0.0)) == pytest.approx((0.002, 20.0, 0.0))
    none = tmp_path / "none.yaml"
    none.write_text("name: healthy\n")
    assert len(FaultSet.from_yaml(none)) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("faults:\n  - {kind: bias, sensor: rod_pressure}\n")
    with pytest.raises(ValueError, match=r"bad\.yaml: faults\[0\]: fault 'rod_pressure_bias': missing required field 'magnitude'"):
        FaultSet.from_yaml(bad)
    notlist = tmp_path / "notlist.yaml"
    notlist.write_text("faults: {kind: bias}\n")
    with pytest.raises(ValueError, match="'faults' must be a list"):
        FaultSet.from_yaml(notlist)
    with pytest.raises(ValueError, match="file not found"):
        FaultSet.from_yaml(tmp_path / "missing.yaml")
    typo = tmp_path / "typo.yaml"  # ~/start_scenario answered '0 fault(s) from typo.yaml', success
    typo.write_text("fault:\n  - {kind: bias, sensor: rod_pressure, magnitude: 6000.0}\n")
    with pytest.raises(ValueError, match=r"typo\.yaml: no 'faults' list; did you mean 'faults' for 'fault'\?"):
        FaultSet.from_yaml(typo)
    anchors = tmp_path / "anchors.yaml"  # two edits away: another key, not a typo
    anchors.write_text("defaults: &d {kind: bias}\nname: x\n")
    assert len(FaultSet.from_yaml(anchors)) == 0


# --------------------------------------------------------------------------------------------
# scenario example files
# --------------------------------------------------------------------------------------------
SCENARIO_KINDS = ("bias", "ramp", "stuck", "gain", "noise", "dropout", "delay", "piecewise")


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_scenario_file_loads(kind):
    path = SCENARIO_DIR / f"faults_{kind}.yaml"
    doc = yaml.safe_load(path.read_text())
    assert doc["name"] == kind
    fs = FaultSet.from_yaml(path)
    assert len(fs) == 1
    (spec,) = fs.specs()
    assert spec["kind"] == kind and spec["sensor"] == "rod_pressure"
    assert spec == validate_fault_spec(doc["faults"][0])
    onset, end = spec["onset_s"], spec["onset_s"] + spec["duration_s"]
    assert fs.active_sensors(onset) == ("rod_pressure",)
    assert fs.active_sensors(end) == ()


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_scenario_file_injects_inside_window_only(kind):
    path = SCENARIO_DIR / f"faults_{kind}.yaml"
    fs = FaultSet.from_yaml(path)
    (spec,) = fs.specs()
    dur = yaml.safe_load(path.read_text())["duration_s"]
    n = int(round(dur / T)) + 1
    t = np.arange(n) * T
    h = 3.0e5 + 2.0e4 * np.sin(1.25 * t)
    inj = np.array([fs.apply_array(float(tk), (0.0, 0.0, float(hk)))[2] for tk, hk in zip(t, h)]) - h
    active = (t >= spec["onset_s"]) & (t < spec["onset_s"] + spec["duration_s"])
    assert np.all(inj[~active] == 0.0)
    assert np.max(np.abs(inj[active])) > 0.0
    a_t, a_h, a_inj = t[active], h[active], inj[active]
    if kind == "bias":
        np.testing.assert_allclose(a_inj, spec["magnitude"])
    elif kind == "ramp":
        np.testing.assert_allclose(a_inj, np.clip(spec["rate"] * (a_t - spec["onset_s"]),
                                                  -spec["max_abs"], spec["max_abs"]), atol=1e-6)
    elif kind == "stuck":
        np.testing.assert_allclose(a_inj + a_h, h[~active & (t < spec["onset_s"])][-1])
    elif kind == "gain":
        np.testing.assert_allclose(a_inj, (spec["gain"] - 1.0) * a_h, rtol=1e-9)
    elif kind == "noise":
        assert np.max(np.abs(a_inj)) <= spec["magnitude"]
    elif kind == "dropout":
        dropped = a_inj != 0.0
        assert 0.0 < dropped.mean() < 0.5
    elif kind == "delay":
        k0 = int(np.argmax(active))
        np.testing.assert_allclose(a_inj + a_h, h[k0 - spec["samples"]: k0 - spec["samples"] + len(a_h)])
    elif kind == "piecewise":
        pts = np.array(spec["points"])
        np.testing.assert_allclose(a_inj, np.interp(a_t - spec["onset_s"], pts[:, 0], pts[:, 1]), atol=1e-6)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
def test_validate_fills_defaults_and_is_idempotent():
    for kind in FAULT_KINDS:
        base = {"kind": kind, "sensor": "head_pressure"}
        extra = {"bias": {"magnitude": 1.0}, "ramp": {"rate": 1.0}, "gain": {"gain": 0.9},
                 "noise": {"magnitude": 1.0}, "dropout": {"mean_on_s": 0.1, "mean_off_s": 1.0},
                 "delay": {"samples": 3}, "piecewise": {"points": [[0, 0], [1, 2]]}}.get(kind, {})
        spec = validate_fault_spec({**base, **extra})
        assert list(spec)[:5] == ["kind", "sensor", "name", "onset_s", "duration_s"]
        assert spec["onset_s"] == 0.0 and spec["duration_s"] == math.inf
        assert validate_fault_spec(spec) == spec
        assert make_fault(spec).kind == kind
    s = validate_fault_spec({"kind": "dropout", "sensor": "position", "mean_on_s": 1, "mean_off_s": 2})
    assert s["mode"] == "hold" and s["seed"] == 0 and isinstance(s["mean_on_s"], float)
    p = validate_fault_spec({"kind": "piecewise", "sensor": "rod_pressure", "points": [(0, 1), (2, 3)]})
    assert p["points"] == [[0.0, 1.0], [2.0, 3.0]]


def test_validate_does_not_mutate_input():
    spec = {"kind": "bias", "sensor": "rod_pressure", "magnitude": 1}
    validate_fault_spec(spec)
    assert spec == {"kind": "bias", "sensor": "rod_pressure", "magnitude": 1}


BAD_SPECS = [
    ({"kind": "bias", "sensor": "rod_pressure", "magnitude": 1.0, "duration_s": -1.0, "name": "rod_bias"},
     "fault 'rod_bias': duration_s must be >= 0, got -1.0"),
    ({"sensor": "rod_pressure"}, "missing required field 'kind'"),
    ({"kind": "explode", "sensor": "rod_pressure"}, "unknown kind 'explode'"),
    ({"kind": "bias", "sensor": "speed", "magnitude": 1.0}, "unknown sensor 'speed'"),
    ({"kind": "bias", "magnitude": 1.0}, "missing required field 'sensor'"),
    ({"kind": "bias", "sensor": "position", "magnitude": 1.0, "rate": 2.0}, "unknown field\\(s\\) 'rate'"),
    ({"kind": "bias", "sensor": "position"}, "missing required field 'magnitude'"),
    ({"kind": "bias", "sensor": "position", "magnitude": math.nan}, "magnitude must be finite, got nan"),
    ({"kind": "bias", "sensor": "position", "magnitude": math.inf}, "magnitude must be finite, got inf"),
    ({"kind": "bias", "sensor": "position", "magnitude": "6e3"}, "magnitude must be a number.*decimal point"),
    ({"kind": "bias", "sensor": "position", "magnitude": True}, "magnitude must be a number"),
    ({"kind": "bias", "sensor": "position", "magnitude": 1.0, "onset_s": math.inf}, "onset_s must be finite"),
    ({"kind": "bias", "sensor": "position", "magnitude": 1.0, "onset_s": -0.5}, "onset_s must be >= 0"),
    ({"kind": "bias", "sensor": "position", "magnitude": 1.0, "duration_s": math.nan}, "duration_s must be finite"),
    ({"kind": "bias", "sensor": "position", "magnitude": 1.0, "name": ""}, "name must be a non-empty string"),
    ({"kind": "ramp", "sensor": "position"}, "missing required field 'rate'"),
    ({"kind": "ramp", "sensor": "position", "rate": 1.0, "max_abs": 0.0}, "max_abs must be > 0"),
    ({"kind": "ramp", "sensor": "position", "rate": 1.0, "max_abs": math.inf}, "max_abs must be finite"),
    ({"kind": "gain", "sensor": "position", "gain": math.nan}, "gain must be finite"),
    ({"kind": "gain", "sensor": "position"}, "missing required field 'gain'"),
    ({"kind": "noise", "sensor": "position", "magnitude": -1.0}, "magnitude must be >= 0"),
    ({"kind": "noise", "sensor": "rod_pressure", "magnitude": 1.0, "distribution": "cauchy"}, "distribution must be one of"),
    ({"kind": "noise", "sensor": "rod_pressure", "magnitude": 1.0, "seed": -1}, "seed must be >= 0"),
    ({"kind": "noise", "sensor": "rod_pressure", "magnitude": 1.0, "seed": 1.5}, "seed must be an integer"),
    ({"kind": "dropout", "sensor": "position", "mean_on_s": 0.0, "mean_off_s": 1.0}, "mean_on_s must be > 0"),
    ({"kind": "dropout", "sensor": "position", "mean_on_s": 0.1, "mean_off_s": math.inf}, "mean_off_s must be finite"),
    ({"kind": "dropout", "sensor": "position", "mean_on_s": 0.1}, "missing required field 'mean_off_s'"),
    ({"kind": "dropout", "sensor": "position", "mean_on_s": 0.1, "mean_off_s": 1.0, "mode": "random"}, "mode must be one of"),
    ({"kind": "delay", "sensor": "position", "samples": 0}, "samples must be >= 1, got 0"),
    ({"kind": "delay", "sensor": "position", "samples": 2.0}, "samples must be an integer"),
    ({"kind": "delay", "sensor": "position"}, "missing required field 'samples'"),
    ({"kind": "piecewise", "sensor": "position", "points": []}, "points must be a non-empty list"),
    ({"kind": "piecewise", "sensor": "rod_pressure", "points": [[0, 0], [1, 1], [1, 2]]}, "strictly increasing"),
    ({"kind": "piecewise", "sensor": "position", "points": [[1, 0], [0.5, 1]]}, "strictly increasing"),
    ({"kind": "piecewise", "sensor": "position", "points": [[0, 0, 1]]}, "points\\[0\\] must be a pair"),
    ({"kind": "piecewise", "sensor": "position", "points": [[0, math.nan]]}, "points\\[0\\] value must be finite"),
    ({"kind": "piecewise", "sensor": "position", "points": [[-1.0, 0]]}, "points\\[0\\] t_rel_s must be >= 0"),
    ({"kind": "stuck", "sensor": "position", "magnitude": 1.0}, "unknown field\\(s\\) 'magnitude' for kind 'stuck'"),
    ({"kind": "paper_eq39", "sensor": "rod_pressure", "magnitude": math.nan}, "magnitude must be finite"),
]


@pytest.mark.parametrize("spec, msg", BAD_SPECS)
def test_validation_errors(spec, msg):
    with pytest.raises(ValueError, match=msg):
        validate_fault_spec(spec)
    with pytest.raises(ValueError, match=msg):
        make_fault(spec)


def test_validation_error_names_the_fault():
    with pytest.raises(ValueError, match="fault 'head_pressure_gain': gain must be finite"):
        make_fault({"kind": "gain", "sensor": "head_pressure", "gain": math.inf})


def test_non_mapping_spec_and_non_list_specs():
    with pytest.raises(ValueError, match="fault spec must be a mapping"):
        validate_fault_spec(["bias"])
    with pytest.raises(ValueError, match="faults must be a list"):
        FaultSet.from_specs({"kind": "bias"})
    with pytest.raises(ValueError, match=r"faults\[1\]: fault 'position_delay': samples must be >= 1"):
        FaultSet.from_specs([{"kind": "stuck", "sensor": "position"},
                             {"kind": "delay", "sensor": "position", "samples": 0}])


def test_every_kind_has_a_class():
    assert set(FAULT_KINDS) == {"paper_eq39", "bias", "ramp", "stuck", "gain", "noise", "dropout", "delay",
                                "piecewise"}
    for kind, cls in F._CLASSES.items():
        assert cls.kind == kind


# --------------------------------------------------------------------------------------------
# physical ranges of the fields, saturation of faulted readings (#9 items 1-3)
# --------------------------------------------------------------------------------------------
RANGE_SPECS = [
    # item 1: a huge integer made deque(maxlen=samples + 1) raise OverflowError in the injector
    ({"kind": "delay", "sensor": "rod_pressure", "samples": 9223372036854775807},
     r"samples = 9223372036854775807 is outside its range \[1, 1000\]"),
    ({"kind": "delay", "sensor": "rod_pressure", "samples": F.MAX_DELAY_SAMPLES + 1}, r"outside its range \[1, 1000\]"),
    # item 2: dropout means below one sample made DropoutFault.apply toggle for ever
    ({"kind": "dropout", "sensor": "rod_pressure", "mean_on_s": 1e-12, "mean_off_s": 1e-12},
     r"mean_on_s = 1e-12 is outside its range \[0.001, 3600\] \(s, at least one sample period"),
    ({"kind": "dropout", "sensor": "rod_pressure", "mean_on_s": 0.1, "mean_off_s": 1e-300},
     r"mean_off_s = 1e-300 is outside its range"),
    # item 3: finite values that made the output non-finite
    ({"kind": "noise", "sensor": "rod_pressure", "magnitude": 1e308},
     r"magnitude = 1e\+308 is outside its range \[0, 5e\+07\] \(Pa, 2 x the rod_pressure full scale"),
    ({"kind": "gain", "sensor": "rod_pressure", "gain": 1e308}, r"gain = 1e\+308 is outside its range \[0, 10\]"),
    ({"kind": "gain", "sensor": "rod_pressure", "gain": -0.5}, r"gain = -0.5 is outside its range \[0, 10\]"),
    ({"kind": "ramp", "sensor": "position", "rate": 1e308}, r"rate = 1e\+308 is outside its range"),
    ({"kind": "ramp", "sensor": "rod_pressure", "rate": 2e4}, r"over its longest duration of 3600 s"),
    ({"kind": "ramp", "sensor": "rod_pressure", "rate": 1e6, "duration_s": 100.0}, r"over its duration of 100 s"),
    ({"kind": "ramp", "sensor": "rod_pressure", "rate": 1e12, "max_abs": 1e4}, r"within one 0.001 s sample"),
    ({"kind": "ramp", "sensor": "rod_pressure", "rate": 1.0, "max_abs": 1e308}, r"max_abs = 1e\+308 is outside"),
    ({"kind": "bias", "sensor": "rod_pressure", "magnitude": 1e308}, r"magnitude = 1e\+308 is outside its range"),
    ({"kind": "bias", "sensor": "position", "magnitude": -0.2}, r"\[-0.14, 0.14\] \(m, 2 x the position full scale"),
    ({"kind": "paper_eq39", "sensor": "rod_pressure", "magnitude": 1e308}, r"x the Eq. \(39\) profile"),
    ({"kind": "piecewise", "sensor": "head_pressure", "points": [[0.0, 0.0], [1.0, 1e308]]},
     r"points\[1\] value = 1e\+308 is outside its range"),
    ({"kind": "noise", "sensor": "rod_pressure", "magnitude": 1.0, "seed": 2 ** 64}, r"seed = .* is outside its range"),
    ({"kind": "bias", "sensor": "rod_pressure", "magnitude": "nan"}, r"YAML writes NaN as \.nan"),
]


@pytest.mark.parametrize("spec, msg", RANGE_SPECS)
def test_fields_outside_their_physical_range_are_refused(spec, msg):
    with pytest.raises(ValueError, match=msg):
        make_fault(spec)


def test_ranges_accept_the_shipped_scenarios_and_the_edges():
    for p in sorted(SCENARIO_DIR.glob("*.yaml")):
        FaultSet.from_yaml(p)                                 # none of the shipped faults is refused
    lim = F.fault_size_limit("rod_pressure")
    make_fault({"kind": "bias", "sensor": "rod_pressure", "magnitude": -lim})
    make_fault({"kind": "gain", "sensor": "rod_pressure", "gain": 0.0})
    make_fault({"kind": "gain", "sensor": "rod_pressure", "gain": F.GAIN_MAX})
    make_fault({"kind": "delay", "sensor": "rod_pressure", "samples": F.MAX_DELAY_SAMPLES})
    make_fault({"kind": "ramp", "sensor": "rod_pressure", "rate": lim / 10.0, "duration_s": 10.0})
    make_fault({"kind": "dropout", "sensor": "rod_pressure", "mean_on_s": 1e-3, "mean_off_s": 1e-3})
    # the sample period given by the caller is the dropout minimum
    with pytest.raises(ValueError, match=r"at least one sample period of 0.01 s"):
        validate_fault_spec({"kind": "dropout", "sensor": "rod_pressure", "mean_on_s": 5e-3, "mean_off_s": 1.0},
                            sample_period_s=0.01)


def test_dropout_apply_cannot_loop_forever_even_on_an_unvalidated_spec():
    """#9 item 2: a tiny mean (bypassing validation) once made apply() spin for ever."""
    f = _dropout(mode="zero")
    f._spec["mean_on_s"] = f._spec["mean_off_s"] = 1e-300
    f.reset()
    import time
    t0 = time.monotonic()
    out = [f.apply(k * 1e-3, 1.0, 1.0) for k in range(1, 200)]
    assert time.monotonic() - t0 < 5.0
    assert set(out) <= {0.0, 1.0}


def test_faulted_readings_saturate_at_the_sensor_range_and_healthy_ones_pass():
    lo_p, hi_p = F.SENSOR_RANGES["position"]
    lo_h, hi_h = F.SENSOR_RANGES["head_pressure"]
    fs = FaultSet.from_specs([
        {"kind": "gain", "sensor": "head_pressure", "gain": F.GAIN_MAX},            # 10 x 5 MPa = 50 MPa
        {"kind": "bias", "sensor": "position", "magnitude": -0.1}])                # -> below -35 mm
    y = fs.apply_array(0.0, (0.01, 5e6, 1e308))
    assert y == (lo_p, hi_h, 1e308)          # faulted sensors saturate; the unfaulted rod sensor passes
    noise = FaultSet.from_specs([{"kind": "noise", "sensor": "rod_pressure", "magnitude": 5e7, "seed": 1}])
    outs = [noise.apply_array(k * 1e-3, (0.0, 0.0, 3e5))[2] for k in range(2000)]
    assert min(outs) == 0.0 and max(outs) == F.SENSOR_RANGES["rod_pressure"][1]
    assert all(F.in_range("rod_pressure", v) for v in outs)
    # a ramp that would leave the range is held at its end
    ramp = FaultSet.from_specs([{"kind": "ramp", "sensor": "head_pressure", "rate": 1e4}])
    assert ramp.apply_array(3600.0, (0.0, 5e6, 0.0))[1] == hi_h
    assert lo_h == 0.0


def test_a_faults_list_is_bounded(tmp_path):
    """A 250-kB faults file of 50000 aliases of one fault was accepted as scenario_faults: 4 s to
    validate in the injector's parameter callback (its only thread) and 13.5 ms per sample after.
    At most MAX_FAULTS, refused before any is built; a scenario likewise."""
    import time

    from eha_ftc_ros.core.faults import MAX_FAULTS
    from eha_ftc_ros.core.params import ConfigError
    from eha_ftc_ros.core.simulate import Scenario
    p = tmp_path / "many.yaml"
    p.write_text("a0: &a0 {kind: bias, sensor: rod_pressure, magnitude: 1.0}\nfaults: ["
                 + ", ".join(["*a0"] * 50000) + "]\n")
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="50000 faults, at most 100"):
        FaultSet.from_yaml(p)
    print(f"\nrefused in {time.monotonic() - t0:.2f} s (the YAML parse)")
    ok = [{"kind": "bias", "sensor": "rod_pressure", "magnitude": 1.0, "onset_s": 0.01 * i} for i in range(MAX_FAULTS)]
    assert len(FaultSet.from_specs(ok)) == MAX_FAULTS
    with pytest.raises(ConfigError, match="101 faults"):
        FaultSet.from_specs(ok + ok[:1])
    doc = yaml.safe_load((SCENARIO_DIR / "paper.yaml").read_text())
    doc["faults"] = ok + ok[:1]
    with pytest.raises(ConfigError, match="scenario paper: 101 faults, at most 100"):
        Scenario.from_dict(doc)


def test_a_typo_in_a_fault_field_is_named_with_the_field_meant():
    """`sensr: rod_pressure` was reported for fault '?_paper_eq39', with no hint."""
    with pytest.raises(ValueError) as err:
        validate_fault_spec({"kind": "paper_eq39", "sensr": "rod_pressure"})
    msg = str(err.value)
    assert msg.startswith("fault 'paper_eq39': unknown field(s) 'sensr' for kind 'paper_eq39', did you mean 'sensor'?")
    assert "?_" not in msg
