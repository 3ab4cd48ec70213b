"""run_scenario's runner: progress lines, and stall detection that stops a run whose loop makes
no progress (here: the graph process frozen with SIGSTOP) with an error naming where it stopped."""
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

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


def graph_of(pid: int, tag: str, module: str = "eha_ftc_ros.nodes.graph"):
    """The pid of run_scenario ``pid``'s ``module`` process of run ``tag`` (its params name the run's
    log directory), or None."""
    return next((p for p, cmd in children(pid) if f"{module} " in cmd and f"/logs/{tag}/" in cmd), None)


@pytest.mark.parametrize("jobs, tag, deployment", [(1, "no_ftc", "composed"), (2, "ftc", "composed"),
                                                   (1, "no_ftc", "processes")])
def test_stall_detection_names_the_stop(tmp_path, jobs, tag, deployment):
    """A frozen process (SIGSTOP: the graph, or the estimator of four processes) is reported within
    the stall timeout, naming its domain; with the two runs side by side the run beside it is
    stopped too; the processes still running wrote their Python stacks into the log tails shown."""
    sc = temp_scenario(tmp_path, duration_s=120.0)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    domain = next_domain()
    r = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(tmp_path / "g"),
                          "--domain-id", str(domain), "--no-figures", "--no-record", "--stall-timeout", "4",
                          "--jobs", str(jobs), "--deployment", deployment],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    frozen = beside = None
    composed = deployment == "composed"
    log = tmp_path / "g" / "logs" / tag / ("graph.log" if composed else "plant.log")
    try:
        t_end = time.monotonic() + 120
        while frozen is None and time.monotonic() < t_end and r.poll() is None:
            time.sleep(0.5)
            graph = graph_of(r.pid, tag, "eha_ftc_ros.nodes.graph" if composed else "eha_ftc_ros.nodes.estimator_node")
            if graph and log.exists() and "plant: scenario" in log.read_text():
                time.sleep(3.0)  # let the loop run a little
                beside = graph_of(r.pid, "no_ftc") if jobs == 2 else None
                os.kill(graph, signal.SIGSTOP)
                frozen = graph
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
    assert "no sample progress" in err and "stopped at" in err and ("graph" if composed else "estimator") in err, err
    if not composed:  # the three processes that were not frozen said where they wait: their spin loop
        assert err.count("Current thread") == 3 and "in spin" in err, err
    head = err.splitlines()[0]
    if jobs == 1:
        assert f"ROS_DOMAIN_ID={domain}" in head, err  # the user can look: ros2 node list
    else:  # the FTC run is on a domain of its own (--domain-id is the no-FTC run's), named all the same
        assert "ROS_DOMAIN_ID=" in head and f"ROS_DOMAIN_ID={domain}:" not in head, err
        assert beside is not None and (not Path(f"/proc/{beside}").exists()
                                       or "zombie" in Path(f"/proc/{beside}/status").read_text()), beside
    assert waited < 30


@pytest.mark.parametrize("sig, code, jobs, times", [(signal.SIGINT, 130, 1, 1), (signal.SIGTERM, 143, 2, 1),
                                                    (signal.SIGINT, 130, 2, 6)])
