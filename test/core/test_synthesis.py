import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from eha_ftc_ros.core.analysis import IllPosedError
from eha_ftc_ros.core.params import ConfigError, load_plant_config
from eha_ftc_ros.core.synthesis import (EstimatorConfig, GainsError, SynthesisError, build_design, check_gains,
                                        closed_error_matrix, load_gains, solve_lmi, steady_fault_noise_gain)

CONFIG = Path(__file__).resolve().parents[2] / "config"
#: a small region and grid keep these unit tests fast (the shipped design: test/robustness)
SMALL = {"position_m": [-0.01, 0.01], "velocity_m_s": [-0.02, 0.02], "head_pressure_offset_pa": [-2e4, 2e4],
         "rod_pressure_offset_pa": [-5e3, 5e3], "design_points": [3, 3, 2, 2], "verify_points": [7, 7, 3, 3]}
HEAD = dict(measured_outputs=("position", "head_pressure", "rod_pressure"), faulty_sensors=("head_pressure",))
HEAD_SCALING = {**EstimatorConfig().scaling, "fault_pa": 1e5}


def test_rod_side_config_is_well_posed_and_lmi_verifies(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig(region=SMALL))
    assert d.analysis.rank_Fs == 1 and d.analysis.observability_rank == 5
    assert d.analysis.pbh_margin > 1e-2
    g = solve_lmi(d)
    c = g.certificate
    assert c["verified"] and c["quadratic_stability_max_eig"] < 0 and c["p_min_eig"] > 0
    assert c["verify_grid_points"] == 441 >= 10 * c["design_grid_points"] == 10 * 36
    # independent check: the certified P contracts at every verification point, rho(N) < 1 at the nominal point
    _, mats = d.grid_jacobians("verify")
    for A in mats:
        N = closed_error_matrix(d, g.K_scaled, A)
        assert np.max(np.linalg.eigvalsh(N.T @ g.P @ N - g.P)) < 0
    N0 = closed_error_matrix(d, g.K_scaled, d.scaled_abar(d.A_d))
    assert np.max(np.abs(np.linalg.eigvals(N0))) == pytest.approx(c["rho_N"], rel=1e-9) and c["rho_N"] < 1


def test_fault_estimate_filters_noise_more_at_lower_bandwidth(plant_cfg):
    gains = {}
    for bw in (2.0, 20.0):
        d = build_design(plant_cfg, EstimatorConfig(region=SMALL, fault_bandwidth_hz=bw))
        gains[bw] = steady_fault_noise_gain(d, solve_lmi(d).K)
    # RMS fault-estimate error per unit RMS noise: < 1 (noise attenuated), lower for the slower estimate
    assert gains[2.0] < gains[20.0] < 1.0


def test_head_side_fault_with_pressures_only_is_refused(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig(faulty_sensors=("head_pressure",), region=SMALL))
    assert d.analysis.pbh_margin < 1e-4
    with pytest.raises(IllPosedError, match="add 'position' to measured_outputs"):
        solve_lmi(d)


def test_head_side_fault_with_position_is_feasible(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig(**HEAD, scaling=HEAD_SCALING, region=SMALL))
    assert d.analysis.pbh_margin > 1e-3
    assert solve_lmi(d).certificate["worst_rho_N"] < 1


def test_a_region_too_large_for_one_lyapunov_function_is_refused(plant_cfg):
    # into the pilot-opening regime of the head-side check valve (rod offset +1 bar): no common P
    big = {**SMALL, "velocity_m_s": [-0.045, 0.045], "rod_pressure_offset_pa": [-1e5, 1e5]}
    d = build_design(plant_cfg, EstimatorConfig(region=big, rho_max=0.999))
    with pytest.raises(SynthesisError, match="infeasible|failed|verification"):
        solve_lmi(d)


def test_shipped_gains_match_config_and_tampering_is_caught(plant_cfg):
    est = EstimatorConfig.from_params(yaml.safe_load((CONFIG / "estimator.yaml").read_text())["estimator"]["ros__parameters"])
    d = build_design(plant_cfg, est)
    sec = load_gains(CONFIG / "uio_gains.yaml", d)
    assert sec["K"].shape == (5, 2)
    raw = yaml.safe_load((CONFIG / "uio_gains.yaml").read_text())["estimator"]["ros__parameters"]
    bad = copy.deepcopy(raw)
    bad["gains"]["K"][4] *= 1.5
    with pytest.raises(GainsError, match="edited"):
        check_gains(bad, d)
    other = build_design(plant_cfg.__class__(plant_cfg.plant.replace(mass_kg=41.0), 0.001), est)
    with pytest.raises(GainsError, match="another plant/estimator configuration"):
        check_gains(raw, other)
    bad = copy.deepcopy(raw)
    del bad["gains"]["K_rows"]
    with pytest.raises(GainsError, match="malformed"):
        check_gains(bad, d)


