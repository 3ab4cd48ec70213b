"""The smoke campaign on a LocalCluster: table, report, reproducibility of single runs, resume."""
import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import yaml

from eha_ftc_ros.core.campaign.report import statistics, Table
from eha_ftc_ros.core.campaign.run import columns, run_one
from eha_ftc_ros.core.campaign.spec import CampaignSpec
from eha_ftc_ros.core.simulate import Scenario, load_setup, results_for, run

from campaign_util import ROOT, SMOKE, child_env


def rows_by_index(path):
    return {r["index"]: r for r in pq.read_table(path).to_pylist()}


def same(a, b):
    """Rows equal in every column but the wall time."""
    return {k: (a[k], b[k]) for k in a if k != "wall_time_s" and a[k] != b[k]}


def test_smoke_campaign_writes_the_table_and_the_report(smoke_result):
    out, rc = smoke_result
    spec = CampaignSpec.from_yaml(SMOKE)
    t = pq.read_table(out / "runs.parquet")
    assert t.num_rows == spec.runs == 20
    assert t.column_names == [c for c, _ in columns(spec)]
    assert sorted(t.column("index").to_pylist()) == list(range(20))
    assert not list((out / "parts").glob("*.parquet"))          # merged into the table
    status = t.column("status").to_pylist()
    assert set(status) <= {"ok", "diverged", "error"} and status.count("ok") >= 10
    assert rc == (1 if set(status) != {"ok"} else 0)             # failed runs are reported, not fatal
    # the episode counts behind missed_detection are columns too (they were only in results.json)
    rows = [r for r in t.to_pylist() if r["status"] == "ok"]
    for r in rows:
        n, missed, onset = (r[f"ftc.{k}"] for k in ("fault_episodes", "missed_episodes", "alarm_at_onset_episodes"))
        assert 0 <= missed <= n and 0 <= onset <= n, r
        assert r["ftc.missed_detection"] == (None if n == 0 else missed > 0), r
    assert any(r["ftc.fault_episodes"] >= 1 for r in rows) and any(r["ftc.fault_episodes"] == 0 for r in rows)
    st = statistics(Table(t))
    assert st["runs"] == 20 and st["faulty_runs"] + st["fault_free_runs"] <= st["ok"]
    md = (out / "report.md").read_text()
    for png in ("detection_vs_magnitude", "detection_delay_hist", "false_alarm_vs_noise",
                "ftc_improvement_per_kind", "ftc_worse_map", "status_vs_reference"):
        assert (out / "figures" / f"{png}.png").stat().st_size > 10_000
        assert f"figures/{png}.png" in md
    worst = sorted((out / "worst").glob("run_*.yaml"))
    assert len(worst) == 10
    assert "detection probability" in md and "| run | FTC max e [mm] |" in md
    # the definitions are those of results_for (docs/results.md): per episode, while the fault is
    # active, no delay when the alarm was already up (they said 'at or after the fault's onset')
    assert "alpha > 0 at or after the fault's onset" not in md
    assert "- detection: alpha > 0 while the fault is active, in every fault episode" in md
    assert "none when the alarm was already raised at its onset" in md