def test_an_interrupted_run_stops_its_nodes_and_exits_with_the_signals_code(tmp_path, sig, code, jobs, times):
    """Ctrl-C or SIGTERM while the loop runs: one line, every node process gone (both runs' with
    --jobs 2), and exit code 128 + the signal as a shell gives it (SIGTERM used to give 130 as well).
    Ctrl-C pressed again and again (``times``, 0.15 s apart) while the runs are being stopped: the
    second run's graph used to be left running when a Ctrl-C ended the wait for the first one."""
    sc = temp_scenario(tmp_path, duration_s=120.0)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    r = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(tmp_path / "g"),
                          "--domain-id", str(next_domain()), "--no-figures", "--no-record", "--jobs", str(jobs)],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tags = ("no_ftc", "ftc")[:jobs]
    try:
        logs = [tmp_path / "g" / "logs" / tag / "graph.log" for tag in tags]
        t_end = time.monotonic() + 120
        while not all(log.exists() and "plant: scenario" in log.read_text() for log in logs) \
                and time.monotonic() < t_end and r.poll() is None:
            time.sleep(0.3)
        graph = [graph_of(r.pid, tag) for tag in tags]
        assert None not in graph, "graph process never started"
        for i in range(times):
            if r.poll() is None:
                r.send_signal(sig)
            time.sleep(0.15 if i < times - 1 else 0.0)
        out, err = r.communicate(timeout=60)
    finally:
        if r.poll() is None:
            r.kill()
            r.wait()
    # one more Ctrl-C after run_scenario has returned its 130 ends the interpreter as Python does (-2)
    assert r.returncode == code or (times > 1 and r.returncode == -sig), (r.returncode, out, err)
    assert err.strip().splitlines()[-1] == "run_scenario: interrupted, nodes stopped", err
    for pid in graph:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_the_figures_are_written_is_one_line_and_its_code(tmp_path, sig, code):
    """After the runs, while results.json and the figures are written: before, the handlers were
    gone by then, and a Ctrl-C printed a KeyboardInterrupt traceback from inside matplotlib (exit
    -2), a SIGTERM killed the process without a word (-15) with 9 of 13 PNGs written."""
    sc = temp_scenario(tmp_path, duration_s=1.0)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    out = tmp_path / "g"
    r = subprocess.Popen([sys.executable, "-u", "-m", "eha_ftc_ros.cli.run_scenario", str(sc), "--out", str(out),
                          "--domain-id", str(next_domain()), "--no-record"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in r.stdout:  # the figures (about a second of matplotlib) start after this line
            if line.startswith("wrote ") and line.rstrip().endswith("results.json"):
                r.send_signal(sig)
                break
        rest, err = r.communicate(timeout=120)
    finally:
        if r.poll() is None:
            r.kill()
            r.wait()
    assert r.returncode == code, (r.returncode, err)
    assert err.strip().splitlines() == [f"run_scenario: interrupted while writing the figures "
                                        f"({out / 'results.json'} is complete)"], err
    assert "wrote" not in rest and json.loads((out / "results.json").read_text())["scenario"]


def test_select_topics_names_checks_and_realtime_needs(tmp_path):
    from eha_ftc_ros.bag.runlog import RUNLOG_TOPICS
    from eha_ftc_ros.cli.run_scenario import select_topics
    from eha_ftc_ros.core.simulate import Scenario, load_setup, package_config_dir
    setup = load_setup(Scenario.from_yaml(package_config_dir() / "scenarios" / "paper.yaml"))
    got, added = select_topics(setup, ["eha/sensors/all", "/eha/sensors/all", "/diagnostics"])
    assert got == ["/eha/sensors/all", "/diagnostics"] and added == []   # relative = absolute, once each
    got, added = select_topics(setup, ["/diagnostics"], mode="realtime")
    assert got[0] == "/diagnostics" and set(added) == set(RUNLOG_TOPICS) and set(got) == {"/diagnostics", *RUNLOG_TOPICS}
    from eha_ftc_ros.cli import run_scenario
    new = tmp_path / "new"
    assert run_scenario.main([str(package_config_dir() / "scenarios" / "paper.yaml"), "--out", str(new / "o"),
                              "--topics", "/eha/nope"]) == 2
    assert not new.exists()           # refused before its --out was created (it was left empty)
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
    domain = base[-1]
    # subset: the two runs side by side (--jobs 2), the no-FTC run on the given domain, the FTC run on
    # another; none: one after the other on the given domain (the default with --domain-id)
    for tag, extra in (("subset", ["--topics", "eha/sensors/all", "/eha/pump/command", "/diagnostics", "--jobs", "2"]),
                       ("none", ["--no-record"])):
        r = subprocess.run(base + ["--out", str(tmp_path / tag)] + extra, env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[tag], out[tag] = json.loads((tmp_path / tag / "results.json").read_text()), r.stdout
    assert "recording 3 topic(s): /eha/sensors/all /eha/pump/command /diagnostics" in out["subset"]
    assert "`analyze` cannot rebuild these runs" in out["subset"]   # it needs the per-sensor topics
    assert runs["subset"] == runs["none"]
    ran = {tag: re.findall(r"^(no_ftc|ftc): 1001 samples in .* \(composed, lockstep, domain (\d+)(, beside the \w+ run)?\)",
                           out[tag], re.M) for tag in out}
    assert [(t, d) for t, d, _ in ran["none"]] == [("no_ftc", domain), ("ftc", domain)] and \
        not any(b for _, _, b in ran["none"]), out["none"]
    (t0, d0, b0), (t1, d1, b1) = ran["subset"]
    assert (t0, d0, t1) == ("no_ftc", domain, "ftc") and d1 != domain and b0 and b1, out["subset"]
    for run in ("no_ftc", "ftc"):
        info = yaml.safe_load((tmp_path / "subset" / "bags" / run / "metadata.yaml").read_text())
        counts = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]}
        assert set(counts) == {"/eha/sensors/all", "/eha/pump/command", "/diagnostics"}, counts
        assert counts["/eha/sensors/all"] == counts["/eha/pump/command"] == 1001


# ------------------------------------------------------------------------------ bad input (simulate, run_scenario)
def _bad_inputs(tmp_path):
    """name -> (argv after the tool's name, text of the one-line error)."""
    import yaml
    afile = tmp_path / "a_file"
    afile.write_text("x\n")
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    good = temp_scenario(tmp_path, duration_s=0.5)
    doc = yaml.safe_load(good.read_text())

    def scenario(name, **over):
        p = tmp_path / f"{name}.yaml"
        p.write_text(yaml.safe_dump({k: v for k, v in {**doc, **over}.items() if v is not None}))  # None: key left out
        return str(p)
    onset = tmp_path / "onset.yaml"  # written by hand: safe_dump would write a float as 1.0e+308
    onset.write_text(good.read_text().split("faults:")[0] + "faults:\n  - {kind: bias, sensor: rod_pressure, "
                     "onset_s: 1.0e308, magnitude: 100.0}\n")
    wnull = tmp_path / "wnull.yaml"  # windows_s: with no value (safe_dump of None would leave the key out here)
    wnull.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "windows_s"}) + "windows_s:\n")
    dup = tmp_path / "dup.yaml"  # PyYAML keeps the last of two keys without a word: only the second fault ran
    dup.write_text(yaml.safe_dump({k: v for k, v in doc.items() if k != "faults"})
                   + "faults: [{kind: bias, sensor: rod_pressure, onset_s: 0.1, magnitude: 100.0}]\n"
                   + "faults: [{kind: bias, sensor: head_pressure, onset_s: 0.2, magnitude: 100.0}]\n")
    cfg = tmp_path / "cfg"
    cfg.mkdir()
    for f in (REPO / "config").glob("*.yaml"):
        (cfg / f.name).write_text(f.read_text())
    gains = yaml.safe_load((cfg / "uio_gains.yaml").read_text())
    gains["estimator"]["ros__parameters"]["gains"]["K"].pop()
    (cfg / "uio_gains.yaml").write_text(yaml.safe_dump(gains))
    return {
        "out_is_a_file": ([str(good), "--out", str(afile)], f"--out {str(afile)!r}: exists and is not a directory"),
        "out_in_proc": ([str(good), "--out", "/proc/rs"], "--out '/proc/rs': cannot write in '/proc'"),
        "scenario_is_a_dir": ([str(tmp_path), "--out", str(tmp_path / "o")], f"scenario {tmp_path}: is a directory"),
        "malformed_yaml": ([str(broken), "--out", str(tmp_path / "o")],
                           f"scenario {broken}: not valid YAML: line 2, column 1: "),
        "unknown_reference_key": ([scenario("ref", reference={"amplitude_m": 0.02, "wat": 1}), "--out", str(tmp_path / "o")],
                                  "unknown key 'wat' in reference (known: amplitude_m, frequency_rad_s, offset_m)"),
        "unsigned_exponent": ([str(onset), "--out", str(tmp_path / "o")],
                              "YAML 1.1 reads 1.0e308 as a string: a float needs a signed exponent, write 1.0e+308"),
        "scenario_estimator_key": ([scenario("est", estimator={"gains_file": "x.yaml"}), "--out", str(tmp_path / "o")],
                                   "est.yaml: unknown key 'gains_file' in estimator (known: file, gains, "),
        # a TypeError line ('PosixPath' / 'NoneType'), a traceback from simulate; a string read letter by letter
        "estimator_gains_not_a_name": ([scenario("eg", estimator={"gains": 5}), "--out", str(tmp_path / "o")],
                                       "eg.yaml: estimator.gains must be a file name in the config directory, got 5"),
        "estimator_outputs_a_string": ([scenario("eo", estimator={"measured_outputs": "position"}), "--out",
                                        str(tmp_path / "o")], "eo.yaml: estimator.measured_outputs must be a list "
                                                              "of sensor names (of position, head_pressure, "
                                                              "rod_pressure), got 'position'"),
        "sensor_noise_unbounded": ([scenario("sn", sensor_noise={"rod_pressure": {"quantization": 1e-320}}), "--out",
                                    str(tmp_path / "o")], "sn.yaml: sensor 'rod_pressure': quantization 9.99989e-321 "
                                                          "Pa is outside [2.5e-05, 2.5e+07] Pa"),
        # float() took these: true as 1 s, '2' as 2 s, a scale true as 1; config: was read by nothing
        "duration_a_string": ([scenario("ds", duration_s="0.5"), "--out", str(tmp_path / "o")],
                              "ds.yaml: duration_s must be a number, got '0.5'"),
        "window_bound_a_bool": ([scenario("wb", windows_s=[[False, 0.5]]), "--out", str(tmp_path / "o")],
                                "wb.yaml: windows_s[0] = [False, 0.5]: each bound must be a number, got False"),
        "override_scale_a_bool": ([scenario("sb", plant_overrides={"bulk_modulus_pa": {"scale": True}}), "--out",
                                   str(tmp_path / "o")], "plant_overrides: bulk_modulus_pa: scale must be a finite "
                                                         "number, got True"),
        # t_k = k T up to round(duration_s / T): 0.5006 s ran to 0.501 s, past its end and its last window
        "duration_not_whole_samples": ([scenario("dw", duration_s=0.5006, windows_s=[[0.0, 0.5006]]), "--out",
                                        str(tmp_path / "o")], "duration_s = 0.5006 is not a whole number of samples "
                                                              "(T = 0.001 s): use 0.5 or 0.501"),
        "reference_above_nyquist": ([scenario("nq", reference={"amplitude_m": 1e-6, "frequency_rad_s": 1e4}), "--out",
                                     str(tmp_path / "o")], "reference frequency_rad_s = 10000 is at or above the "
                                                           "Nyquist frequency pi / T = 3141.6 rad/s"),
        "config_key": ([scenario("ck", config={"foo": 1}), "--out", str(tmp_path / "o")],
                       "ck.yaml: unknown key(s) ['config']"),
        "gains_k_short": ([str(good), "--config-dir", str(cfg), "--out", str(tmp_path / "o")],
                          "uio_gains.yaml: gain K has 9 values, expected 10 (5 x 2)"),
        # windows: checked with the scenario, not after both runs (a traceback), and none past the run's
        # end (its row was n/a, or the window was cut short at the end without a word)
        "window_reversed": ([scenario("wrev", windows_s=[[0.4, 0.1]]), "--out", str(tmp_path / "o")],
                            "wrev.yaml: windows_s: windows[0] must have lo < hi, got (0.4, 0.1)"),
        "window_past_the_end": ([scenario("wlate", windows_s=[[0.0, 0.2], [0.2, 3.0]]), "--out", str(tmp_path / "o")],
                                "wlate.yaml: windows_s[1] = [0.2, 3] is not inside the run [0, duration_s = 0.5]"),
        "default_windows_short_run": ([scenario("wdef", windows_s=None), "--out", str(tmp_path / "o")],
                                      "windows_s[0] = [0, 6] is not inside the run [0, duration_s = 0.5] "
                                      "(the default paper windows; set windows_s)"),
        # the wrong type of a section was "'int' object is not iterable" and the like
        "faults_not_a_list": ([scenario("fnl", faults=3), "--out", str(tmp_path / "o")],
                              "fnl.yaml: faults must be a list, got 3"),
        "windows_null": ([str(wnull), "--out", str(tmp_path / "o")],
                         "wnull.yaml: windows_s must be a list of [start_s, end_s] pairs, got None"),
        # an unknown plant parameter was the dataclass's TypeError, with {scale: s} an AttributeError traceback
        "plant_override_unknown": ([scenario("pou", plant_overrides={"wat": {"scale": 2.0}}), "--out", str(tmp_path / "o")],
                                   "pou.yaml: unknown plant parameter(s) ['wat'] in plant_overrides"),
        "duplicate_key": ([str(dup), "--out", str(tmp_path / "o")], "key 'faults' given twice in one mapping (first on line "),
        "plant_override_nan_scale": ([scenario("pon", plant_overrides={"pump_displacement_m3_per_rad": {"scale": float("nan")}}),
                                      "--out", str(tmp_path / "o")],
                                     "plant_overrides: pump_displacement_m3_per_rad: scale must be a finite number, got nan"),
    }


