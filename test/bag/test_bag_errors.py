"""Bad output paths and a full disk (issue 9, item 8): ``record`` and the bag writer say what
went wrong in one line naming the file and the cause, exit nonzero, and leave nothing that looks
valid; on a full disk the recorder closes what it has into a readable bag and says so.

The read-only and full-disk cases mount a small tmpfs (root only; skipped otherwise)."""
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_"))

from eha_ftc_ros.bag.errors import BagError  # noqa: E402
from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402


@pytest.fixture
def tmpfs(tmp_path):
    """mount(size, ro=False) -> a fresh tmpfs directory; unmounted at the end."""
    mounts = []

    def mount(size, ro=False):
        if os.geteuid() != 0:
            pytest.skip("mounting a tmpfs needs root")
        d = tmp_path / f"mnt{len(mounts)}"
        d.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        mounts.append(d)
        return d
    yield mount
    for d in mounts:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _record(out, domain, *extra, timeout=30):
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.bag.record_node", "--ros-args",
                             "-p", f"output:={out}", *extra], cwd=str(REPO), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _bad_output_cases(tmp_path, tmpfs):
    regular = tmp_path / "a_file"
    regular.write_text("x")
    cases = [(regular / "bag", "Not a directory"), (Path("/proc/eha_bag"), "No such file")]
    if os.geteuid() == 0:
        cases.append((tmpfs("1m", ro=True) / "bag", "Read-only file system"))
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        cases.append((ro / "bag", "Permission denied"))
    return cases


def test_writer_bad_output_one_line_nothing_left(tmp_path, tmpfs):
    for path, cause in _bad_output_cases(tmp_path, tmpfs):
        with pytest.raises(BagError) as exc:
            BagWriter(path / "deeper")
        msg = str(exc.value)
        assert cause in msg and str(path / "deeper") in msg and "\n" not in msg, msg
        assert not path.exists() or path.is_file() is False and not any(path.iterdir())


def test_record_bad_output_one_line_exit_nonzero(tmp_path, tmpfs):
    domain = next_domain()
    for path, cause in _bad_output_cases(tmp_path, tmpfs):
        proc = _record(path, domain)
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode != 0, out
        errors = [line for line in out.splitlines() if "ERROR" in line]
        assert len(errors) == 1 and cause in errors[0] and str(path) in errors[0], out
        assert "Traceback" not in out, out
        assert not path.exists()
        print(errors[0])


