"""The campaign spec: designs, seeds, and refusal of bad specs (one error line, exit 2)."""
import numpy as np
import pytest
import yaml

from eha_ftc_ros.cli.campaign import main
from eha_ftc_ros.core.campaign.spec import CampaignSpec, run_seed
from eha_ftc_ros.core.params import ConfigError

from campaign_util import SMOKE

BASE = {"duration_s": 4.0, "windows_s": [[0.0, 2.0], [2.0, 4.0]],
        "faults": [{"kind": "bias", "sensor": "rod_pressure", "onset_s": 2.0, "magnitude": 1000.0}]}


def spec(**over):
    doc = {"name": "t", "seed": 5, "base": BASE, "sampling": {"method": "grid"},
           "axes": {"fault.magnitude": {"values": [100.0, 1000.0]}}}
    doc.update(over)
    return doc


def test_grid_is_the_cartesian_product_with_repeats():
    sp = CampaignSpec(spec(axes={"fault.kind": {"values": ["none", "bias", "ramp"]},
                                 "fault.magnitude": {"range": [100.0, 900.0], "steps": 3}},
                           sampling={"method": "grid", "repeats": 2}))
    assert sp.runs == 18
    pts = {(p["fault.kind"], p["fault.magnitude"]) for p in sp.design()}
    assert pts == {(k, m) for k in ("none", "bias", "ramp") for m in (100.0, 500.0, 900.0)}


def test_latin_hypercube_has_one_sample_per_stratum_and_is_seeded():
    doc = spec(sampling={"method": "lhs", "runs": 50},
               axes={"fault.magnitude": {"range": [0.0, 5000.0]}, "reference.amplitude_m": {"range": [0.01, 0.02]}})
    d1 = CampaignSpec(doc).design()
    m = np.array([p["fault.magnitude"] for p in d1])
    assert sorted(np.floor(m / 100.0).astype(int).tolist()) == list(range(50))   # one per stratum
    a = np.array([p["reference.amplitude_m"] for p in d1])
    assert sorted(np.floor((a - 0.01) / 0.0002 + 1e-9).astype(int).tolist()) == list(range(50))
    assert CampaignSpec(doc).design() == d1
    assert CampaignSpec({**doc, "seed": 6}).design() != d1


def test_random_point_depends_on_seed_and_index_only():
    doc = spec(sampling={"method": "random", "runs": 10}, axes={"fault.magnitude": {"range": [0.0, 1.0]}})
    big = CampaignSpec({**doc, "sampling": {"method": "random", "runs": 1000}})
    assert CampaignSpec(doc).point(7) == big.point(7)
    assert CampaignSpec(doc).point(7) != CampaignSpec(doc).point(8)
    assert run_seed(5, 7) == run_seed(5, 7) != run_seed(5, 8)


def test_run_scenario_applies_axes_and_seeds():
    sp = CampaignSpec(spec(sampling={"method": "grid"},
                           axes={"fault.kind": {"values": ["ramp", "none"]}, "noise.pressures.amplitude": {"values": [50.0]},
                                 "plant.leakage_coefficient_m3_per_s_pa.scale": {"values": [2.0]}}))
    d0, d1 = sp.scenario_doc(0), sp.scenario_doc(1)
    assert d0["faults"] == [{"kind": "ramp", "sensor": "rod_pressure", "onset_s": 2.0, "rate": 1000.0, "max_abs": 1000.0}]
    assert d1["faults"] == []
    assert d0["sensor_noise"]["rod_pressure"]["amplitude"] == 50.0 == d0["sensor_noise"]["head_pressure"]["amplitude"]
    assert d0["sensor_noise"]["rod_pressure"]["seed"] != d1["sensor_noise"]["rod_pressure"]["seed"]
    assert d0["plant_overrides"] == {"leakage_coefficient_m3_per_s_pa": {"scale": 2.0}}


