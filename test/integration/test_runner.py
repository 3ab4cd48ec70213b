"""run_scenario's runner: progress lines, and stall detection that stops a run whose loop makes
no progress (here: the graph process frozen with SIGSTOP) with an error naming where it stopped."""
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from eha_ftc_ros.cli.progress import Progress
from graph_util import next_domain, temp_scenario

REPO = Path(__file__).resolve().parents[2]


def test_progress_lines_and_eta():
    t = [0.0]
    out = io.StringIO()
    p = Progress("ftc", 25001, stream=out, period_s=1.0, clock=lambda: t[0])
    p.update(0)
    t[0] = 2.0
    p.update(5000)          # 2500 steps/s
    t[0] = 2.5
    p.update(6000)          # within period_s of the last line: not printed
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert "5000/25001" in lines[1] and "2500 steps/s" in lines[1] and "ETA   8.0 s" in lines[1]


def children(pid):
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                st = (d / "stat").read_text().rsplit(")", 1)[1].split()
                if int(st[1]) == pid:
                    out.append((int(d.name), (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()))
            except (OSError, IndexError, ValueError):
                pass
    return out


def test_stall_detection_names_the_stop(tmp_path):
    sc = temp_scenario(tmp_path, duration_s=120.0)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    r = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(tmp_path / "g"),
                          "--domain-id", str(next_domain()), "--no-figures", "--no-record", "--stall-timeout", "4"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    frozen = None
    try:
        t_end = time.monotonic() + 120
        while frozen is None and time.monotonic() < t_end and r.poll() is None:
            time.sleep(0.5)
            graph = [p for p, cmd in children(r.pid) if "eha_ftc_ros.nodes.graph" in cmd]
            if graph and (tmp_path / "g" / "logs" / "no_ftc" / "graph.log").exists() and \
                    "plant: scenario" in (tmp_path / "g" / "logs" / "no_ftc" / "graph.log").read_text():
                time.sleep(3.0)  # let the loop run a little
                os.kill(graph[0], signal.SIGSTOP)
                frozen = graph[0]
        assert frozen is not None, "graph process never started"
        t0 = time.monotonic()
        out, err = r.communicate(timeout=60)
        waited = time.monotonic() - t0
    finally:
        if r.poll() is None:
            r.kill()
            r.wait()
        if frozen is not None:
            try:
                os.kill(frozen, signal.SIGCONT)
            except ProcessLookupError:
                pass
    print(f"\nstall reported after {waited:.1f} s: {err.strip().splitlines()[0]}")
    assert r.returncode == 1, (out, err)
    assert "no sample progress" in err and "stopped at" in err and "graph" in err, err
    assert waited < 30