def test_record_full_disk_closes_a_readable_bag(tmp_path, tmpfs):
    """A 3 MB tmpfs fills up while big incompressible messages arrive: the recorder says so in
    one line, exits 1 by itself, and the bag it leaves is complete and readable: a gapless
    prefix of the stream, with metadata.yaml counts equal to the file's."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    disk = tmpfs("3m")
    out = disk / "full_bag"
    domain = next_domain()
    proc = _record(out, domain, "-p", "topics:=['/eha/big']", "-p", "discovery_period_s:=0.1",
                   "-p", "flush_period_s:=0.2")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    ex = SingleThreadedExecutor(context=ctx)
    node = rclpy.create_node("big_publisher", context=ctx)
    ex.add_node(node)
    rng = random.Random(1)
    try:
        pub = node.create_publisher(String, "/eha/big", QoSProfile(depth=100))
        t_end = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() >= 1
        i = 0
        t_end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < t_end:
            noise = "".join(rng.choice("abcdefghijklmnopqrstuvwxyz0123456789") for _ in range(20000))
            pub.publish(String(data=f"{i:08d} {noise}"))
            i += 1
            ex.spin_once(timeout_sec=0.01)
        text, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
    assert proc.returncode == 1, text
    assert "Traceback" not in text, text
    errors = [line for line in text.splitlines() if "ERROR" in line]
    assert len(errors) == 1, text
    assert "No space left on device" in errors[0] and str(out) in errors[0], text
    assert "closed it as a readable bag" in errors[0], text
    print(errors[0])
    reader = BagReader(out)
    assert reader.complete
    got = [int(m.msg.data[:8]) for m in reader.decoded("/eha/big")]
    assert got == list(range(len(got))) and len(got) > 10, (len(got), got[:5])
    assert reader.metadata["message_count"] == reader.counts()["/eha/big"] == len(got)
    assert sorted(p.name for p in out.iterdir()) == ["full_bag_0.mcap", "metadata.yaml"]


def _run(module, *args):
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=str(REPO), env=env,
                          capture_output=True, text=True, timeout=120)


def test_unfinalised_bag_points_to_recover(tmp_path):
    """Issue 9, item 9: analyze and replay on a killed recorder's bag (complete chunks, no footer,
    no metadata.yaml) exit 2 with one line that says so and gives the recover command, which
    then turns it into a complete bag holding every flushed message."""
    import shutil
    from sensor_msgs.msg import FluidPressure
    from rclpy.serialization import serialize_message
    w = BagWriter(tmp_path / "live")
    w.add_topic("/eha/pressure", "sensor_msgs/msg/FluidPressure")
    for i in range(30):
        w.write("/eha/pressure", serialize_message(FluidPressure(fluid_pressure=float(i))), 1000 + i)
        if i % 10 == 9:
            w.flush_chunk()
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)  # what SIGKILL leaves: the writer never closed
    (killed / ".space_reserve").unlink()
    w.close()
    recovered = tmp_path / "killed_recovered"
    for module, args in (("eha_ftc_ros.cli.analyze", [killed, "--out", tmp_path / "out"]),
                         ("eha_ftc_ros.cli.replay", [killed]),
                         ("eha_ftc_ros.cli.replay", ["--open-loop", killed, "--out", tmp_path / "out"])):
        r = _run(module, *args)
        assert r.returncode == 2, (module, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "truncated" in lines[0], r.stderr
        assert f"bag recover {killed} {recovered}" in lines[0], r.stderr
        assert not (tmp_path / "out").exists()
    r = _run("eha_ftc_ros.bag.recover", "recover", killed, recovered)
    assert r.returncode == 0, r.stderr
    reader = BagReader(recovered)
    assert reader.complete
    assert [m.msg.fluid_pressure for m in reader.decoded()] == [float(i) for i in range(30)]


def test_recover_with_nothing_to_recover_writes_nothing(tmp_path):
    """bag recover of a recording killed before its first chunk wrote an empty bag and exit 0
    ("recovered 0 messages"); of another project's MCAP (no ROS 2 types) it stopped with an error
    but left a half-written bag behind. Now: exit 2 (bad input, as analyze and replay), one line,
    and neither dst nor the parents it would have created exist. bag info: exit 2 too."""
    import shutil
    from mcap.writer import Writer
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import FluidPressure
    w = BagWriter(tmp_path / "live")
    w.add_topic("/eha/pressure", "sensor_msgs/msg/FluidPressure")
    w.write("/eha/pressure", serialize_message(FluidPressure(fluid_pressure=1.0)), 1000)
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)  # killed before the first chunk reached the file
    (killed / ".space_reserve").unlink()
    w.close()
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        fw = Writer(f)
        fw.start(profile="", library="other")
        sid = fw.register_schema(name="Thing", encoding="jsonschema", data=b"{}")
        cid = fw.register_channel(topic="/thing", message_encoding="json", schema_id=sid)
        fw.add_message(channel_id=cid, log_time=1, publish_time=1, data=b"{}")
        fw.finish()
    for src, needle in ((killed, f"nothing to recover from {str(killed)!r}"),
                        (foreign, "message type name 'Thing' is not of the form 'pkg/msg/Type'")):
        dst = tmp_path / "new" / "recovered"
        r = _run("eha_ftc_ros.bag.recover", "recover", src, dst)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("bag: error: ") and needle in lines[0], \
            (src, r.stdout, r.stderr)
        assert not (tmp_path / "new").exists(), src
    r = _run("eha_ftc_ros.bag.recover", "info", tmp_path / "no_bag")
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        f"bag: error: no bag at {str(tmp_path / 'no_bag')!r}: path does not exist"], r.stderr


def test_analyze_full_disk_one_line_nothing_left(run, tmpfs):
    """analyze --out on a disk that fills up while it writes the figures: one line naming --out
    and the cause, exit 2, and the staging directory is gone (nothing looks valid)."""
    disk = tmpfs("96k")
    out = disk / "results"
    r = _run("eha_ftc_ros.cli.analyze", run / "bags", "--out", out)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0] and str(out) in lines[0], r.stderr
    assert list(disk.iterdir()) == []


def test_record_help_prints_parameters_and_records_nothing(tmp_path):
    """`record --help` / `-h`: the usage and the parameters of its docstring on stdout, exit 0,
    and no recording (it used to start recording into ./bags)."""
    for flag in ("--help", "-h"):
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.bag.record_node", flag], cwd=str(tmp_path),
                           env={**os.environ, "PYTHONPATH": os.pathsep.join(
                               [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])},
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        assert r.stdout.startswith("usage: record [--ros-args"), r.stdout
        for param in ("topics", "output", "log_time", "expect_topics", "expect_samples", "stop_timeout_s"):
            assert f"``{param}``" in r.stdout, param
        assert "recording" not in r.stderr and r.stderr == "", r.stderr
        assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


@pytest.mark.parametrize("param, needle", [
    ("discovery_period_s:=-1.0", "parameter 'discovery_period_s' must be a finite number > 0, got -1.0"),
    ("flush_period_s:=0.0", "parameter 'flush_period_s' must be a finite number > 0, got 0.0"),
    ("diagnostics_period_s:=.nan", "parameter 'diagnostics_period_s' must be a finite number > 0, got nan"),
    ("stop_timeout_s:=-1.0", "parameter 'stop_timeout_s' must be a finite number >= 0, got -1.0"),
    ("ready_grace_s:=.nan", "parameter 'ready_grace_s' must be a finite number >= 0, got nan"),
    ("expect_samples:=-5", "parameter 'expect_samples' must be >= 0"),
    ("discovery_period_s:=1", "parameter 'discovery_period_s': Trying to set parameter 'discovery_period_s' "
                              "to '1' of type 'INTEGER', expecting type 'DOUBLE'"),
    ("expect_topics:=['/a:b']", "parameter expect_topics: '/a:b' is not 'topic:count' (count an integer >= 0"),
    ("expect_topics:=[/a:b]", "record: ROS initialisation failed: failed to initialize rcl: Couldn't parse "
                              "parameter override rule"),
    ("flush_perod_s:=1.0", "parameter flush_perod_s (-p): no node here declares it (/recorder); "
                           "did you mean flush_period_s?")])
def test_record_bad_parameter_is_one_line_exit_2_and_no_bag(tmp_path, param, needle):
    """`record -p flush_period_s:=0.0` was a busy timer (90 % CPU) that SIGINT no longer stopped;
    a negative or NaN period, a wrong type or an rcl argument error was a traceback.  A name the
    recorder does not declare (a typo) was ignored: it recorded with the default."""
    out = tmp_path / "bag"
    proc = _record(out, next_domain(), "-p", param)
    try:
        text, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"record -p {param} was still running after 30 s")
    lines = [ln for ln in text.splitlines() if ln.strip() and "Failed to parse global arguments" not in ln]
    assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], (proc.returncode, text)
    assert not out.exists()


def test_record_parameters_are_read_only(tmp_path):
    """The recorder reads its parameters once: `ros2 param set /recorder output other` answered
    "Set parameter successful" and changed nothing."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from eha_ftc_ros.bag.record_node import Recorder
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    node = Node("recorder", context=ctx, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
    rec = Recorder(node)
    try:
        for name, value in [("output", str(tmp_path / "other")), ("flush_period_s", 2.0), ("topics", ["/x"]),
                            ("expect_samples", 10)]:
            r = node.set_parameters([Parameter(name, value=value)])[0]
            assert not r.successful and "read-only" in r.reason, (name, r.reason)
        assert rec.output == str(tmp_path / "bag") and node.get_parameter("output").value == str(tmp_path / "bag")
    finally:
        rec.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert not (tmp_path / "other").exists()


def test_recover_onto_a_full_disk_says_nothing_was_written(tmp_path, tmpfs):
    """bag recover into a file system that fills up said "closed it as a readable bag with 58784
    messages" (the writer's full-disk line) and then removed that bag, as it removes any
    half-written destination: the line claimed a bag that was not there.  Now it says that
    nothing was written and how much space the recording needs."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    src = tmp_path / "src"
    rng = random.Random(1)
    with BagWriter(src, compression="none") as w:  # ~3 MB that does not compress
        w.add_topic("/eha/joint", "sensor_msgs/msg/JointState")
        for i in range(3000):
            m = JointState(position=[rng.random() for _ in range(120)])
            w.write("/eha/joint", serialize_message(m), 1000 + i)
    dst = tmpfs("2m") / "rec"
    r = _run("eha_ftc_ros.bag.recover", "recover", src, dst)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"bag: error: cannot write the recovered bag {str(dst)!r}: No space left on device; "
                               "removed it, nothing written (the recording is "), lines
    assert "readable bag" not in lines[0]
    assert not dst.exists()