BAD = [
    ({"colour": "red"}, "unknown key"),
    ({"seed": "one"}, "seed must be an integer"),
    ({"axes": {"fault.magnitude": {"values": []}}}, "is empty"),
    ({"axes": {"fault.magnitude": {"range": [5.0, 1.0]}}}, "lo <= hi"),
    ({"axes": {"fault.wobble": {"values": [1.0]}}}, "unknown axis"),
    ({"axes": {"fault.kind": {"values": ["bias", "melt"]}}}, "unknown kind"),
    ({"axes": {"reference.amplitude_m": {"values": [0.02, 0.05]}}}, "outside the envelope"),
    ({"axes": {"reference.frequency_rad_s": {"values": [1.0, 4.0]}}}, "velocity envelope"),
    ({"axes": {"plant.mass_kg.scale": {"values": [1000.0]}}}, "outside the envelope"),
    ({"axes": {"fault.onset_s": {"values": [1.0, 9.0]}}}, "not before the end"),
    ({"axes": {}}, "no axes"),
    ({"sampling": {"method": "sobol"}}, "sampling.method"),
    ({"sampling": {"method": "lhs"}}, "sampling.runs is required"),
    ({"sampling": {"method": "grid", "runs": 5}}, "the grid has 2 points"),
    ({"uncertainty": {"pump_displacement_m3_per_rad": {"scale": "wide"}}}, "range must be"),
    ({"base": {"duration_s": -1.0}}, "duration_s"),
    # a value twice: its runs doubled (grid) or its share (lhs) without a word
    ({"axes": {"fault.magnitude": {"values": [100.0, 100.0]}}}, "more than once"),
    ({"axes": {"fault.kind": {"values": ["bias", "none", "bias"]}}}, "more than once"),
    # steps where they do not act: ignored before
    ({"sampling": {"method": "lhs", "runs": 4}, "axes": {"fault.magnitude": {"range": [1.0, 2.0], "steps": 3}}},
     "'steps' is for a grid"),
    ({"axes": {"fault.magnitude": {"values": [1.0, 2.0], "steps": 3}}}, "'steps' is for a range"),
    # 8 million runs: accepted before, then no progress and no result after a minute
    ({"axes": {"fault.magnitude": {"range": [100.0, 2000.0], "steps": 200},
               "fault.onset_s": {"range": [1.0, 3.0], "steps": 200},
               "reference.amplitude_m": {"range": [0.005, 0.02], "steps": 200}}}, "runs is more than 1000000"),
    ({"sampling": {"method": "lhs", "runs": 9000000}}, "runs is more than 1000000"),
    # run 1 cannot be built (a zero-length fault): refused, not an error row with exit 1
    ({"axes": {"fault.duration_s": {"values": [1.0, 0.0]}}}, "run 1: scenario t_000001: faults[0]"),
    # fields the campaign computes with: ZeroDivisionError traceback, a sign flipped silently, 'max() arg is an empty sequence'
    ({"fault_defaults": {"ramp": {"ramp_time_s": 0.0}}}, "ramp_time_s must be > 0"),
    ({"fault_defaults": {"ramp": {"ramp_time_s": -1.0}}}, "ramp_time_s must be > 0"),
    ({"fault_defaults": {"piecewise": {"points": []}}}, "piecewise.points must be a non-empty list"),
    # the gate arms at 0.5 s: a 0.2-s run can neither detect nor raise a false alarm (was: 0 % detected)
    ({"base": {**BASE, "duration_s": 0.2, "windows_s": [[0.0, 0.2]],
               "faults": [{**BASE["faults"][0], "onset_s": 0.1}]}}, "ends before the residual gate arms"),
]