BAD_INPUTS = ("out_is_a_file", "out_in_proc", "scenario_is_a_dir", "malformed_yaml", "unknown_reference_key",
              "unsigned_exponent", "scenario_estimator_key", "gains_k_short", "window_reversed",
              "window_past_the_end", "default_windows_short_run", "faults_not_a_list", "windows_null",
              "plant_override_unknown", "plant_override_nan_scale", "duplicate_key", "estimator_gains_not_a_name",
              "estimator_outputs_a_string", "sensor_noise_unbounded", "duration_a_string", "window_bound_a_bool",
              "override_scale_a_bool", "config_key", "duration_not_whole_samples", "reference_above_nyquist")


@pytest.mark.parametrize("name", BAD_INPUTS)
def test_cli_bad_input_one_line_exit_2_nothing_started(tmp_path, capsys, name):
    """simulate and run_scenario: a bad --out (a file, /proc), a directory or malformed YAML as the
    scenario, scenario and gains mistakes: one line naming the problem, exit 2, before any run
    (nothing written, no node started, no traceback)."""
    from eha_ftc_ros.cli import run_scenario, simulate
    argv, needle = _bad_inputs(tmp_path)[name]
    for tool in (simulate, run_scenario):
        code = tool.main(argv + ["--no-figures"])
        err = capsys.readouterr().err.strip().splitlines()
        prog = tool.__name__.rsplit(".", 1)[1]
        assert code == 2, (name, prog, err)
        assert len(err) == 1 and err[0].startswith(f"{prog}: error: ") and needle in err[0], (name, prog, err)
        assert not (tmp_path / "o").exists(), (name, prog)


