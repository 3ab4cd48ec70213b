"""tools/readme_figure.py, the one command behind the README picture, on a short scenario."""
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]


def test_readme_figure_command(tmp_path):
    doc = yaml.safe_load((REPO / "config" / "scenarios" / "paper.yaml").read_text())
    doc.update(name="short", duration_s=1.0, windows_s=[[0.0, 1.0]],
               faults=[{"kind": "bias", "sensor": "rod_pressure", "onset_s": 0.5, "duration_s": 0.3,
                        "magnitude": 6000.0}])
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(doc))
    out = tmp_path / "fig.png"
    r = subprocess.run([sys.executable, str(REPO / "tools" / "readme_figure.py"), "--scenario",
                        str(tmp_path / "short.yaml"), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and 10_000 < len(data) < 200_000
    assert (REPO / "docs" / "figures" / "position_error.png").stat().st_size < 200_000