@pytest.mark.parametrize("over,needle", BAD, ids=[b[1] for b in BAD])
def test_bad_spec_is_refused_with_one_line_and_exit_2(tmp_path, capsys, over, needle):
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(spec(**over)))
    out = tmp_path / "out"
    assert main([str(p), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("campaign: error:") and needle in err[0], err
    assert not (out / "runs.parquet").exists()


def test_unreadable_yaml_and_missing_file(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("axes: [unclosed\n")
    assert main([str(p), "--out", str(tmp_path / "o")]) == 2
    assert main([str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not valid YAML" in err[0] and "not found" in err[1]


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()   # nothing listens there now
    (tmp_path / "o").mkdir()
    for out in (tmp_path / "o", tmp_path / "new" / "deeper"):
        rc = main([str(SMOKE), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}",
                   "--scheduler-timeout", "2", "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "cannot reach the Dask scheduler" in err[0], err
    # nothing claimed: spec.yaml + campaign.json made a later campaign there "another campaign spec"
    assert list((tmp_path / "o").iterdir()) == []
    assert not (tmp_path / "new").exists()   # the directories it created for the refused run are gone again


def test_shipped_campaigns_are_valid():
    for name, n_min in (("smoke", 15), ("fault_sweep", 100), ("monte_carlo", 1000)):
        sp = CampaignSpec.from_yaml(SMOKE.parent / f"{name}.yaml")
        assert sp.runs >= n_min
    sweep = CampaignSpec.from_yaml(SMOKE.parent / "fault_sweep.yaml")
    assert {"fault.kind", "fault.magnitude", "fault.onset_s"} <= set(sweep.axes) and sweep.method == "grid"


def test_spec_error_is_config_error():
    with pytest.raises(ConfigError):
        CampaignSpec(spec(axes={"noise.pressures.amplitude": {"values": [-1.0]}}))


def test_resume_refuses_a_directory_of_another_spec(tmp_path, capsys):
    from eha_ftc_ros.core.campaign.store import ResultDir
    out = tmp_path / "o"
    ResultDir(out).start(CampaignSpec(spec(seed=9)), resume=False)
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec()))
    assert main([str(p), "--out", str(out), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another campaign spec" in err[0]


def test_uncertainty_and_envelope_files_of_the_config_dir(tmp_path, capsys):
    import shutil
    from campaign_util import ROOT
    cdir = tmp_path / "config"
    shutil.copytree(ROOT / "config", cdir)
    (cdir / "uncertainty.yaml").write_text(yaml.safe_dump({"uncertainty": {
        "pump_displacement_m3_per_rad": {"scale": [0.98, 1.02]}, "bulk_modulus_pa": {"value": [8.0e8, 1.2e9]}}}))
    sp = CampaignSpec(spec(uncertainty="config", sampling={"method": "lhs", "runs": 8}), config_dir=cdir)
    assert {"plant.pump_displacement_m3_per_rad.scale", "plant.bulk_modulus_pa"} <= set(sp.axes)
    b = [p["plant.bulk_modulus_pa"] for p in sp.design()]
    assert 8.0e8 <= min(b) and max(b) <= 1.2e9
    # the lead's envelope narrows the reference: 0.02 m amplitude is then refused
    (cdir / "envelope.yaml").write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "position_m": [-0.0247, 0.0247], "reference": {"amplitude_m": [0.0, 0.015]}}}}))
    with pytest.raises(ConfigError, match="outside the envelope"):
        CampaignSpec(spec(axes={"reference.amplitude_m": {"values": [0.01, 0.02]}}), config_dir=cdir)
    with pytest.raises(ConfigError, match="position envelope"):
        CampaignSpec(spec(axes={"reference.amplitude_m": {"values": [0.01, 0.015]},
                                "reference.offset_m": {"values": [0.0, 0.012]}}), config_dir=cdir)
    (cdir / "uncertainty.yaml").unlink()
    with pytest.raises(ConfigError, match="does not exist"):
        CampaignSpec(spec(uncertainty="config"), config_dir=cdir)


def test_bad_out_and_numeric_options_are_refused_before_the_run(tmp_path, capsys):
    """--out that cannot be a results directory (a file, /proc): one line, exit 2, nothing runs;
    --workers / --batch-size / --scheduler-timeout that make no sense: argparse errors, exit 2."""
    afile = tmp_path / "a_file"
    afile.write_text("x\n")
    for out, needle in ((afile, "exists and is not a directory"), ("/proc/rs", "cannot write in '/proc'")):
        assert main([str(SMOKE), "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("campaign: error: --out") and needle in err[0], err
    for opt, val in (("--workers", "0"), ("--batch-size", "-1"), ("--scheduler-timeout", "nan")):
        with pytest.raises(SystemExit) as exc:
            main([str(SMOKE), "--out", str(tmp_path / "o"), opt, val])
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert exc.value.code == 2 and last.startswith(f"campaign: error: argument {opt}: "), last
    assert not (tmp_path / "o").exists()


def test_a_run_with_a_fault_in_the_healthy_baseline_window_says_so():
    """A fault from 0.3 s is taken for model error (results.json `warnings`): the campaign row stays
    ok, with its metrics, and its message says why its numbers are not the method's."""
    from eha_ftc_ros.core.campaign.run import run_one
    sp = CampaignSpec(spec(axes={"fault.onset_s": {"values": [0.3, 1.0]}}))
    rows = {p["fault.onset_s"]: run_one(sp, i) for i, p in enumerate(sp.design())}
    early, late = rows[0.3], rows[1.0]
    assert early["status"] == "ok" and early["message"].startswith("warning: fault 1 (bias on rod_pressure, from 0.3 s)")
    assert "healthy-baseline window 0.2-0.5 s" in early["message"] and early["ftc.e_max_mm.w0"] is not None
    assert late["status"] == "ok" and late["message"] == ""


def test_campaign_progress_into_a_log_is_lines_not_carriage_returns():
    """Into a file or a pipe the campaign's progress was tqdm's: carriage-return updates that piled up
    into one line of thousands of characters.  Now run_scenario's Progress, as the campaign makes it:
    a line every 10 s and one at the end, with the failures so far."""
    import io
    from eha_ftc_ros.core.progress import Progress
    t = [100.0]
    out = io.StringIO()
    bar = Progress("smoke", 200, stream=out, period_s=10.0, clock=lambda: t[0], unit="runs",
                   rate_unit="runs/s", rate_digits=2, last_line=True)   # as run_campaign makes it
    bar.update(20)            # 20 runs already done (--resume): the rate counts from here
    for _ in range(18):       # 18 batches of 10 runs, 3 s apart
        t[0] += 3.0
        bar.update(bar.done + 10, note="1 failed")
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[0] == "smoke:      20/200 runs  10.0 %   0.00 runs/s ETA   ?", lines
    assert lines[1] == "smoke:      60/200 runs  30.0 %   3.33 runs/s ETA  42.0 s, 1 failed", lines
    assert lines[-1] == "smoke:     200/200 runs 100.0 %   3.33 runs/s ETA   0.0 s, 1 failed", lines
    assert len(lines) == 6, lines   # at 0, 12, 24, 36, 48 s, then the end at 54 s
    bar.close()                     # the end already printed: not twice
    assert len(out.getvalue().splitlines()) == 6


def test_a_table_written_before_the_newest_columns_still_resumes(tmp_path):
    """A campaign table of an older version (without the episode columns, its columns in another
    order) could not be resumed: consolidate's cast refused it ("Target schema's field names are not
    matching the table's field names: [...]", 3,000 characters); now the missing columns are null."""
    import pyarrow.parquet as pq
    from eha_ftc_ros.core.campaign.execute import error_row
    from eha_ftc_ros.core.campaign.store import ResultDir, rows_to_table, schema
    sp = CampaignSpec(spec())
    rd = ResultDir(tmp_path / "out")
    rd.start(sp, resume=False)
    full = rows_to_table(sp, [error_row(sp, i, "x") for i in range(sp.runs)])
    old_cols = [c for c in reversed(full.column_names) if not c.endswith("_episodes")]
    assert len(old_cols) == len(full.column_names) - 6
    pq.write_table(full.select(old_cols), rd.table_path)
    t = rd.consolidate(sp)
    assert t.schema.equals(schema(sp), check_metadata=False)
    assert t.column("ftc.missed_episodes").to_pylist() == [None] * sp.runs
    assert t.column("index").to_pylist() == list(range(sp.runs))
    assert pq.read_table(rd.table_path).column_names == full.column_names
    with pytest.raises(ValueError, match="field names are not matching"):   # what consolidate did before
        pq.read_table(rd.table_path).select(old_cols).cast(schema(sp))