def test_bad_configs_get_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown sensor"):
        EstimatorConfig(measured_outputs=("head_pressure", "flow"))
    with pytest.raises(ConfigError, match="fault_bandwidth_hz"):
        EstimatorConfig(fault_bandwidth_hz=float("nan"))
    with pytest.raises(ConfigError, match="not in measured_outputs"):
        EstimatorConfig(measured_outputs=("head_pressure",), faulty_sensors=("rod_pressure",))
    with pytest.raises(ConfigError, match="10x the design grid"):
        EstimatorConfig(region={**SMALL, "verify_points": [3, 3, 2, 2]})
    with pytest.raises(ConfigError, match="low <= high"):
        EstimatorConfig(region={**SMALL, "position_m": [0.01, -0.01]})
    text = (CONFIG / "eha_params.yaml").read_text()
    p = tmp_path / "nan.yaml"
    p.write_text(text.replace("mass_kg: 40.0", "mass_kg: .nan"))
    with pytest.raises(ConfigError, match="mass_kg must be finite"):
        load_plant_config(p)
    p.write_text(text.replace("mass_kg: 40.0", "mass_kg: 40.0\n      wheel_count: 4"))
    with pytest.raises(ConfigError, match="unknown plant parameter"):
        load_plant_config(p)
    p.write_text(text.replace("rod_diameter_m: 0.016", "rod_diameter_m: 0.05"))
    with pytest.raises(ConfigError, match="smaller than"):
        load_plant_config(p)
    p.write_text("plant: [1, 2")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_plant_config(p)


def test_progress_lines_count_from_the_phase_start_not_from_before_it(capsys):
    """synthesize_gains printed `verification grid: 1/4900 (0 %), 40 s, ETA 196062 s`: the bar's
    clock started before the LMI solve, and the solve's time was taken for the first point."""
    import re
    import time

    from eha_ftc_ros.cli.synthesize_gains import progress_bar
    cb = progress_bar("verification grid")
    time.sleep(0.5)                       # the solve before the first point
    for done in range(1, 101):
        time.sleep(0.001)                 # ~1 ms a point: the whole grid takes ~0.1 s
        cb(done, 100)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "verification grid: 1/100 (1 %), 0 s, ETA ?", lines
    etas = [float(m.group(1)) for ln in lines if (m := re.search(r"ETA (\d+) s$", ln))]
    assert len(etas) == len(lines) - 1 and max(etas) <= 1, lines


def test_verification_checks_the_contraction_rate_and_the_h2_bound_in_numpy(plant_cfg):
    """The LMI asks for e'Pe to contract at rho_max and bounds the H2 norm (trace Z); the numpy
    verification checked neither (only N'PN < P).  Gains solved for rho_max = 0.9995, verified
    against a design asking for 0.95 (their worst frozen rho(N) is above it), must fail; and the H2
    norm computed in numpy must be below the solver's bound."""
    import dataclasses
    from eha_ftc_ros.core.synthesis import verify
    d = build_design(plant_cfg, EstimatorConfig(region=SMALL))
    g = solve_lmi(d)
    c = g.certificate
    assert c["verified"] and c["rate_max_eig"] < 0
    assert 0 < c["h2_verified_max"] <= c["h2_bound_scaled"]
    assert c["worst_rho_N"] > 0.95
    strict = dataclasses.replace(d, est=dataclasses.replace(d.est, rho_max=0.95))
    bad = verify(strict, g.P, g.K_scaled)
    assert not bad["verified"] and any("rho_max = 0.95" in r for r in bad["reasons"]), bad["reasons"]
    tight = verify(d, g.P, g.K_scaled, h2_bound=0.5 * c["h2_verified_max"])
    assert not tight["verified"] and any("exceeds the solver's bound" in r for r in tight["reasons"])


def test_a_region_faster_than_the_pump_is_one_synthesis_error(plant_cfg):
    """Half the pump displacement (an off-nominal plant): the region's 45 mm/s has no steady state.
    Before: a RuntimeError traceback from the equilibrium solver out of synthesize_gains."""
    import dataclasses
    half = dataclasses.replace(plant_cfg, plant=plant_cfg.plant.replace(
        pump_displacement_m3_per_rad=0.5 * plant_cfg.plant.pump_displacement_m3_per_rad))
    est = EstimatorConfig.from_params(yaml.safe_load((CONFIG / "estimator.yaml").read_text())["estimator"]["ros__parameters"])
    with pytest.raises(SynthesisError, match=r"no steady state at x = -28.0 mm, v = -45.0 mm/s.*pump-limited speed"):
        solve_lmi(build_design(half, est))
