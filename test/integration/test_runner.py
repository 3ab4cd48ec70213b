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


def test_select_topics_names_checks_and_realtime_needs():
    from eha_ftc_ros.bag.runlog import RUNLOG_TOPICS
    from eha_ftc_ros.cli.run_scenario import select_topics
    from eha_ftc_ros.core.simulate import Scenario, load_setup, package_config_dir
    setup = load_setup(Scenario.from_yaml(package_config_dir() / "scenarios" / "paper.yaml"))
    got, added = select_topics(setup, ["eha/sensors/all", "/eha/sensors/all", "/diagnostics"])
    assert got == ["/eha/sensors/all", "/diagnostics"] and added == []   # relative = absolute, once each
    got, added = select_topics(setup, ["/diagnostics"], mode="realtime")
    assert got[0] == "/diagnostics" and set(added) == set(RUNLOG_TOPICS) and set(got) == {"/diagnostics", *RUNLOG_TOPICS}
    for bad in ("/eha/nope", "/eha/pump/applied", "sensors/all"):   # applied: realtime only, not a lockstep topic
        try:
            select_topics(setup, [bad])
        except ValueError as exc:
            assert repr(bad) in str(exc) and "/eha/pump/command" in str(exc)
        else:
            raise AssertionError(f"{bad} accepted")


def test_run_scenario_records_only_the_topics_asked_for(tmp_path):
    """--topics: the bags hold exactly those topics, one message per sample; the results do
    not depend on what is recorded; an unknown name is one line and exit 2, before anything runs."""
    import json

    import yaml
    sc = temp_scenario(tmp_path, duration_s=1.0)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    base = [sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--no-figures", "--domain-id", str(next_domain())]
    r = subprocess.run(base + ["--out", str(tmp_path / "bad"), "--topics", "/eha/sensors/all", "/eha/typo"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "'/eha/typo' is not a topic of the graph" in r.stderr
    assert not (tmp_path / "bad" / "bags").exists()
    runs, out = {}, {}
    for tag, extra in (("subset", ["--topics", "eha/sensors/all", "/eha/pump/command", "/diagnostics"]),
                       ("none", ["--no-record"])):
        r = subprocess.run(base + ["--out", str(tmp_path / tag)] + extra, env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[tag], out[tag] = json.loads((tmp_path / tag / "results.json").read_text()), r.stdout
    assert "recording 3 topic(s): /eha/sensors/all /eha/pump/command /diagnostics" in out["subset"]
    assert "`analyze` cannot rebuild these runs" in out["subset"]   # it needs the per-sensor topics
    assert runs["subset"] == runs["none"]
    for run in ("no_ftc", "ftc"):
        info = yaml.safe_load((tmp_path / "subset" / "bags" / run / "metadata.yaml").read_text())
        counts = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]}
        assert set(counts) == {"/eha/sensors/all", "/eha/pump/command", "/diagnostics"}, counts
        assert counts["/eha/sensors/all"] == counts["/eha/pump/command"] == 1001
