"""analyze on the bags a user really has: one run's bag of a signal-following fault (stuck), a
killed recording brought back with ``bag recover``, a recording cut short (--partial), and a
namespaced actuator's bag.  Every result is compared with the results.json of the same run.

One short lockstep run_scenario (1.5 s, the rod-pressure sensor stuck from 0.7 s for 0.4 s) is
made once for this module.
"""
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_recover_"))

from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from graph_util import next_domain  # noqa: E402

SCENARIO = {"name": "stuck_test", "duration_s": 1.5,
            "reference": {"amplitude_m": 0.02, "frequency_rad_s": 1.25},
            "windows_s": [[0.0, 0.7], [0.7, 1.5]],
            "faults": [{"kind": "stuck", "sensor": "rod_pressure", "onset_s": 0.7, "duration_s": 0.4}]}
N = 1501


@pytest.fixture(scope="module")
def stuck_run():
    from eha_ftc_ros.cli import run_scenario
    d = Path(tempfile.mkdtemp(prefix="bag_recover_"))
    (d / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO))
    out = d / "run"
    assert run_scenario.main([str(d / "scenario.yaml"), "--out", str(out), "--no-figures",
                              "--domain-id", str(next_domain())]) == 0
    yield out
    shutil.rmtree(d, ignore_errors=True)


def _results(out):
    return json.loads((Path(out) / "results.json").read_text())


def _analyze(args, capsys=None):
    from eha_ftc_ros.cli import analyze
    code = analyze.main([str(a) for a in args])
    return code


def test_single_bag_metrics_equal_the_runs_results(stuck_run, tmp_path):
    """analyze BAG (one run) scored the run without the scenario's faults: for a stuck, gain,
    noise, dropout or delay fault the fault-estimate error was taken without excluding the
    fault's onset and end (here 629.1 Pa for the no-FTC run, whose results.json says 844.6)."""
    runs = _results(stuck_run)
    for tag in ("no_ftc", "ftc"):
        out = tmp_path / tag
        assert _analyze([stuck_run / "bags" / tag, "--out", out, "--no-figures"]) == 0
        single = _results(out)
        assert single["run"] == tag
        assert single["metrics"] == runs[tag], tag


def _cut_after_data(src: Path, dst: Path) -> Path:
    """A copy of bag ``src`` as a SIGKILLed recorder leaves it: its .mcap cut after the last
    complete chunk (no summary, no footer), no metadata.yaml."""
    from mcap.reader import make_reader
    (f,) = sorted(src.glob("*.mcap"))
    with open(f, "rb") as fh:
        last = make_reader(fh).get_summary().chunk_indexes[-1]
    dst.mkdir(parents=True)
    (dst / f.name).write_bytes(f.read_bytes()[:last.chunk_start_offset + last.chunk_length])
    return dst


def test_recovered_bag_keeps_scenario_config_and_custom_data(stuck_run, tmp_path):
    """bag recover dropped the MCAP attachments (the scenario and config YAML run_scenario stores)
    and the custom_data (run, ftc_enabled, mode): analyze of a recovered run bag asked for
    --scenario, and with it silently used the package's default config.  Now the recovered bag
    carries both, and analyze of it gives the run's results.json."""
    from eha_ftc_ros.bag.recover import main as bag_main
    orig = BagReader(stuck_run / "bags" / "ftc")
    killed = _cut_after_data(stuck_run / "bags" / "ftc", tmp_path / "killed")
    assert not (killed / "metadata.yaml").exists()
    rec = tmp_path / "recovered"
    assert bag_main(["recover", str(killed), str(rec)]) == 0
    r = BagReader(rec)
    assert r.counts() == orig.counts()
    assert r.attachments() == orig.attachments()
    assert "scenario.yaml" in r.attachments() and "config/uio_gains.yaml" in r.attachments()
    assert r.metadata["custom_data"] == orig.metadata["custom_data"]
    assert r.metadata["custom_data"]["run"] == "ftc"
    out = tmp_path / "analyzed"
    assert _analyze([rec, "--out", out, "--no-figures"]) == 0
    assert _results(out)["metrics"] == _results(stuck_run)["ftc"]


