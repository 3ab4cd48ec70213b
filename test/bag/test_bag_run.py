"""Recorded run bags end to end: run_scenario records both runs (no message lost), analyze
agrees with simulate, open-loop replay, replay onto the graph, bad input, and compatibility
evidence (mcap + mcap_ros2, rosbags, schema text) on a real run bag.

The short lockstep run they use is the session fixture of conftest.py.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_run_"))

from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.bag.schema import SEPARATOR, message_definition  # noqa: E402
from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402

PER_SAMPLE = [
    "/clock", "/eha/sensors/raw/position", "/eha/sensors/raw/head_pressure", "/eha/sensors/raw/rod_pressure",
    "/eha/truth/joint_state", "/eha/truth/head_pressure", "/eha/truth/rod_pressure",
    "/eha/sensors/position", "/eha/sensors/head_pressure", "/eha/sensors/rod_pressure",
    "/eha/fault/injected/position", "/eha/fault/injected/head_pressure", "/eha/fault/injected/rod_pressure",
    "/eha/estimate/alpha", "/eha/estimate/joint_state", "/eha/estimate/head_pressure",
    "/eha/estimate/rod_pressure", "/eha/estimate/fault/rod_pressure", "/eha/estimate/residual",
    "/eha/pump/command", "/eha/reference",
]


def env_for(domain):
    """The environment run_scenario gives its node processes (domain, PYTHONPATH, logs)."""
    from eha_ftc_ros.cli.run_scenario import node_env
    return node_env(domain)


def run_cli(module, args, domain=None, timeout=120):
    return subprocess.run([sys.executable, "-m", module] + [str(a) for a in args], cwd=str(REPO),
                          env=env_for(domain or next_domain()), capture_output=True, text=True,
                          timeout=timeout)


# ------------------------------------------------------------------------------ recording
def test_run_scenario_records_both_runs_without_loss(run, n_samples):
    for tag in ("no_ftc", "ftc"):
        bag = run / "bags" / tag
        assert {p.name for p in bag.iterdir()} == {"metadata.yaml", f"{tag}_0.mcap"}
        reader = BagReader(bag)
        assert reader.complete
        counts = reader.counts()
        for topic in PER_SAMPLE:
            assert counts.get(topic) == n_samples, (tag, topic, counts.get(topic))
        # /diagnostics: every node at k % 100 == 0 (plus the recorder's own status)
        names = [st.name for _, _, m in reader.decoded("/diagnostics") for st in m.status]
        for node in ("eha/plant", "eha/fault_injector", "eha/estimator", "eha/controller"):
            assert names.count(node) == len(range(0, n_samples, 100)), node
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["custom_data"]["run"] == tag
        assert meta["message_count"] == sum(counts.values())
        # log time = header stamp = k T: the bag's time line is the simulated time
        assert meta["starting_time"]["nanoseconds_since_epoch"] == 0
        assert meta["duration"]["nanoseconds"] == (n_samples - 1) * 1_000_000
        assert {"scenario.yaml", "config/uio_gains.yaml"} <= set(reader.attachments())


def test_bag_values_equal_node_logs(run):
    """Every recorded value equals what the node published (its own .npz log)."""
    from eha_ftc_ros.bag.runlog import load_run
    log, _setup, _r = load_run(run / "bags" / "ftc")
    logs = run / "logs" / "ftc"
    P, I, E, C = (np.load(logs / f"{n}.npz") for n in ("plant", "fault_injector", "estimator", "controller"))
    assert log.ftc is True
    np.testing.assert_array_equal(log.t, P["t"])
    np.testing.assert_array_equal(log.x, P["x"])
    np.testing.assert_array_equal(log.y, I["y"])
    np.testing.assert_array_equal(log.healthy, I["healthy"])
    for k in ("xhat", "fhat", "alpha", "residual"):
        np.testing.assert_array_equal(getattr(log, k), E[k])
    np.testing.assert_array_equal(log.x_ref, C["x_ref"])
    np.testing.assert_array_equal(log.u, C["u"])
    np.testing.assert_array_equal(log.u, P["u_applied"])


# ------------------------------------------------------------------------------ analyze
def _assert_same(a, b, path="results"):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_analyze_agrees_with_simulate(run, work, capsys):
    from eha_ftc_ros.cli import analyze
    out = work / "analyzed"
    assert analyze.main([str(run / "bags"), "--out", str(out)]) == 0
    got = json.loads((out / "results.json").read_text())
    sim = json.loads((work / "sim" / "results.json").read_text())
    _assert_same(got, sim)
    assert got == sim  # in fact bit-identical
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert "position_error_comparison.png" in figs and "ftc_fault.png" in figs and len(figs) == 13
    assert "window [s]" in (out / "table.txt").read_text()
    # two bags given explicitly: the same
    out2 = work / "analyzed2"
    assert analyze.main([str(run / "bags" / "no_ftc"), str(run / "bags" / "ftc"), "--out", str(out2),
                         "--no-figures"]) == 0
    assert json.loads((out2 / "results.json").read_text()) == sim
    # two bags in the wrong order (or the FTC bag twice) compared FTC with FTC, exit 0: refused, one line
    for a, b in (("ftc", "no_ftc"), ("ftc", "ftc")):
        bad = work / f"analyzed_{a}_{b}"
        capsys.readouterr()
        assert analyze.main([str(run / "bags" / a), str(run / "bags" / b), "--out", str(bad), "--no-figures"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is the FTC run, given as the no-FTC run" in err[0], err
        assert not bad.exists()
    # one bag: that run's metrics, equal to simulate.run_summary
    from eha_ftc_ros.core import simulate as S
    out3 = work / "analyzed_single"
    assert analyze.main([str(run / "bags" / "ftc"), "--out", str(out3), "--no-figures"]) == 0
    single = json.loads((out3 / "results.json").read_text())
    setup = S.load_setup(S.Scenario.from_yaml(work / "scenario.yaml"))
    ref = S.run_summary(S.run(setup, True), setup.scenario.windows_s, setup.gate_params.arm_after_s)
    assert single["run"] == "ftc"
    _assert_same(single["metrics"], json.loads(json.dumps(S.metrics.to_json_types(ref))))
    # a scenario window past the run's end (it was a TypeError, then an n/a row): refused, one line, exit 2
    doc = yaml.safe_load((work / "scenario.yaml").read_text())
    doc["windows_s"] = [[0.0, doc["duration_s"]], [doc["duration_s"] + 1.0, doc["duration_s"] + 2.0]]
    late = work / "scenario_late_window.yaml"
    late.write_text(yaml.safe_dump(doc))
    out4 = work / "analyzed_late_window"
    capsys.readouterr()
    assert analyze.main([str(run / "bags" / "ftc"), "--out", str(out4), "--no-figures", "--scenario", str(late)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "windows_s[1] = [2.2, 3.2] is not inside the run [0, duration_s = 1.2]" in err[0], err
    assert not out4.exists()


# ------------------------------------------------------------------------------ open loop
def _copy_with_attachment(src: Path, dst: Path, name: str, edit) -> Path:
    """A copy of bag directory ``src`` at ``dst`` whose attachment ``name`` is ``edit(data)``
    (records, metadata and every other attachment copied as they are)."""
    import shutil

    from mcap.reader import make_reader
    from mcap.writer import Writer
    shutil.copytree(src, dst)
    (f_in,) = sorted(src.glob("*.mcap"))
    with open(f_in, "rb") as fi, open(dst / f_in.name, "wb") as fo:
        r, w = make_reader(fi), Writer(fo)
        header = r.get_header()
        w.start(header.profile, header.library)
        summary = r.get_summary()
        sids = {sid: w.register_schema(sc.name, sc.encoding, sc.data) for sid, sc in summary.schemas.items()}
        cids = {cid: w.register_channel(ch.topic, ch.message_encoding, sids.get(ch.schema_id, 0), ch.metadata)
                for cid, ch in summary.channels.items()}
        for _sc, ch, m in r.iter_messages(log_time_order=False):
            w.add_message(cids[ch.id], m.log_time, m.data, m.publish_time, m.sequence)
        for att in r.iter_attachments():
            data = edit(bytes(att.data)) if att.name == name else bytes(att.data)
            w.add_attachment(att.create_time, att.log_time, att.name, att.media_type, data)
        for md in r.iter_metadata():
            w.add_metadata(md.name, md.metadata)
        w.finish()
    return dst


def test_analyze_refuses_two_bags_of_different_setups(run, work, capsys):
    """analyze scored both bags with the first bag's scenario and configuration: an FTC bag of
    another scenario (here: other windows) or other gains was compared against this one's no-FTC run
    in a table that named only one.  Refused, one line, nothing written; --scenario and --config-dir
    given explicitly still score both with that one setup."""
    from eha_ftc_ros.cli import analyze
    other_sc = _copy_with_attachment(run / "bags" / "ftc", work / "diff_setup" / "sc_ftc", "scenario.yaml",
                                     lambda d: d + b"\nwindows_s: [[0.0, 1.0]]\n")
    other_cfg = _copy_with_attachment(run / "bags" / "ftc", work / "diff_setup" / "cfg_ftc",
                                      "config/uio_gains.yaml", lambda d: d + b"\n# another design\n")
    for bag, what in ((other_sc, "scenario.yaml differs"), (other_cfg, "config/uio_gains.yaml differs")):
        out = work / "diff_setup" / f"out_{bag.name}"
        capsys.readouterr()
        assert analyze.main([str(run / "bags" / "no_ftc"), str(bag), "--out", str(out), "--no-figures"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "recorded from different setups" in err[0] and what in err[0], err
        assert not out.exists()
    out = work / "diff_setup" / "explicit"      # the user's own setup for both: allowed
    assert analyze.main([str(run / "bags" / "no_ftc"), str(other_cfg), "--out", str(out), "--no-figures",
                         "--scenario", str(work / "scenario.yaml"), "--config-dir", str(REPO / "config")]) == 0
    assert json.loads((out / "results.json").read_text()) == json.loads((work / "sim" / "results.json").read_text())


def test_open_loop_same_gains_is_exactly_zero(run, work):
    from eha_ftc_ros.cli.open_loop import open_loop
    rep, log, new = open_loop(run / "bags" / "ftc")
    assert rep["max_abs_difference_whole_run"] == 0.0
    assert all(v["max_abs"] == 0.0 and v["rms"] == 0.0 for v in rep["differences"].values())
    for k in ("xhat", "fhat", "alpha", "residual"):
        np.testing.assert_array_equal(new[k], getattr(log, k))
    assert rep["recorded"]["detection_delay_s"] == rep["replayed"]["detection_delay_s"] is not None


def test_open_loop_other_gains_table_and_plot(run, work, other_gains):
    g = other_gains
    out = work / "open_loop"
    r = run_cli("eha_ftc_ros.cli.replay", ["--open-loop", run / "bags" / "ftc", "--gains", g, "--out", out])
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "open_loop.json").read_text())
    d = rep["differences"]["fault_estimate_rod_pressure_pa"]
    assert d["max_abs"] > 0 and d["rms"] > 0
    assert rep["differences"]["state_position_m"]["max_abs"] > 0
    assert rep["replayed"]["detection_delay_s"] is not None
    assert "detection delay" in r.stdout and "max |diff|" in r.stdout
    assert (out / "open_loop.png").stat().st_size > 10_000
    assert sorted(p.name for p in out.iterdir()) == ["open_loop.json", "open_loop.npz", "open_loop.png",
                                                     "open_loop.txt"]


# ------------------------------------------------------------------------------ bad input
def _bad_bags(tmp: Path, good: Path):
    corrupt = tmp / "corrupt.mcap"
    corrupt.write_bytes(b"this is not an mcap file" * 100)
    data = (good / "ftc_0.mcap").read_bytes()
    truncated = tmp / "truncated" / "truncated_0.mcap"
    truncated.parent.mkdir()
    truncated.write_bytes(data[: len(data) // 2])
    from mcap.reader import make_reader
    with open(good / "ftc_0.mcap", "rb") as f:
        chunk = max(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_length)
    flipped = bytearray(data)
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside the compressed records
    flipped[mid:mid + 64] = bytes(b ^ 0xFF for b in flipped[mid:mid + 64])
    damaged = tmp / "damaged.mcap"
    damaged.write_bytes(bytes(flipped))
    unknown = tmp / "unknown_type"
    with BagWriter(unknown) as w:
        w.add_topic("/eha/x", "nosuch_pkg/msg/Thing", schema_text="float64 x\n")
        w.write("/eha/x", b"\x00\x01\x00\x00" + bytes(8), 0)
    return {"missing": tmp / "missing_bag", "corrupt": corrupt, "truncated": truncated.parent,
            "damaged": damaged, "unknown_type": unknown}


def test_bad_input_exit_2_and_nothing_written(run, tmp_path):
    bags = _bad_bags(tmp_path, run / "bags" / "ftc")
    for name, bag in bags.items():
        clis = [("eha_ftc_ros.cli.analyze", [bag])]
        if name in ("missing", "truncated"):
            clis.append(("eha_ftc_ros.cli.replay", ["--open-loop", bag]))
        for module, args in clis:
            out = tmp_path / f"out_{name}_{module.rsplit('.', 1)[1]}"
            r = run_cli(module, args + ["--out", out, "--no-figures"])
            assert r.returncode == 2, (name, module, r.stdout, r.stderr)
            assert "error:" in r.stderr and "Traceback" not in r.stderr, (name, r.stderr)
            assert not out.exists(), (name, module)
            assert not [p for p in tmp_path.iterdir() if p.name.startswith(f".{out.name}")], name
    # publishing: bad bag, topic not in the bag, unknown type
    good = run / "bags" / "ftc"
    cases = {"missing": [bags["missing"]], "truncated": [bags["truncated"]], "corrupt": [bags["corrupt"]],
             "topic": [good, "--topics", "/eha/not_there"], "type": [bags["unknown_type"]]}
    for name, args in cases.items():
        r = run_cli("eha_ftc_ros.cli.replay", args)
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert "error:" in r.stderr and "Traceback" not in r.stderr, (name, r.stderr)
        if name == "topic":
            assert "/eha/not_there" in r.stderr
        if name == "type":
            assert "nosuch_pkg/msg/Thing" in r.stderr


def test_replay_and_analyze_bad_options_and_files_before_the_bag(tmp_path, capsys):
    """replay / analyze: a truncated --gains file is one line with its line and column, a --out
    that cannot be written is one line, numeric options that make no sense are argparse errors;
    all exit 2 before the bag is touched (the bag here does not even exist)."""
    import pytest

    from eha_ftc_ros.cli import analyze, replay
    truncated = tmp_path / "gains.yaml"
    truncated.write_text((REPO / "config" / "uio_gains.yaml").read_text()[:700])
    afile = tmp_path / "a_file"
    afile.write_text("x\n")
    bag = tmp_path / "no_bag"
    out = tmp_path / "out"
    for tool, argv, needle in (
            (replay, ["--open-loop", bag, "--gains", truncated, "--out", out],
             f"{truncated}: not valid YAML: line 15, column 4: "),
            (replay, ["--open-loop", bag, "--gains", tmp_path, "--out", out], f"{tmp_path}: is a directory"),
            (replay, ["--open-loop", bag, "--out", afile], "exists and is not a directory"),
            (replay, ["--open-loop", bag, "--out", "/proc/rs"], "--out '/proc/rs': cannot write in '/proc'"),
            (analyze, [bag, "--out", "/proc/rs"], "--out '/proc/rs': cannot write in '/proc'")):
        code = tool.main([str(a) for a in argv])
        err = capsys.readouterr().err.strip().splitlines()
        prog = tool.__name__.rsplit(".", 1)[1]
        assert code == 2 and len(err) == 1 and err[0].startswith(f"{prog}: error: ") and needle in err[0], (argv, err)
        assert not out.exists()
    for opt, val, needle in (("--rate", "nan", "must be a finite number > 0"), ("--rate", "0", "> 0"),
                             ("--start-offset", "-1", "must be a finite number >= 0"),
                             ("--wait-timeout", "inf", "must be a finite number > 0"),
                             ("--window", "0", "must be an integer >= 1"),
                             ("--ack-every", "-3", "must be an integer >= 0"),
                             ("--loop-count", "1.5", "expected an integer"),
                             ("--domain-id", "233", "valid ROS domain ids are 0-232 (Fast DDS limit)")):
        with pytest.raises(SystemExit) as exc:
            replay.main([str(bag), opt, val])
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert exc.value.code == 2 and last.startswith(f"replay: error: argument {opt}: ") and needle in last, last


def test_replay_refuses_options_of_the_other_mode_and_an_offset_past_the_end(run, tmp_path, capsys):
    """replay BAG --node --gains G (no --open-loop) published the whole bag, --loop-count without
    --loop played once, --domain-id without --node was ignored, and a --start-offset past the end
    published nothing with exit 0. Now: exit 2 and one line naming the option."""
    import pytest

    from eha_ftc_ros.cli import replay
    bag = str(run / "bags" / "ftc")
    for argv, needle in (([bag, "--node"], "--node: only with --open-loop"),
                         ([bag, "--gains", "g.yaml", "--out", str(tmp_path / "o")], "--gains, --out: only with --open-loop"),
                         ([bag, "--loop-count", "2"], "--loop-count: only with --loop"),
                         ([bag, "--open-loop", "--out", str(tmp_path / "o"), "--domain-id", "5"],
                          "--domain-id: only with --open-loop --node")):
        with pytest.raises(SystemExit) as exc:
            replay.main(argv)
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert exc.value.code == 2 and last.startswith("replay: error: ") and needle in last, (argv, last)
    assert not (tmp_path / "o").exists()
    code = replay.main([bag, "--fast", "--topics", "/eha/pump/command", "--wait-for", "/eha/pump/command:0",
                        "--start-offset", "100"])
    out = capsys.readouterr()
    assert code == 2 and "published" not in out.out, out
    assert out.err.strip().splitlines() == ["replay: error: --start-offset 100 s is past the end of the bag "
                                            "(no message of the replayed topics at or after it)"], out.err


# ------------------------------------------------------------------------------ replay onto the graph
def test_replay_fast_remap_clock_offset_rate(run, n_samples):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import FluidPressure, JointState
    bag = run / "bags" / "ftc"
    recorded = [m.velocity[0] for _, _, m in BagReader(bag).decoded("/eha/pump/command")]
    rod = [m.fluid_pressure for _, _, m in BagReader(bag).decoded("/eha/sensors/rod_pressure")]
    domain = next_domain()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    ex = SingleThreadedExecutor(context=ctx)
    node = rclpy.create_node("replay_sink", context=ctx)
    ex.add_node(node)
    # --fast needs a consumer that cannot be overrun: KEEP_ALL (or pacing with --pace-topic)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = {"cmd": [], "rod": [], "clock": []}
    node.create_subscription(JointState, "/replayed/command", lambda m: got["cmd"].append(m.velocity[0]), qos)
    node.create_subscription(FluidPressure, "/eha/sensors/rod_pressure",
                             lambda m: got["rod"].append(m.fluid_pressure), qos)
    node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(m.clock.sec * 10**9 + m.clock.nanosec),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        def play(args):
            proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.replay", str(bag)] + args,
                                    cwd=str(REPO), env=env_for(domain), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            t0 = time.monotonic()
            while proc.poll() is None and time.monotonic() - t0 < 60:
                ex.spin_once(timeout_sec=0.01)
            total, quiet = -1, time.monotonic()
            while time.monotonic() - quiet < 0.3 and time.monotonic() - t0 < 60:  # drain
                ex.spin_once(timeout_sec=0.01)
                now_total = sum(len(v) for v in got.values())
                if now_total != total:
                    total, quiet = now_total, time.monotonic()
            out, err = proc.communicate(timeout=5)
            assert proc.returncode == 0, err
            return out

        play(["--fast", "--topics", "/eha/pump/command", "/eha/sensors/rod_pressure", "--remap",
              "/eha/pump/command:=/replayed/command", "--clock", "--wait-for", "/replayed/command",
              "/eha/sensors/rod_pressure", "/clock"])
        assert got["cmd"] == recorded and got["rod"] == rod  # every message, in order, same values
        assert got["clock"] == [k * 1_000_000 for k in range(n_samples)]
        for v in got.values():
            v.clear()
        # original timing at rate 4 from 0.6 s on: 0.6 s of bag in ~0.15 s
        t0 = time.monotonic()
        out = play(["--rate", "4", "--start-offset", "0.6", "--topics", "/eha/pump/command", "--remap",
                    "/eha/pump/command:=/replayed/command", "--wait-for", "/replayed/command"])
        assert got["cmd"] == recorded[600:]
        assert time.monotonic() - t0 > 0.14
        assert "published" in out
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()


# ------------------------------------------------------------------------------ compatibility evidence
def _ros_equal(mcap_obj, ros_msg, path="msg"):
    """A decoded mcap_ros2 / rosbags object equals the rclpy message, field by field."""
    fields = ros_msg.get_fields_and_field_types()
    for name in fields:
        a, b = getattr(mcap_obj, name), getattr(ros_msg, name)
        if hasattr(b, "get_fields_and_field_types"):
            _ros_equal(a, b, f"{path}.{name}")
        elif isinstance(b, (list, tuple)) and b and hasattr(b[0], "get_fields_and_field_types"):
            assert len(a) == len(b), f"{path}.{name}"
            for i, (x, y) in enumerate(zip(a, b)):
                _ros_equal(x, y, f"{path}.{name}[{i}]")
        else:
            if isinstance(b, bytes) and len(b) == 1:  # ROS byte: rclpy gives bytes, the others int
                b = b[0]
            if isinstance(b, (str, int, float, bool)):
                assert a == b, f"{path}.{name}: {a!r} != {b!r}"
            else:
                assert list(np.ravel(a)) == list(np.ravel(b)), f"{path}.{name}: {a!r} != {b!r}"


def test_every_message_decodes_with_mcap_ros2_and_equals_rclpy(run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = run / "bags" / "ftc"
    ros = [(t, m) for t, _, m in BagReader(bag).decoded()]
    with open(bag / "ftc_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        dec = [(ch.topic, obj) for _s, ch, _m, obj in reader.iter_decoded_messages(log_time_order=True)]
    assert len(dec) == len(ros) == sum(BagReader(bag).counts().values())
    for (t1, a), (t2, b) in zip(dec, ros):
        assert t1 == t2
        _ros_equal(a, b, t1)


def test_rosbags_reader_same_counts_and_values(run):
    from rosbags.highlevel import AnyReader
    bag = run / "bags" / "ftc"
    ours = BagReader(bag)
    counts = ours.counts()
    ros = {}
    for t, _, m in ours.decoded():
        ros.setdefault(t, []).append(m)
    with AnyReader([bag]) as ar:
        got = {}
        for conn, _ts, raw in ar.messages(connections=ar.connections):
            got.setdefault(conn.topic, []).append(ar.deserialize(raw, conn.msgtype))
        assert {c.topic: c.msgcount for c in ar.connections} == counts
        assert {c.topic: c.msgtype for c in ar.connections} == ours.topics()
    for topic, msgs in ros.items():
        assert len(got[topic]) == len(msgs), topic
        for a, b in zip(got[topic], msgs):
            _ros_equal(a, b, topic)


def test_schema_text_of_every_type_in_a_run_bag(run):
    from mcap.reader import make_reader
    bag = run / "bags" / "ftc"
    with open(bag / "ftc_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert all(ch.schema_id != 0 and ch.message_encoding == "cdr" and "offered_qos_profiles" in ch.metadata
               for ch in summary.channels.values())
    types = {s.name: s for s in summary.schemas.values()}
    assert set(types) >= {"rosgraph_msgs/msg/Clock", "sensor_msgs/msg/JointState", "sensor_msgs/msg/FluidPressure",
                          "diagnostic_msgs/msg/DiagnosticArray"}
    for name, schema in types.items():
        assert schema.encoding == "ros2msg"
        text = schema.data.decode()
        assert text == message_definition(name)[1]
        pkg, _, typ = name.split("/")
        root = (Path(sys.prefix) / "share" / pkg / "msg" / f"{typ}.msg").read_text()
        assert text.startswith(root)
        blocks = text[len(root):].split("\n" + SEPARATOR + "\n")[1:]
        headers = [b.split("\n", 1)[0] for b in blocks]
        assert all(h.startswith("MSG: ") and "/msg/" not in h for h in headers), headers
        for h, b in zip(headers, blocks):
            dpkg, dtyp = h[5:].split("/")
            assert b.split("\n", 1)[1] == (Path(sys.prefix) / "share" / dpkg / "msg" / f"{dtyp}.msg").read_text()
        if name not in ("rosgraph_msgs/msg/Clock",):
            assert "MSG: std_msgs/Header" in headers and "MSG: builtin_interfaces/Time" in headers


def test_observer_resets_of_a_bag_are_unknown_without_diagnostics(run, tmp_path):
    """A bag's reset count comes from the estimator's /diagnostics: in the recorded run it is the
    count the run had (0 here, as simulate's); a bag without /diagnostics (a --topics subset) says
    nothing about resets, and was reported as a measured 0."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import FluidPressure

    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.bag.runlog import observer_resets
    from eha_ftc_ros.bag.writer import BagWriter
    with BagReader(run / "bags" / "ftc") as rd:
        assert observer_resets(rd, "", 1_000_000, 10 ** 9) == 0
    with BagWriter(tmp_path / "subset") as w:
        w.add_topic("/eha/sensors/rod_pressure", "sensor_msgs/msg/FluidPressure")
        for k in range(5):
            m = FluidPressure()
            m.header.stamp.nanosec = k * 1_000_000
            w.write("/eha/sensors/rod_pressure", serialize_message(m), k * 1_000_000, k * 1_000_000)
    with BagReader(tmp_path / "subset") as rd:
        assert observer_resets(rd, "", 1_000_000, 4) is None
