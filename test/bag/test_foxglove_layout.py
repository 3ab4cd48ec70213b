"""foxglove/eha_ftc.json: written by tools/foxglove_layout.py (the committed file is what it
writes), and every plotted message path resolves to a finite number on the messages of a bag
the recorder just wrote (the shared lockstep run, FTC on)."""
import json
import math
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "foxglove" / "eha_ftc.json"


def test_layout_is_what_the_tool_writes():
    r = subprocess.run([sys.executable, str(REPO / "tools" / "foxglove_layout.py"), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def _value(msg, field):
    for name, index in re.findall(r"(\w+)(?:\[(\d+)\])?", field):
        msg = getattr(msg, name)
        if index:
            msg = msg[int(index)]
    return msg


def test_layout_paths_resolve_on_a_recorded_run(run):
    from eha_ftc_ros.bag.reader import BagReader
    doc = json.loads(LAYOUT.read_text())
    panels = doc["configById"]
    placed = re.findall(r'"([A-Za-z]+![A-Za-z_]+)"', json.dumps(doc["layout"]))
    assert sorted(placed) == sorted(panels)  # every panel is on screen, none is missing
    assert any(p.startswith("DiagnosticSummary!") for p in placed)
    paths = [s["value"] for p in panels.values() for s in p.get("paths", [])]
    assert len(paths) >= 9
    reader = BagReader(run / "bags" / "ftc")
    topics = reader.topics()
    for path in paths:
        topic, _, field = path.partition(".")
        assert topic in topics, f"{path}: {topic} is not in a recorded run ({sorted(topics)})"
        msgs = [m.msg for m, _ in zip(reader.decoded(topic), range(50))]
        assert msgs, topic
        values = [float(_value(m, field)) for m in msgs]
        assert all(math.isfinite(v) for v in values), path
