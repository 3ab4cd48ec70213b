"""Shared paths and helpers of the campaign tests (a uniquely named module: every test folder has a conftest)."""
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "config" / "campaigns" / "smoke.yaml"


def child_env():
    """The environment of a child process that imports this source tree (whole, see NOTES on the wheels)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env