def test_scenario_without_a_name_value_is_named_after_its_file(tmp_path):
    """``name:`` with no value is YAML null: the scenario was named "None"."""
    from eha_ftc_ros.core.simulate import Scenario
    p = temp_scenario(tmp_path, duration_s=0.5)
    p.write_text("\n".join(ln for ln in p.read_text().splitlines() if not ln.startswith("name:")) + "\nname:\n")
    assert Scenario.from_yaml(p).name == p.stem


def test_cli_empty_out_is_refused_not_the_current_directory(tmp_path, capsys, monkeypatch):
    """--out "" (an unset shell variable) was Path("") = the current directory: simulate wrote its
    results.json there, run_scenario cleared a previous run's bags and results.json there, analyze
    and campaign published into it. Now one line, exit 2, and the current directory stays empty."""
    from eha_ftc_ros.cli import analyze, campaign, run_scenario, simulate
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    sc = str(temp_scenario(tmp_path, duration_s=0.2))
    calls = {"simulate": lambda: simulate.main([sc, "--out", "", "--no-figures"]),
             "run_scenario": lambda: run_scenario.main([sc, "--out", "", "--no-record", "--no-figures"]),
             "analyze": lambda: analyze.main([str(tmp_path / "no_bag"), "--out", "", "--no-figures"]),
             "campaign": lambda: campaign.main([str(REPO / "config" / "campaigns" / "smoke.yaml"), "--out", "",
                                                "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "0.5"])}
    for prog, call in calls.items():
        assert call() == 2, prog
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"{prog}: error: --out '': is empty, give the output directory"], (prog, err)
        assert list(cwd.iterdir()) == [], prog


def test_cli_numeric_options_are_checked_when_given(tmp_path, capsys):
    """run_scenario: a domain id Fast DDS cannot open and non-finite / non-positive durations are
    argparse errors (exit 2, naming the option) -- not a Fast DDS port error, not stall
    detection silently off, not a run that aborts later."""
    from eha_ftc_ros.cli import run_scenario
    cases = {("--domain-id", "999"): "valid ROS domain ids are 0-232 (Fast DDS limit), got '999'",
             ("--domain-id", "-1"): "valid ROS domain ids are 0-232",
             ("--stall-timeout", "nan"): "must be a finite number > 0, got 'nan'",
             ("--stall-timeout", "0"): "must be a finite number > 0",
             ("--timeout", "-5"): "must be a finite number > 0, got '-5'",
             ("--timeout", "inf"): "must be a finite number > 0, got 'inf'"}
    base = [str(temp_scenario(tmp_path, duration_s=0.2)), "--out", str(tmp_path / "o"), "--no-record", "--no-figures"]
    for (opt, val), needle in cases.items():
        with pytest.raises(SystemExit) as exc:
            run_scenario.main(base + [opt, val])
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert exc.value.code == 2 and last.startswith(f"run_scenario: error: argument {opt}: ") and needle in last, last


def test_a_rerun_replaces_the_previous_runs_products_and_nothing_else(tmp_path):
    """Re-running into the same --out with --no-record / --no-figures used to leave the old
    bags and figures beside the new results.json, without a word."""
    from eha_ftc_ros.cli.run_scenario import clear_previous_run
    out = tmp_path / "paper"
    for d in ("bags/no_ftc", "bags/ftc", "logs/no_ftc", "logs/ftc", "figures", "bags/mine", "notes"):
        (out / d).mkdir(parents=True)
    for f in ("bags/no_ftc/metadata.yaml", "bags/ftc/metadata.yaml", "logs/ftc/plant.npz", "results.json",
              "no_ftc.npz", "ftc.npz", "mine.npz",
              "figures/position.png", "figures/readme.txt", "bags/mine/metadata.yaml", "notes/todo.md"):
        (out / f).write_text("x")
    gone = clear_previous_run(out)
    # the runs' no_ftc.npz / ftc.npz went too: they stayed, and a rerun interrupted in its FTC run
    # left the old ftc.npz beside the new no_ftc.npz
    assert gone == ["results.json", "no_ftc.npz", "ftc.npz", "bags/no_ftc", "bags/ftc", "logs/no_ftc", "logs/ftc",
                    "1 figures"]
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert left == ["bags/mine/metadata.yaml", "figures/readme.txt", "mine.npz", "notes/todo.md"]
    assert clear_previous_run(out) == []
    # a rerun refused for a bad option changes nothing (it used to delete the previous run first)
    from eha_ftc_ros.cli import run_scenario
    (out / "results.json").write_text("{}")
    (out / "bags" / "ftc").mkdir()
    (out / "bags" / "ftc" / "metadata.yaml").write_text("x")
    code = run_scenario.main([str(REPO / "config" / "scenarios" / "paper.yaml"), "--out", str(out),
                              "--topics", "/eha/nope"])
    assert code == 2 and (out / "results.json").read_text() == "{}" and (out / "bags" / "ftc" / "metadata.yaml").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--mode", "realtime", "--no-record"], "--mode realtime reads its results from the bags: drop --no-record"),
    (["--mode", "realtime", "--jobs", "2"], "--mode realtime runs keep wall time and must not share the CPU"),
    (["--topics", "/diagnostics", "--no-record"], "--topics selects what is recorded: drop --no-record")])
