import copy

import numpy as np
import pytest
import yaml

from eha_ftc_ros.core.analysis import IllPosedError
from eha_ftc_ros.core.params import ConfigError, load_plant_config
from eha_ftc_ros.core.synthesis import (EstimatorConfig, GainsError, SynthesisError, build_design, check_gains,
                                        load_gains, solve_lmi)
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_rod_side_config_is_well_posed_and_lmi_verifies(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig())
    assert d.analysis.rank_E_Cbar == 5 and d.analysis.observability_rank == 5
    assert d.analysis.pbh_margin > 1e-2
    g = solve_lmi(d)
    c = g.certificate
    assert c["verified"] and c["lmi_max_eig"] < 0 and c["p_min_eig"] > 0 and c["rho_N"] < 1
    N = d.aug.Aobs - g.K @ d.aug.Cbar
    assert np.max(np.abs(np.linalg.eigvals(N))) == pytest.approx(c["rho_N"], rel=1e-6)


def test_head_side_fault_with_pressures_only_is_refused(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig(faulty_sensors=("head_pressure",)))
    assert d.analysis.pbh_margin < 1e-4
    with pytest.raises(IllPosedError, match="add 'position' to measured_outputs"):
        solve_lmi(d)


def test_head_side_fault_with_position_is_feasible(plant_cfg):
    sc = dict(EstimatorConfig().scaling, fault_pa=1e5)
    d = build_design(plant_cfg, EstimatorConfig(measured_outputs=("position", "head_pressure", "rod_pressure"),
                                                faulty_sensors=("head_pressure",), lipschitz_phi=0.01, scaling=sc))
    assert d.analysis.pbh_margin > 1e-3
    assert solve_lmi(d).certificate["rho_N"] < 1


def test_infeasible_lipschitz_bound_is_reported(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig(lipschitz_phi=0.5))
    with pytest.raises(SynthesisError, match="infeasible|verification failed"):
        solve_lmi(d)


def test_shipped_gains_match_config_and_tampering_is_caught(plant_cfg):
    d = build_design(plant_cfg, EstimatorConfig())
    sec = load_gains(CONFIG / "uio_gains.yaml", d)
    assert sec["K"].shape == (5, 2)
    raw = yaml.safe_load((CONFIG / "uio_gains.yaml").read_text())["estimator"]["ros__parameters"]
    bad = copy.deepcopy(raw)
    bad["gains"]["K"][0] *= 1.5
    with pytest.raises(GainsError, match="edited"):
        check_gains(bad, d)
    other = build_design(plant_cfg.__class__(plant_cfg.plant.replace(mass_kg=41.0), 0.001), EstimatorConfig())
    with pytest.raises(GainsError, match="another plant/estimator configuration"):
        check_gains(raw, other)
    bad = copy.deepcopy(raw)
    del bad["gains"]["K_rows"]
    with pytest.raises(GainsError, match="malformed"):
        check_gains(bad, d)


def test_bad_configs_get_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown sensor"):
        EstimatorConfig(measured_outputs=("head_pressure", "flow"))
    with pytest.raises(ConfigError, match="lipschitz_phi"):
        EstimatorConfig(lipschitz_phi=float("nan"))
    with pytest.raises(ConfigError, match="not in measured_outputs"):
        EstimatorConfig(measured_outputs=("head_pressure",), faulty_sensors=("rod_pressure",))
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