def test_partial_bag_reports_missing_samples_and_compares_like_with_like(stuck_run, tmp_path, capsys):
    """analyze --partial of a full no-FTC bag and an FTC bag cut short compared the no-FTC run's
    whole window with the FTC run's first part of it (eta of 82.6 % where both on the same samples
    give -5.6 %, on the paper bags), and results.json did not say that samples were missing.  Now
    both runs are scored on the samples both have, and results.json's ``coverage`` and the
    WARNING lines name the missing samples per window."""
    import numpy as np
    from mcap.reader import make_reader

    from eha_ftc_ros.bag.recover import recover
    from eha_ftc_ros.bag.runlog import RUNLOG_TOPICS
    # the FTC bag in small chunks, killed two thirds of the way through, then recovered
    small = tmp_path / "small"
    recover(stuck_run / "bags" / "ftc", small, chunk_size=64 * 1024)
    (f,) = small.glob("*.mcap")
    with open(f, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) > 6
    c = chunks[2 * len(chunks) // 3]
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes(f.read_bytes()[:c.chunk_start_offset + c.chunk_length // 2])
    part = tmp_path / "part"
    recover(killed, part)
    r = BagReader(part)
    assert 0 < min(r.counts()[t] for t in RUNLOG_TOPICS) < N
    out = tmp_path / "out"
    assert _analyze([stuck_run / "bags" / "no_ftc", part, "--out", out, "--no-figures"]) == 2  # not without --partial
    capsys.readouterr()
    assert _analyze([stuck_run / "bags" / "no_ftc", part, "--out", out, "--no-figures", "--partial"]) == 0
    text = capsys.readouterr().out
    res = _results(out)
    cov = res["coverage"]
    assert list(cov) == ["ftc"]
    ftc = cov["ftc"]
    kept = ftc["samples"]
    assert ftc["expected"] == N and ftc["missing"] == N - kept > 0 and ftc["scored_samples"] == kept
    assert sum(w["expected"] for w in ftc["windows"]) == N
    assert sum(w["samples"] for w in ftc["windows"]) == kept
    assert f"WARNING ftc: {kept} of {N} samples complete on every topic ({N - kept} missing)" in text
    assert f"both runs scored on the {kept} samples present in both" in text
    assert (out / "table.txt").read_text().count("WARNING") == 2
    assert [w for w in res["warnings"] if "samples" in w] == [line[len("WARNING "):] for line in text.splitlines()
                                                              if line.startswith("WARNING")]
    # the no-FTC column is that run's error on the samples the FTC bag has (its node log)
    nf = np.load(stuck_run / "no_ftc.npz")
    t, e = nf["t"][:kept], np.abs(nf["x_ref"][:kept] - nf["x"][:kept, 0]) * 1e3
    for i, ((lo, hi), got) in enumerate(zip(SCENARIO["windows_s"], res["no_ftc"]["e_max_mm"])):
        m = (t >= lo) & ((t <= hi) if i == len(SCENARIO["windows_s"]) - 1 else (t < hi))
        assert got == pytest.approx(float(np.max(e[m])), rel=1e-12), i
    # one run cut short: its own coverage, no comparison line
    out1 = tmp_path / "out1"
    capsys.readouterr()
    assert _analyze([part, "--out", out1, "--no-figures", "--partial"]) == 0
    one = _results(out1)
    assert one["coverage"] == {"ftc": {k: v for k, v in ftc.items() if k != "scored_samples"}} and "present in both" not in capsys.readouterr().out
    # complete bags: no coverage key (results.json as the run wrote it)
    out2 = tmp_path / "out2"
    assert _analyze([stuck_run / "bags", "--out", out2, "--no-figures", "--partial"]) == 0
    assert _results(out2) == _results(stuck_run)


def _namespaced_copy(src: Path, dst: Path, spaces) -> Path:
    """A copy of run bag ``src`` as a namespaced actuator's recorder writes it: every /eha/ topic
    under each of ``spaces`` (/diagnostics, /clock absolute), attachments and custom_data kept."""
    from eha_ftc_ros.bag.writer import BagWriter
    r = BagReader(src)
    names = {t: ([f"/{ns}{t}" for ns in spaces] if t.startswith("/eha/") else [t]) for t in r.topics()}
    with BagWriter(dst, custom_data=r.metadata["custom_data"]) as w:
        for name, data in r.attachments().items():
            w.add_attachment(name, data)
        for t, ty in r.topics().items():
            for new in names[t]:
                w.add_topic(new, ty, r.channel_metadata(t).get("offered_qos_profiles"))
        for t, _ty, log_ns, data in r.messages():
            for new in names[t]:
                w.write(new, data, log_ns)
    return dst


def test_namespaced_actuator_bag(stuck_run, tmp_path, capsys):
    """The bag of an actuator in a namespace (graph actuators:=[left_aileron, ...]: its recorder
    writes /left_aileron/eha/...) was refused by analyze as lacking every /eha/ topic.  Now its
    namespace is found from the topics; a bag with two actuators needs --namespace."""
    from eha_ftc_ros.cli.open_loop import open_loop
    runs = _results(stuck_run)
    left = _namespaced_copy(stuck_run / "bags" / "ftc", tmp_path / "left", ["left_aileron"])
    out = tmp_path / "out"
    assert _analyze([left, "--out", out, "--no-figures"]) == 0
    assert _results(out)["metrics"] == runs["ftc"]
    rep, _log, _new = open_loop(left)
    assert rep["max_abs_difference_whole_run"] == 0.0
    both = _namespaced_copy(stuck_run / "bags" / "ftc", tmp_path / "both", ["left_aileron", "right_aileron"])
    capsys.readouterr()
    assert _analyze([both, "--out", tmp_path / "o2", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds the runs of 2 actuators ('/left_aileron', '/right_aileron')" in err[0] \
        and "--namespace" in err[0], err
    assert not (tmp_path / "o2").exists()
    assert _analyze([both, "--out", tmp_path / "o3", "--no-figures", "--namespace", "right_aileron"]) == 0
    assert _results(tmp_path / "o3")["metrics"] == runs["ftc"]
    capsys.readouterr()
    assert _analyze([both, "--out", tmp_path / "o4", "--no-figures", "--namespace", "/rudder"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "of namespace '/rudder'" in err[0] and "'/left_aileron'" in err[0], err


def test_analyze_shows_its_progress(stuck_run, tmp_path, capsys):
    """analyze read a 25-s run's bags for 16-75 s without a word: it now shows messages read,
    rate and ETA per bag on stdout, as run_scenario does (a line every 5 s, a live line on a
    terminal); stderr stays empty (errors there are one line)."""
    from eha_ftc_ros.bag.runlog import RUNLOG_TOPICS
    capsys.readouterr()
    assert _analyze([stuck_run / "bags", "--out", tmp_path / "out", "--no-figures"]) == 0
    cap = capsys.readouterr()
    err = cap.out
    assert cap.err == ""
    total = len(RUNLOG_TOPICS) * N
    for tag in ("no_ftc", "ftc"):
        assert f"reading {tag}:    5000/{total} messages  " in err, err
    assert _results(tmp_path / "out") == _results(stuck_run)


@pytest.fixture(scope="module")
def realtime_run():
    from eha_ftc_ros.cli import run_scenario
    d = Path(tempfile.mkdtemp(prefix="bag_recover_rt_"))
    (d / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO))
    out = d / "run"
    assert run_scenario.main([str(d / "scenario.yaml"), "--out", str(out), "--no-figures", "--mode", "realtime",
                              "--domain-id", str(next_domain())]) == 0
    yield out
    shutil.rmtree(d, ignore_errors=True)


def test_open_loop_of_a_realtime_bag(realtime_run, tmp_path, capsys):
    """replay --open-loop refused a realtime run's bag ('has several messages for one sample': the
    plant re-sends sample 0 until the loop closes), though the estimator's outputs are reproduced
    exactly from it.  It now reads it as analyze does; --node, which feeds a lockstep run's samples
    one by one, says why it cannot."""
    from eha_ftc_ros.cli import replay
    bag = realtime_run / "bags" / "ftc"
    assert BagReader(bag).metadata["custom_data"]["mode"] == "realtime"
    out = tmp_path / "ol"
    assert replay.main([str(bag), "--open-loop", "--out", str(out), "--no-figures"]) == 0
    rep = json.loads((out / "open_loop.json").read_text())
    assert rep["samples"] == N and rep["max_abs_difference_whole_run"] == 0.0
    capsys.readouterr()
    assert replay.main([str(bag), "--open-loop", "--node", "--out", str(tmp_path / "n"), "--no-figures",
                        "--domain-id", str(next_domain())]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a realtime run's" in err[0] and "without --node" in err[0], err
    assert not (tmp_path / "n").exists()


def test_single_bag_that_does_not_say_whether_ftc_was_on(stuck_run, tmp_path, capsys):
    """A bag without custom_data and without /diagnostics (a hand-made recording of the /eha/
    topics) was scored as the no-FTC run ("run": "no_ftc", "ftc_enabled": false) without a word,
    even when it was the FTC run.  Now its run is 'unknown' and a WARNING says why."""
    from eha_ftc_ros.bag.writer import BagWriter
    src = BagReader(stuck_run / "bags" / "ftc")
    bag = tmp_path / "bare"
    keep = [t for t in src.topics() if t.startswith("/eha/")]
    with BagWriter(bag) as w:
        for name, data in src.attachments().items():
            w.add_attachment(name, data)
        for t in keep:
            w.add_topic(t, src.topics()[t], src.channel_metadata(t).get("offered_qos_profiles"))
        for t, _ty, log_ns, data in src.messages(keep):
            w.write(t, data, log_ns)
    capsys.readouterr()
    assert _analyze([bag, "--out", tmp_path / "out", "--no-figures"]) == 0
    res = _results(tmp_path / "out")
    assert res["run"] == "unknown" and res["ftc_enabled"] is None and "coverage" not in res
    # no /diagnostics: the observer resets are unknown (null), not a measured 0; the rest is the run's
    assert res["metrics"] == {**_results(stuck_run)["ftc"], "observer_resets": None}
    assert _results(stuck_run)["ftc"]["observer_resets"] == 0
    assert "does not say whether FTC was on" in capsys.readouterr().out
    assert any("does not say whether FTC was on" in w for w in res["warnings"])


def test_pair_with_a_bag_without_attachments(stuck_run, tmp_path, capsys):
    """A no-FTC bag from run_scenario with an FTC bag that carries no attachments (a hand
    recording, or a bag recovered by the old 'bag recover') was refused as 'recorded from different
    setups (config/..., scenario.yaml differ)'.  Now the line says which bag carries nothing to
    compare and what to give."""
    from eha_ftc_ros.bag.writer import BagWriter
    src = BagReader(stuck_run / "bags" / "ftc")
    bare = tmp_path / "bare"
    with BagWriter(bare, custom_data=src.metadata["custom_data"]) as w:
        for t, ty in src.topics().items():
            w.add_topic(t, ty, src.channel_metadata(t).get("offered_qos_profiles"))
        for t, _ty, log_ns, data in src.messages():
            w.write(t, data, log_ns)
    capsys.readouterr()
    assert _analyze([stuck_run / "bags" / "no_ftc", bare, "--out", tmp_path / "o", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"bag {str(bare)!r} carries no scenario/config attachments" in err[0], err
    assert not (tmp_path / "o").exists()
    sc = tmp_path / "sc.yaml"
    sc.write_text(yaml.safe_dump(SCENARIO))
    assert _analyze([stuck_run / "bags" / "no_ftc", bare, "--out", tmp_path / "o", "--no-figures",
                     "--scenario", sc, "--config-dir", REPO / "config"]) == 0
    assert _results(tmp_path / "o") == _results(stuck_run)


def test_replay_fast_says_when_a_subscriber_fell_behind(tmp_path):
    """replay --fast (lossless by its acknowledgement waits) ignored a wait that timed out: with a
    subscriber that stopped taking messages it printed 'published 25001 messages' and exit 0, and
    the subscriber had lost most of them.  Now it says so on stderr."""
    import subprocess
    from eha_ftc_ros.cli.run_scenario import node_env
    env = node_env(next_domain())
    sub = subprocess.Popen([sys.executable, str(Path(__file__).parent / "_bag_stuck_subscriber.py"),
                            "/eha/reference"], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "READY"
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.replay", str(REPO / "bags" / "paper_ftc"),
                            "--topics", "/eha/reference", "--fast", "--ack-every", "0"],
                           env=env, cwd=str(REPO), capture_output=True, text=True, timeout=300)
    finally:
        sub.kill()
        sub.wait(timeout=10)
        sub.stdout.close()
    assert r.returncode == 0, r.stderr
    assert "replay: published 25001 messages on 1 topics" in r.stdout
    err = r.stderr.strip().splitlines()
    assert err == ["replay: warning: not every reader acknowledged within 5 s on /eha/reference (1x): "
                   "a subscriber fell behind and may have lost messages"], r.stderr


def test_a_scenario_other_than_the_recorded_one(stuck_run, tmp_path, capsys):
    """analyze --scenario with a shorter scenario than the bag's run scored the bag's first part
    as if it were the whole run, without a word; a scenario of the same length with another fault
    (here onset 0.9 s instead of 0.7 s) scored the run against faults it did not have (a fault
    estimate error of thousands of Pa).  Now the first is refused (one line) and the second says
    so in a WARNING and results.json's warnings."""
    bag = stuck_run / "bags" / "ftc"
    short = tmp_path / "short.yaml"
    short.write_text(yaml.safe_dump({**SCENARIO, "duration_s": 1.0, "windows_s": [[0.0, 0.7], [0.7, 1.0]]}))
    capsys.readouterr()
    assert _analyze([bag, "--out", tmp_path / "o1", "--no-figures", "--scenario", short]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"analyze: error: bag {str(bag)!r} holds a complete run of {N} samples (1.5 s), the scenario "
                   "'stuck_test' 1001 (1 s): give the scenario it was recorded with"], err
    assert not (tmp_path / "o1").exists()
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**SCENARIO, "faults": [{**SCENARIO["faults"][0], "onset_s": 0.9}]}))
    assert _analyze([bag, "--out", tmp_path / "o2", "--no-figures", "--scenario", other]) == 0
    warn = f"--scenario {other} is not the scenario the bag {str(bag)!r} was recorded with"
    assert warn in capsys.readouterr().out
    assert any(w.startswith(warn) for w in _results(tmp_path / "o2")["warnings"])
    same = tmp_path / "same.yaml"  # the same scenario, written another way: no warning, the run's results
    same.write_text(yaml.safe_dump(SCENARIO, default_flow_style=True))
    assert _analyze([stuck_run / "bags", "--out", tmp_path / "o3", "--no-figures", "--scenario", same]) == 0
    assert _results(tmp_path / "o3") == _results(stuck_run)


def _descendants(root: int):
    """(pid, command line) of every process below ``root``, from /proc."""
    kids = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                kids.setdefault(ppid, []).append((int(d.name), (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()))
            except (OSError, ValueError, IndexError):
                pass
    out, todo = [], [root]
    while todo:
        for pid, cmd in kids.get(todo.pop(), []):
            out.append((pid, cmd))
            todo.append(pid)
    return out


def test_run_scenario_names_recover_when_the_recorder_was_killed(tmp_path):
    """A recorder process killed during a run (OOM, SIGKILL) ended run_scenario with
    "node(s) failed: {..., 'recorder': -9}" and the node logs, nothing about the bag it left.  Now
    the line says the recorder was killed and gives the bag recover command for that bag."""
    import signal
    import subprocess
    sc = tmp_path / "scenario.yaml"
    sc.write_text(yaml.safe_dump(SCENARIO))
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(out),
                          "--no-figures", "--deployment", "processes", "--domain-id", str(next_domain())],
                         cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        while p.poll() is None and killed is None:  # the recorder process, once it has created its bag
            for pid, cmd in _descendants(p.pid):
                if "eha_ftc_ros.bag.record_node" in cmd and list((out / "bags" / "no_ftc").glob("*.mcap")):
                    try:
                        os.kill(pid, signal.SIGKILL)
                        killed = pid
                    except ProcessLookupError:
                        pass
        _out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert killed is not None and p.returncode == 1
    first = err.strip().splitlines()[0]
    bag = out / "bags" / "no_ftc"
    assert first.startswith("run_scenario: error: the no_ftc run: node(s) failed:") and \
        f"the recorder was killed by signal 9: the recording was killed before it was closed: recover its " \
        f"complete chunks with `bag recover {bag} {bag}_recovered`" in first, first


def test_analyze_into_a_closed_pipe_still_writes_its_results(stuck_run, tmp_path):
    """`analyze DIR/bags --out X | head -1`: the progress line written into the closed pipe was a
    BrokenPipeError, reported as "--out X: writing failed: Broken pipe (nothing was written)",
    exit 2.  The outputs do not depend on stdout's reader: written, exit 0, stderr empty."""
    import subprocess
    from eha_ftc_ros.cli.run_scenario import node_env
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.analyze", str(stuck_run / "bags"), "--out", str(out),
                          "--no-figures"], cwd=str(REPO), env=node_env(next_domain()),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # the reader is gone before anything is written
    err = p.stderr.read()
    p.stderr.close()
    assert p.wait(timeout=300) == 0, err
    assert err == ""
    assert _results(out) == _results(stuck_run)
