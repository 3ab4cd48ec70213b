"""analyze on the bags a user really has: one run's bag of a signal-following fault (stuck), a
killed recording brought back with ``bag recover``, a recording cut short (--partial), and a
namespaced actuator's bag.  Every result is compared with the results.json of the same run.

One short lockstep run_scenario (1.5 s, the rod-pressure sensor stuck from 0.7 s for 0.4 s) is
made once for this module.
"""
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_recover_"))

from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.cli.options import random_domain_id  # noqa: E402

SCENARIO = {"name": "stuck_test", "duration_s": 1.5,
            "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
            "windows_s": [[0.0, 0.7], [0.7, 1.5]],
            "faults": [{"kind": "stuck", "sensor": "rod_pressure", "onset_s": 0.7, "duration_s": 0.4}]}
N = 1501


@pytest.fixture(scope="module")
def stuck_run():
    from eha_ftc_ros.cli import run_scenario
    d = Path(tempfile.mkdtemp(prefix="bag_recover_"))
    (d / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO))
    out = d / "run"
    assert run_scenario.main([str(d / "scenario.yaml"), "--out", str(out), "--no-figures",
                              "--domain-id", str(random_domain_id())]) == 0
    yield out
    shutil.rmtree(d, ignore_errors=True)


def _results(out):
    return json.loads((Path(out) / "results.json").read_text())


def _analyze(args, capsys=None):
    from eha_ftc_ros.cli import analyze
    code = analyze.main([str(a) for a in args])
    return code


def test_single_bag_metrics_equal_the_runs_results(stuck_run, tmp_path):
    """analyze BAG (one run) scored the run without the scenario's faults: for a stuck, gain,
    noise, dropout or delay fault the fault-estimate error was taken without excluding the
    fault's onset and end (here 629.1 Pa for the no-FTC run, whose results.json says 844.6)."""
    runs = _results(stuck_run)
    for tag in ("no_ftc", "ftc"):
        out = tmp_path / tag
        assert _analyze([stuck_run / "bags" / tag, "--out", out, "--no-figures"]) == 0
        single = _results(out)
        assert single["run"] == tag
        assert single["metrics"] == runs[tag], tag


def _cut_after_data(src: Path, dst: Path) -> Path:
    """A copy of bag ``src`` as a SIGKILLed recorder leaves it: its .mcap cut after the last
    complete chunk (no summary, no footer), no metadata.yaml."""
    from mcap.reader import make_reader
    (f,) = sorted(src.glob("*.mcap"))
    with open(f, "rb") as fh:
        last = make_reader(fh).get_summary().chunk_indexes[-1]
    dst.mkdir(parents=True)
    (dst / f.name).write_bytes(f.read_bytes()[:last.chunk_start_offset + last.chunk_length])
    return dst


def test_recovered_bag_keeps_scenario_config_and_custom_data(stuck_run, tmp_path):
    """bag recover dropped the MCAP attachments (the scenario and config YAML run_scenario stores)
    and the custom_data (run, ftc_enabled, mode): analyze of a recovered run bag asked for
    --scenario, and with it silently used the package's default config.  Now the recovered bag
    carries both, and analyze of it gives the run's results.json."""
    from eha_ftc_ros.bag.recover import main as bag_main
    orig = BagReader(stuck_run / "bags" / "ftc")
    killed = _cut_after_data(stuck_run / "bags" / "ftc", tmp_path / "killed")
    assert not (killed / "metadata.yaml").exists()
    rec = tmp_path / "recovered"
    assert bag_main(["recover", str(killed), str(rec)]) == 0
    r = BagReader(rec)
    assert r.counts() == orig.counts()
    assert r.attachments() == orig.attachments()
    assert "scenario.yaml" in r.attachments() and "config/uio_gains.yaml" in r.attachments()
    assert r.metadata["custom_data"] == orig.metadata["custom_data"]
    assert r.metadata["custom_data"]["run"] == "ftc"
    out = tmp_path / "analyzed"
    assert _analyze([rec, "--out", out, "--no-figures"]) == 0
    assert _results(out)["metrics"] == _results(stuck_run)["ftc"]