def test_run_scenario_conflicting_options_are_one_line_and_change_nothing(tmp_path, capsys, argv, needle):
    from eha_ftc_ros.cli import run_scenario
    out = tmp_path / "o"
    assert run_scenario.main([str(REPO / "config" / "scenarios" / "paper.yaml"), "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("run_scenario: error: ") and needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("module, argv, prog, needle", [
    ("eha_ftc_ros.cli.simulate", ["--bogus"], "simulate", "unrecognized arguments: --bogus"),
    ("eha_ftc_ros.cli.run_scenario", ["paper.yaml", "--mode", "fast"], "run_scenario", "argument --mode: invalid choice: 'fast'"),
    ("eha_ftc_ros.cli.analyze", [], "analyze", "the following arguments are required: bags, --out"),
    ("eha_ftc_ros.cli.replay", ["bag", "--loop-count", "2"], "replay", "--loop-count: only with --loop"),
    ("eha_ftc_ros.cli.synthesize_gains", ["--workers", "0"], "synthesize_gains", "argument --workers"),
    ("eha_ftc_ros.cli.synthesize_gains", ["--workers", "100000"], "synthesize_gains",
     "argument --workers: 100000 worker processes on a"),   # it started them all: the machine thrashed
    ("eha_ftc_ros.cli.campaign", ["spec.yaml", "--out", "o", "--workers", "100000"], "campaign",
     "argument --workers: 100000 worker processes on a"),
    ("eha_ftc_ros.cli.campaign", ["report"], "campaign report", "the following arguments are required: dir"),
    ("eha_ftc_ros.bag.recover", ["wat"], "bag", "argument cmd: invalid choice: 'wat'"),
    ("eha_ftc_ros.bag.recover", ["info"], "bag info", "the following arguments are required: path")])
