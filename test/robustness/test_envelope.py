"""Issue 10's robustness set: every corner of the declared envelope at least once (5-s runs), and
the certificate of the shipped gains re-checked independently on its verification grid."""
from pathlib import Path

import numpy as np
import pytest

from eha_ftc_ros.core.calibration import load_envelope, load_uncertainty
from eha_ftc_ros.core.params import load_plant_config, read_ros_params
from eha_ftc_ros.core.robustness import check_case, envelope_cases
from eha_ftc_ros.core.synthesis import build_design, closed_error_matrix, load_estimator_config

CONFIG = Path(__file__).resolve().parents[2] / "config"
CASES = envelope_cases(load_envelope(CONFIG / "envelope.yaml"), load_uncertainty(CONFIG / "uncertainty.yaml"))


def test_the_set_covers_every_corner():
    names = {c["scenario"]["name"] for c in CASES}
    for need in ("ref_amplitude_bias_1x", "ref_speed_bias_1x", "ref_offset_low_bias_1x", "ref_offset_high_bias_1x",
                 "fault_0.1x", "fault_10x", "fault_30x", "fault_onset_peak_velocity", "noise_uniform_max_bias_1x",
                 "noise_gaussian_max_bias_1x", "noise_quantized_bias_1x", "head_bias_1x"):
        assert need in names
    unc = load_uncertainty(CONFIG / "uncertainty.yaml")
    assert sum(1 for c in CASES if "uncertainty" in c["tags"]) == 2 * len(unc)


@pytest.mark.parametrize("case", CASES, ids=[c["scenario"]["name"] for c in CASES])
def test_envelope_corner(case):
    out = check_case(case)
    assert not out["broken"], "; ".join(out["broken"])
    res = out["results"]
    # the table shows real numbers: no NaN reaches the report
    for run in ("no_ftc", "ftc"):
        assert all(v is not None for v in res[run]["e_max_mm"])
        assert res[run]["observer_resets"] == 0


def test_shipped_certificate_holds_on_the_verification_grid():
    """Recompute N_i' P N_i - P < 0 at every point of the 10x-denser grid from the file's K and P."""
    plant = load_plant_config(CONFIG / "eha_params.yaml")
    design = build_design(plant, load_estimator_config(CONFIG / "estimator.yaml"))
    sec = read_ros_params(CONFIG / "uio_gains.yaml", "estimator")
    cert = sec["certificate"]
    nb = design.aug.n_aug
    K = np.array(sec["gains"]["K"]).reshape(sec["gains"]["K_rows"], sec["gains"]["K_cols"])
    Ks = np.linalg.solve(design.Tx, K @ np.diag(design.sy))
    P = np.array(cert["P_scaled"]).reshape(nb, nb)
    assert np.min(np.linalg.eigvalsh(P)) > 0
    states, mats = design.grid_jacobians("verify")
    assert len(mats) >= 10 * cert["design_grid_points"] == 10 * 441
    worst = max(float(np.max(np.linalg.eigvalsh(closed_error_matrix(design, Ks, A).T @ P
                                                 @ closed_error_matrix(design, Ks, A) - P))) for A in mats)
    assert worst < 0
    assert worst == pytest.approx(cert["quadratic_stability_max_eig"], rel=1e-6)
    # the region covers the envelope's references (positions and speeds) with margin
    env = load_envelope(CONFIG / "envelope.yaml")
    r = design.est.region
    assert r["position_m"][0] < -env["reference"]["max_position_m"] < env["reference"]["max_position_m"] < r["position_m"][1]
    assert r["velocity_m_s"][0] < -env["reference"]["max_speed_m_s"] < env["reference"]["max_speed_m_s"] < r["velocity_m_s"][1]
