"""A CLI's output into a pipe that closes early (`simulate | head -1`, `campaign rerun | head`)."""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_simulate_into_a_closed_pipe_ends_without_a_traceback(tmp_path):
    """Before: `BrokenPipeError: [Errno 32] Broken pipe` and its traceback after the first line. The
    work is done and the exit is the run's own (0): a reader that stops reading is no error of it."""
    p = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.simulate", "--no-figures", "--out", str(tmp_path / "o")],
                         cwd=str(REPO), env=dict(os.environ, PYTHONPATH=str(REPO)), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    first = p.stdout.readline()
    p.stdout.close()  # as `head -1` does
    err = p.stderr.read()
    code = p.wait(timeout=120)
    assert first.startswith("scenario: paper"), first
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert code == 0, (code, err)
    assert (tmp_path / "o" / "results.json").is_file()  # the work was done; only the printing stopped
