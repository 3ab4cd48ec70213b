import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from campaign_util import SMOKE  # noqa: E402


@pytest.fixture(scope="session")
def smoke_result(tmp_path_factory):
    """The smoke campaign, uninterrupted, on a 2-process LocalCluster (the CI campaign)."""
    from eha_ftc_ros.cli.campaign import main
    out = tmp_path_factory.mktemp("smoke") / "out"
    rc = main([str(SMOKE), "--out", str(out), "--workers", "2", "--no-progress"])
    return out, rc
