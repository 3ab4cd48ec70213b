import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from eha_ftc_ros.core.params import load_plant_config  # noqa: E402
from eha_ftc_ros.core.simulate import Scenario, load_setup  # noqa: E402

CONFIG = ROOT / "config"


@pytest.fixture(scope="session")
def plant_cfg():
    return load_plant_config(CONFIG / "eha_params.yaml")


@pytest.fixture(scope="session")
def paper_setup():
    return load_setup(Scenario.from_yaml(CONFIG / "scenarios" / "paper.yaml"))