def test_one_run_alone_equals_its_row(smoke_result):
    out, _ = smoke_result
    rows = rows_by_index(out / "runs.parquet")
    ok = [i for i, r in rows.items() if r["status"] == "ok" and r["fault.kind"] != "none"]
    i = ok[len(ok) // 2]
    assert same(run_one(CampaignSpec.from_yaml(SMOKE), i), rows[i]) == {}    # fresh spec, fresh process cache ok
    # ... and through the worst-run path: the scenario YAML run by the simulate core from scratch
    doc = json.loads(rows[i]["scenario"])
    sc = Scenario.from_dict(yaml.safe_load(yaml.safe_dump(doc)))
    setup = load_setup(sc)
    res = results_for(setup, run(setup, ftc=False), run(setup, ftc=True))
    assert res["ftc"]["rmse_mm"] == rows[i]["ftc.rmse_mm"]
    assert res["no_ftc"]["e_max_mm"] == [rows[i][f"no_ftc.e_max_mm.w{w}"] for w in range(2)]
    # a worst-run YAML is a valid simulate scenario of the same run
    w = sorted((out / "worst").glob("run_*.yaml"))[0]
    j = int(w.stem.split("_")[1])
    assert Scenario.from_yaml(w).name == f"smoke_{j:06d}"
    assert yaml.safe_load(w.read_text()) == json.loads(rows[j]["scenario"])


def test_cli_rerun_reports_equality(smoke_result, capsys):
    from eha_ftc_ros.cli.campaign import main
    out, _ = smoke_result
    assert main(["rerun", str(out), "3"]) == 0
    assert json.loads(capsys.readouterr().out)["equal"] is True


def test_damaged_results_and_an_all_failed_table_are_one_line_or_a_report(smoke_result, tmp_path, capsys):
    """campaign report / rerun on a damaged runs.parquet or spec.yaml were pyarrow / YAML tracebacks;
    a table whose every run failed made the report crash in matplotlib (an empty box plot)."""
    import shutil

    import pyarrow as pa

    from eha_ftc_ros.cli.campaign import main
    from eha_ftc_ros.core.campaign.report import write_report
    out, _ = smoke_result
    for name, text, needle in (("runs.parquet", "not parquet\n", "runs.parquet: not a readable campaign table"),
                               ("spec.yaml", "name: [unclosed\n", "spec.yaml: not valid YAML: line 2, column 1")):
        d = tmp_path / name
        shutil.copytree(out, d)
        (d / name).write_text(text)
        for argv in (["report", str(d)], ["rerun", str(d), "0"]):
            assert main(argv) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and err[0].startswith("campaign: error: ") and needle in err[0], (argv, err)
    failed = tmp_path / "all_failed"
    shutil.copytree(out, failed)
    tab = pq.read_table(failed / "runs.parquet")
    i = tab.schema.get_field_index("status")
    pq.write_table(tab.set_column(i, "status", pa.array(["error"] * tab.num_rows)), failed / "runs.parquet")
    text = write_report(failed).read_text()
    assert f"{tab.num_rows} runs" in text and "0 ok" in text
    assert (failed / "figures" / "ftc_improvement_per_kind.png").stat().st_size > 0


def test_gains_of_another_configuration_are_refused_before_any_run(tmp_path, capsys):
    """--config-dir whose uio_gains.yaml belongs to another estimator configuration: every run was
    an error row (exit 1 after the whole campaign, and then the report crashed); now one line and
    exit 2 before anything runs or is written."""
    import shutil

    from eha_ftc_ros.cli.campaign import main
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "config", cfg)
    shutil.copy(cfg / "uio_gains_head.yaml", cfg / "uio_gains.yaml")
    out = tmp_path / "out"
    rc = main([str(SMOKE), "--out", str(out), "--config-dir", str(cfg), "--workers", "1", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"campaign: error: {cfg / 'uio_gains.yaml'}: gains were made for another "
                             "plant/estimator configuration"), err
    assert not out.exists() or list(out.iterdir()) == []


def test_resume_after_a_kill_gives_the_uninterrupted_table(smoke_result, tmp_path):
    out_full, _ = smoke_result
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "eha_ftc_ros.cli.campaign", str(SMOKE), "--out", str(out), "--workers", "1",
           "--batch-size", "2", "--no-progress", "--no-report"]
    p = subprocess.Popen(cmd, env=child_env(), cwd=ROOT, start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while len(list((out / "parts").glob("*.parquet"))) < 2:
            assert p.poll() is None, "the campaign ended before it could be killed"
            assert time.monotonic() < deadline, "no batch finished in time"
            time.sleep(0.05)
    finally:
        os.killpg(p.pid, signal.SIGKILL)     # the CLI and its LocalCluster workers
        p.wait()
    parts = list((out / "parts").glob("*.parquet"))
    assert 2 <= sum(pq.read_table(x).num_rows for x in parts) < 20
    assert not (out / "runs.parquet").exists()
    # without --resume the directory is refused; with it, only the missing runs run
    r = subprocess.run(cmd, env=child_env(), cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "--resume" in r.stderr
    r = subprocess.run(cmd[:-4] + ["--workers", "2", "--resume", "--no-progress", "--no-report"],
                       env=child_env(), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr
    assert "already done" in r.stdout and " 0 already done" not in r.stdout
    a, b = rows_by_index(out / "runs.parquet"), rows_by_index(out_full / "runs.parquet")
    assert sorted(a) == sorted(b) == list(range(20))
    assert {i: same(a[i], b[i]) for i in a if same(a[i], b[i])} == {}
    # --resume of the finished campaign: nothing runs and no LocalCluster starts (it started one, 5-10 s,
    # to run 0 runs); the table stays, and the report is written from it
    table = (out / "runs.parquet").read_bytes()
    r = subprocess.run(cmd[:-4] + ["--workers", "2", "--resume", "--no-progress"],
                       env=child_env(), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr
    assert "nothing to run, all 20 runs are in the table (no cluster started)" in r.stdout, r.stdout
    assert "wrote " in r.stdout and "distributed" not in r.stderr, r.stderr
    assert rows_by_index(out / "runs.parquet") == a and (out / "runs.parquet").read_bytes() == table


def test_resume_runs_the_runs_of_lost_tasks_again_and_their_new_rows_win(tmp_path):
    """A task lost with its worker is recorded as error rows 'task failed: ...' (the report lists them),
    but they are no result of the run: done_indices leaves them out, so --resume runs them again, and
    the re-run's part wins over the lost one.  Before, --resume skipped them for good, and parts were
    named by first index + a random suffix, so which of the two rows won was a coin toss."""
    from eha_ftc_ros.core.campaign.execute import error_row
    from eha_ftc_ros.core.campaign.store import ResultDir
    spec = CampaignSpec.from_yaml(SMOKE)
    rd = ResultDir(tmp_path / "out")
    rd.start(spec, resume=False)
    rd.write_part(spec, [error_row(spec, i, "task failed: KilledWorker: worker died") for i in range(8)])
    rd.write_part(spec, [error_row(spec, 9, "scenario: ValueError: a genuine failure of the run")])
    assert rd.done_indices() == {9}       # the genuine error is a result; the lost ones are to run again
    for i in range(8):                    # the re-runs (here: a result row per index, as run_batch returns)
        rd.write_part(spec, [error_row(spec, i, f"re-run {i}")])
    rows = rd.read().to_pylist()
    assert {r["index"]: r["message"] for r in rows} == {**{i: f"re-run {i}" for i in range(8)},
                                                        9: "scenario: ValueError: a genuine failure of the run"}
    assert rd.done_indices() == set(range(8)) | {9}


EXTREME = {"name": "ext", "seed": 3,
           "base": {"duration_s": 3.0, "windows_s": [[0.0, 1.0], [1.0, 3.0]],
                    "reference": {"amplitude_m": 0.015, "frequency_rad_s": 1.25},
                    "faults": [{"kind": "bias", "sensor": "rod_pressure", "onset_s": 1.0, "magnitude": 3000.0}]},
           "sampling": {"method": "grid"},
           "axes": {"plant.bulk_modulus_pa.scale": {"values": [0.1]},
                    "plant.pump_displacement_m3_per_rad.scale": {"values": [0.8]},
                    "plant.mass_kg.scale": {"values": [0.2, 5.0]}}}


def test_a_run_where_both_simulations_diverge_names_both():
    """A plant 10x softer than the model: the observer resets in both runs.  Before, the row said
    only 'ftc: observer reset 1 time(s)', as if the no-FTC run had been fine."""
    row = run_one(CampaignSpec(EXTREME), 1)
    assert row["status"] == "diverged"
    assert row["message"].startswith("no_ftc: observer reset") and "; ftc: observer reset" in row["message"], row["message"]


def test_an_ftc_run_diverging_alone_counts_as_ftc_worse():
    """The FTC simulation diverged, the no-FTC one did not: FTC made things worse.  Before, the row was
    only 'diverged' and 'runs where FTC is worse' was taken over the ok runs alone (0 of 1 here)."""
    import pyarrow as pa
    spec = CampaignSpec(EXTREME)
    ok = run_one(spec, 0)
    assert ok["status"] == "ok" and ok["ftc_worse"] is True   # 0.1 x bulk modulus: FTC worse, ok
    better = dict(ok, index=1, ftc_worse=False, ftc_worse_windows=[], rmse_improvement_percent=12.0)
    alone = dict(ok, index=2, status="diverged", message="ftc: state estimate not finite from t = 2.100 s")
    both = dict(ok, index=3, status="diverged", message="no_ftc: observer reset 1 time(s); ftc: observer reset 1 time(s)")
    st = statistics(Table(pa.Table.from_pylist([better, alone, both])))
    assert st["ftc_diverged_alone_runs"] == 1
    assert st["ftc_worse_runs"][0] == 0.5        # the diverged-alone run of the 2 judged (better, alone)
    assert st["per_kind"]["bias"]["ftc_worse_fraction"] == 0.5


def test_a_run_whose_max_errors_held_but_whose_rmse_got_worse_counts_as_ftc_worse():
    """No window's max error grew, the RMSE did (a dropout campaign: worst run -8.4 %): the report's
    'FTC worse' said 0 % of those runs.  Now such a run is FTC worse, any amount, and counted apart."""
    import pyarrow as pa
    ok = run_one(CampaignSpec(EXTREME), 0)
    rows = [dict(ok, index=i, ftc_worse=False, ftc_worse_windows=[], rmse_improvement_percent=v)
            for i, v in enumerate((12.0, 0.0, -0.3, -8.4))]
    st = statistics(Table(pa.Table.from_pylist(rows)))
    assert st["ftc_worse_runs"][0] == 0.5                   # -0.3 and -8.4; 0.0 (FTC did nothing) is not worse
    assert st["ftc_rmse_worse_runs"][0] == 0.5 and st["ftc_rmse_worse_5_percent_runs"] == 1
    assert st["per_kind"]["bias"]["ftc_worse_fraction"] == 0.5
    assert st["worst_rmse_improvement_percent"] == -8.4


def test_a_report_of_part_of_a_campaign_says_it_is_incomplete(tmp_path):
    """3 of the smoke campaign's 20 runs (a campaign stopped early, then `campaign report DIR`): the
    report said '3 runs ...' with its headline as if that were the campaign."""
    from eha_ftc_ros.core.campaign.execute import run_campaign
    from eha_ftc_ros.core.campaign.report import write_report
    out = tmp_path / "part"
    run_campaign(CampaignSpec.from_yaml(SMOKE), out, workers=1, progress=False, max_runs=3)
    text = write_report(out).read_text()
    assert "**INCOMPLETE:** 3 of 20 runs recorded" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["runs_planned"] == 20


def test_resume_and_rerun_keep_the_campaigns_configuration(tmp_path, capsys):
    """The spec hash does not cover config/: --resume with another --config-dir mixed runs of two
    configurations in one table, and `campaign rerun` without --config-dir compared a campaign run
    with --config-dir against the package config/ ('equal: false', as if not reproducible).  Now
    campaign.json records the directory and a hash of its files: rerun uses it, a differing one is refused."""
    import shutil
    from eha_ftc_ros.cli.campaign import main
    cfg = tmp_path / "cfg"
    shutil.copytree(ROOT / "config", cfg)
    with open(cfg / "envelope.yaml", "a") as fh:
        fh.write("# a local copy: same limits, other bytes\n")
    doc = yaml.safe_load(SMOKE.read_text())
    doc.update(name="cfgdir", sampling={"method": "grid"}, axes={"fault.kind": {"values": ["bias", "none"]}})
    doc.pop("uncertainty")
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    assert main([str(p), "--out", str(out), "--config-dir", str(cfg), "--workers", "1", "--no-progress", "--no-report"]) == 0
    capsys.readouterr()
    assert main(["rerun", str(out), "1"]) == 0                      # the campaign's own config dir
    assert json.loads(capsys.readouterr().out)["equal"] is True
    assert main([str(p), "--out", str(out), "--resume", "--workers", "1", "--no-progress", "--no-report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "was run with another configuration" in err[0] and str(cfg) in err[0], err
    assert main(["rerun", str(out), "1", "--config-dir", str(ROOT / "config")]) == 2
    assert "another configuration" in capsys.readouterr().err
