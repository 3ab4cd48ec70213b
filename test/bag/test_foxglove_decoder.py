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


@pytest.mark.skipif(shutil.which("node") is None or not (TOOL / "node_modules").is_dir(),
                    reason="Foxglove JS libraries not installed (cd tools/foxglove_check && npm install)")
def test_example_bag_decodes_with_foxglove_libraries():
    r = subprocess.run(["node", str(TOOL / "check.mjs"), str(BAG)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "RESULT: OK" in r.stdout
    assert "400016" in r.stdout.replace(",", "")
