"""Shared fixture of the run-bag tests: one short lockstep scenario (1.2 s, a rod-pressure bias
from 0.7 s) run once per session through run_scenario (which records both runs) and through
simulate, so test_bag_run.py and test_open_loop_node.py use the same recorded bags."""
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "test" / "nodes"))  # graph_util.next_domain
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_"))

DURATION = 1.2


@pytest.fixture(scope="session")
def work():
    d = Path(tempfile.mkdtemp(prefix="bag_run_"))
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc.update(name="bag_test", duration_s=DURATION, windows_s=[[0.0, 0.7], [0.7, DURATION]],
               faults=[{"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.7, "duration_s": 0.3,
                        "magnitude": 6000.0}])
    (d / "scenario.yaml").write_text(yaml.safe_dump(doc))
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="session")
def run(work):
    """run_scenario (records DIR/bags/no_ftc and DIR/bags/ftc) + simulate on the same scenario."""
    from eha_ftc_ros.cli import run_scenario, simulate
    out = work / "graph"
    code = run_scenario.main([str(work / "scenario.yaml"), "--out", str(out), "--no-figures",
                              "--domain-id", str(next_domain())])
    assert code == 0
    assert simulate.main([str(work / "scenario.yaml"), "--out", str(work / "sim"), "--no-figures"]) == 0
    return out


@pytest.fixture(scope="session")
def n_samples():
    """Samples of the shared run (t = 0 ... DURATION at 1 kHz)."""
    return int(round(DURATION / 0.001)) + 1


@pytest.fixture(scope="session")
def other_gains(work):
    """Gains with another design (fault bandwidth 12 Hz instead of 10): another configuration hash,
    other estimates.  The full 200-run calibration (~30 s on a quiet machine): a smaller one is
    refused for its false-alarm rate, as it should be."""
    import subprocess
    g = work / "g_bw12.yaml"
    r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.synthesize_gains", "--bandwidth", "12",
                        "--out", str(g)], cwd=str(REPO), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    return g