def test_cli_usage_error_is_one_line(capsys, module, argv, prog, needle):
    """A usage error is one line, exit 2; argparse printed its whole usage above it."""
    import importlib
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2, err
    assert err == [err[0]] and err[0].startswith(f"{prog}: error: ") and needle in err[0] \
        and err[0].endswith(f"(see {prog} --help)"), err


def test_without_out_each_scenario_gets_its_own_results_directory(tmp_path, capsys, monkeypatch):
    """Without --out, simulate wrote every scenario to results/paper (a noise or fault scenario's
    results replaced the paper's) and run_scenario every scenario to results/graph (a second
    scenario's run removed the first one's results, bags and logs). Now results/<scenario file>."""
    from eha_ftc_ros.cli import run_scenario, simulate
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    a = temp_scenario(tmp_path, duration_s=0.3)
    b = a.with_name("other_scenario.yaml")
    b.write_text(a.read_text())
    assert simulate.main([str(a), "--no-figures"]) == 0
    assert simulate.main([str(b), "--no-figures"]) == 0
    assert (cwd / "results" / a.stem / "results.json").is_file()
    assert (cwd / "results" / "other_scenario" / "results.json").is_file()
    assert run_scenario.main([str(b), "--no-figures", "--no-record", "--domain-id", str(next_domain())]) == 0
    assert sorted(p.name for p in (cwd / "results").iterdir()) == sorted([a.stem, "other_scenario"])
    assert (cwd / "results" / "other_scenario" / "ftc.npz").is_file()      # run_scenario's, beside simulate's
    assert (cwd / "results" / a.stem / "results.json").is_file()           # the other scenario's are untouched
    capsys.readouterr()
