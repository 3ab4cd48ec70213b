"""The example bag (written by our recorder) decodes completely with Foxglove's own libraries
(@mcap/core indexed reader, @foxglove/rosmsg ros2msg parser, @foxglove/rosmsg2-serialization).
Needs `npm install` in tools/foxglove_check (.ci/run does it); skipped with a reason otherwise."""
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "foxglove_check"
BAG = ROOT / "bags" / "paper_ftc" / "paper_ftc_0.mcap"


needs_foxglove = pytest.mark.skipif(
    shutil.which("node") is None or not (TOOL / "node_modules").is_dir(),
    reason="Foxglove JS libraries not installed (cd tools/foxglove_check && npm install)")


def _check(mcap_file):
    r = subprocess.run(["node", str(TOOL / "check.mjs"), str(mcap_file)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "RESULT: OK" in r.stdout and "decode errors: 0; round-trip mismatches: 0" in r.stdout
    return r.stdout


@needs_foxglove
def test_example_bag_decodes_with_foxglove_libraries():
    import yaml
    meta = yaml.safe_load((BAG.parent / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    total = meta["message_count"]
    assert total == 576064        # the example bag: every topic of the 25-s paper run
    assert str(total) in _check(BAG).replace(",", "")


@needs_foxglove
def test_fresh_run_bag_with_diagnostics_decodes_with_foxglove_libraries(run):
    """A bag the recorder just wrote in run_scenario: every topic, /diagnostics and /clock included."""
    out = _check(run / "bags" / "ftc" / "ftc_0.mcap")
    assert "/diagnostics" in out
