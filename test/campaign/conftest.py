import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
SMOKE = ROOT / "config" / "campaigns" / "smoke.yaml"


def child_env():
    """The environment of a child process that imports this source tree (whole, see NOTES on the wheels)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


@pytest.fixture(scope="session")
def smoke_result(tmp_path_factory):
    """The smoke campaign, uninterrupted, on a 2-process LocalCluster (the CI campaign)."""
    from eha_ftc_ros.cli.campaign import main
    out = tmp_path_factory.mktemp("smoke") / "out"
    rc = main([str(SMOKE), "--out", str(out), "--workers", "2", "--no-progress"])
    return out, rc
