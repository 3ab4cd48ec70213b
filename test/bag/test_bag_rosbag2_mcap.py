"""BagWriter / BagReader / recover: format, round trips through three readers, crash recovery."""
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_bag_"))

import yaml  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import FluidPressure, JointState  # noqa: E402

from eha_ftc_ros.bag import qos, schema as bag_schema  # noqa: E402
from eha_ftc_ros.bag.errors import BagError  # noqa: E402
from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.bag.recover import recover  # noqa: E402
from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402

SHARE = Path(sys.prefix) / "share"
TYPES = {
    "/eha/joint_states": "sensor_msgs/msg/JointState",
    "/eha/pressure": "sensor_msgs/msg/FluidPressure",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}


def make_messages(n=40):
    """(topic, log_time_ns, publish_time_ns, msg) with interleaved, partly out-of-order times."""
    out = []
    for i in range(n):
        t = 1_700_000_000_000_000_000 + i * 10_000_000
        js = JointState(name=["rod", f"j{i}"], position=[0.01 * i, -1.5],
                        velocity=[0.1, 0.2 * i], effort=[1e3, -2e3 + i])
        js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id = i, 17 * i, "base"
        fp = FluidPressure(fluid_pressure=1e5 + 250.0 * i, variance=0.5)
        fp.header.stamp.sec, fp.header.frame_id = i, "chamber_a"
        da = DiagnosticArray()
        da.header.stamp.sec = i
        da.status = [DiagnosticStatus(level=DiagnosticStatus.WARN if i % 3 else DiagnosticStatus.OK,
                                      name=f"eha/sensor{i % 4}", message="ok" * (i % 3),
                                      hardware_id="hw1",
                                      values=[KeyValue(key="residual", value=str(i * 0.5)),
                                              KeyValue(key="fault", value=str(i % 2 == 0))])]
        ck = Clock()
        ck.clock.sec, ck.clock.nanosec = i, 500
        out.append(("/eha/joint_states", t + 3, t, js))
        out.append(("/eha/pressure", t + 1, t, fp))  # earlier log time than the line above
        out.append(("/clock", t, t, ck))
        if i % 4 == 0:
            out.append(("/diagnostics", t + 5, t + 4, da))
    return out


def write_bag(path, msgs, **kw):
    with BagWriter(path, **kw) as w:
        for topic, type_name in TYPES.items():
            w.add_topic(topic, type_name)
        for topic, log, pub, msg in msgs:
            w.write(topic, serialize_message(msg), log, pub)
    return w


def _plain(value):
    if isinstance(value, bytes) and len(value) == 1:  # rclpy 'byte' fields
        return value[0]
    if isinstance(value, (str, int, float, bool)):
        return value
    return [_plain(v) for v in value]  # array.array, numpy arrays, lists


def fields_equal(ros_msg, other):
    """Compare a ROS message with a decoded object of another library, field by field."""
    for name in ros_msg.get_fields_and_field_types():
        a, b = getattr(ros_msg, name), getattr(other, name)
        if hasattr(a, "get_fields_and_field_types"):
            fields_equal(a, b)
        elif isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
            assert len(a) == len(b)
            for x, y in zip(a, b):
                fields_equal(x, y)
        else:
            assert _plain(a) == _plain(b), (name, a, b)


@pytest.fixture
def tmp(tmp_path):
    return tmp_path


@pytest.fixture
def bag(tmp):
    msgs = make_messages()
    writer = write_bag(tmp / "run1", msgs, chunk_size=4096)
    return tmp / "run1", msgs, writer


def expected_order(msgs):
    return sorted(msgs, key=lambda m: m[1])


# ------------------------------------------------------------------------------------ layout
def test_layout_and_overwrite_refused(bag):
    path, msgs, writer = bag
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    assert writer.counts["/eha/joint_states"] == 40 and writer.counts["/diagnostics"] == 10
    assert writer.bytes_written == sum(len(serialize_message(m[3])) for m in msgs)
    with pytest.raises(BagError, match="refusing to overwrite"):
        BagWriter(path)


def test_writer_errors(tmp):
    with BagWriter(tmp / "b") as w:
        with pytest.raises(BagError, match="add_topic"):
            w.write("/eha/x", b"\x00\x01\x00\x00", 1)
        with pytest.raises(BagError, match="no message definition"):
            w.add_topic("/eha/x", "no_such_pkg/msg/Thing")
        with pytest.raises(BagError, match="pkg/msg/Type"):
            w.add_topic("/eha/x", "JointState")
    with pytest.raises(BagError, match="closed"):
        w.write("/eha/x", b"", 1)


# -------------------------------------------------------------------------- mcap + mcap_ros2
def test_mcap_structure_and_mcap_ros2_decoding(bag):
    path, msgs, _ = bag
    with open(path / "run1_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2" and header.library.startswith("eha_ftc_ros")
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(msgs)
        assert len(summary.chunk_indexes) > 3
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        assert sorted(s.name for s in summary.schemas.values()) == sorted(TYPES.values())
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert TYPES[ch.topic] == summary.schemas[ch.schema_id].name
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["history"] == "keep_last"
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert yaml.safe_load(meta[0].metadata["serialized_metadata"])["message_count"] == len(msgs)
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    from mcap.records import DataEnd, Footer, MessageIndex, Statistics, SummaryOffset
    from mcap.stream_reader import StreamReader
    with open(path / "run1_0.mcap", "rb") as f:
        kinds = {type(r) for r in StreamReader(f, emit_chunks=True).records}
    assert {MessageIndex, Statistics, SummaryOffset, DataEnd, Footer} <= kinds
    want = expected_order(msgs)
    assert len(decoded) == len(want)
    for (schema, channel, message, obj), (topic, log, pub, msg) in zip(decoded, want):
        assert channel.topic == topic and message.log_time == log and message.publish_time == pub
        fields_equal(msg, obj)


# ---------------------------------------------------------------------------------- rosbags
def test_rosbags_anyreader(bag):
    from rosbags.highlevel import AnyReader
    path, msgs, _ = bag
    with AnyReader([path]) as reader:  # typestore built from the bag's own definitions
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == BagReader(path).counts()
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    want = expected_order(msgs)
    assert [(t, log) for t, log, _ in got] == [(m[0], m[1]) for m in want]
    for (_, _, obj), (_, _, _, msg) in zip(got, want):
        fields_equal(msg, obj)


# -------------------------------------------------------------------------------- BagReader
def test_bag_reader_roundtrip(bag):
    path, msgs, _ = bag
    for p in (path, path / "run1_0.mcap"):
        r = BagReader(p)
        assert r.topics() == TYPES
        assert r.counts() == {"/eha/joint_states": 40, "/eha/pressure": 40, "/clock": 40,
                              "/diagnostics": 10}
        want = expected_order(msgs)
        got = list(r.decoded())
        assert [(t, log) for t, log, _ in got] == [(m[0], m[1]) for m in want]
        assert all(a[2] == b[3] for a, b in zip(got, want))
        raw = list(r.messages_with_publish_time("/diagnostics"))
        assert [x[3] for x in raw] == [m[2] for m in want if m[0] == "/diagnostics"]
    sub = list(r.messages(["/eha/pressure"], start_ns=want[10][1], end_ns=want[30][1]))
    assert [x[2] for x in sub] == [m[1] for m in want[10:30] if m[0] == "/eha/pressure"]
    assert r.qos_profiles("/clock")[0]["durability"] == "volatile"


# ------------------------------------------------------------------------------ schema text
def _msg_text(type_name):
    pkg, _, name = type_name.split("/")
    return (SHARE / pkg / "msg" / f"{name}.msg").read_text()


@pytest.mark.parametrize("type_name, deps", [
    ("sensor_msgs/msg/JointState", ["std_msgs/Header", "builtin_interfaces/Time"]),
    ("sensor_msgs/msg/FluidPressure", ["std_msgs/Header", "builtin_interfaces/Time"]),
    ("rosgraph_msgs/msg/Clock", ["builtin_interfaces/Time"]),
    # rosbag2 (std::set) order: a message's dependencies sorted, each expanded depth first
    ("diagnostic_msgs/msg/DiagnosticArray", ["diagnostic_msgs/DiagnosticStatus",
                                             "diagnostic_msgs/KeyValue", "std_msgs/Header",
                                             "builtin_interfaces/Time"]),
])
def test_schema_text_format(bag, type_name, deps):
    path, _, _ = bag
    encoding, text = BagReader(path).schema(type_name)
    assert encoding == "ros2msg"
    assert (encoding, text) == bag_schema.message_definition(type_name)
    sep = "\n" + "=" * 80 + "\n"
    parts = text.split(sep)
    assert parts[0] == _msg_text(type_name)  # root definition first, verbatim, no header line
    names = []
    for part in parts[1:]:
        header, body = part.split("\n", 1)
        assert re.fullmatch(r"MSG: [a-z_]+/[A-Za-z0-9]+", header), header  # pkg/Type, no /msg/
        name = header[len("MSG: "):]
        pkg, typ = name.split("/")
        assert body == _msg_text(f"{pkg}/msg/{typ}")
        names.append(name)
    assert names == deps and len(set(names)) == len(names)
    # the exact rosbag2 shape: "<root>\n====\nMSG: a\n<a>\n====\nMSG: b\n<b>"
    assert text == _msg_text(type_name) + "".join(
        f"{sep}MSG: {n}\n" + _msg_text(n.replace("/", "/msg/")) for n in deps)
    # mcap_ros2's parser accepts it and knows every type
    from mcap_ros2._dynamic import generate_dynamic
    decoders = generate_dynamic(type_name, text)
    assert type_name in decoders or type_name.replace("/msg/", "/") in decoders


def test_parse_msg_dependencies_edge_cases():
    text = """# comment with std_msgs/Bad type
Header header          # ROS 1 style: std_msgs/Header
geometry_msgs/Point[] points
Local[3] fixed
other_pkg/Thing[<=5] bounded
string<=10 short_name
string[<=4] names
wstring wide
int32 CONSTANT=7
string GREETING="a # not a comment?"
float64[] data
uint8 byte_value 3
Local again
"""
    assert bag_schema.parse_msg_dependencies(text, "my_pkg") == [
        "geometry_msgs/Point", "my_pkg/Local", "other_pkg/Thing", "std_msgs/Header"]


# -------------------------------------------------------------------------------- metadata
def test_metadata_yaml_jazzy(bag):
    path, msgs, _ = bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time",
                          "message_count", "topics_with_message_count", "compression_format",
                          "compression_mode", "relative_file_paths", "files", "custom_data",
                          "ros_distro"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    logs = [m[1] for m in msgs]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(logs)
    assert info["duration"]["nanoseconds"] == max(logs) - min(logs)
    assert info["message_count"] == len(msgs)
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["files"] == [{"path": "run1_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": min(logs)},
                              "duration": {"nanoseconds": max(logs) - min(logs)},
                              "message_count": len(msgs)}]
    counts = {}
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert set(tm) == {"name", "type", "serialization_format", "offered_qos_profiles",
                           "type_description_hash"}
        assert tm["type"] == TYPES[tm["name"]] and tm["serialization_format"] == "cdr"
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", tm["type_description_hash"])
        qos = tm["offered_qos_profiles"][0]
        assert list(qos) == ["history", "depth", "reliability", "durability", "deadline",
                             "lifespan", "liveliness", "liveliness_lease_duration",
                             "avoid_ros_namespace_conventions"]
        assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
        assert tm["offered_qos_profiles"] == BagReader(path).qos_profiles(tm["name"])
        counts[tm["name"]] = entry["message_count"]
    assert counts == BagReader(path).counts()
    # the JointState hash is the one ROS 2 computes (rclpy endpoint info gives the same)
    assert bag_schema.type_description_hash("sensor_msgs/msg/JointState") == \
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"


def test_qos_yaml_from_rclpy_profile():
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    q = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=5,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL,
                   deadline=Duration(seconds=1, nanoseconds=5),
                   liveliness=LivelinessPolicy.MANUAL_BY_TOPIC)
    text = qos.qos_profiles_to_yaml([q])
    assert text.startswith("- history: keep_all\n  depth: 5\n")
    assert yaml.safe_load(text) == [{
        "history": "keep_all", "depth": 5, "reliability": "best_effort",
        "durability": "transient_local",
        "deadline": {"sec": 1, "nsec": 5},
        "lifespan": {"sec": 0, "nsec": 0},  # rclpy default: unspecified
        "liveliness": "manual_by_topic",
        "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False}]


# ------------------------------------------------------------------------------- bad input
def test_bad_input(tmp, bag):
    path, _, _ = bag
    with pytest.raises(BagError, match="does not exist"):
        BagReader(tmp / "nope")
    garbage = tmp / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(garbage)
    empty = tmp / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(BagError, match="empty"):
        BagReader(empty)
    (tmp / "emptydir").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        BagReader(tmp / "emptydir")
    r = BagReader(path)
    with pytest.raises(BagError, match=r"/eha/missing.*not in the bag"):
        r.messages("/eha/missing")
    with pytest.raises(BagError, match="not in the bag"):
        r.decoded(["/eha/pressure", "/eha/missing"])
    assert isinstance(BagError("x"), ValueError)


def test_corrupt_chunk_is_reported(tmp, bag):
    path, _, _ = bag
    data = bytearray((path / "run1_0.mcap").read_bytes())
    with open(path / "run1_0.mcap", "rb") as f:
        ci = make_reader(f).get_summary().chunk_indexes[1]
    mid = ci.chunk_start_offset + ci.chunk_length // 2
    data[mid:mid + 16] = bytes(16)
    bad = tmp / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match="corrupt"):
        list(BagReader(bad).messages())


def test_unknown_type(tmp):
    with BagWriter(tmp / "u") as w:
        w.add_topic("/eha/custom", "fake_pkg/msg/Thing", schema_text="int32 x\n")
        w.write("/eha/custom", b"\x00\x01\x00\x00\x07\x00\x00\x00", 5)
    r = BagReader(tmp / "u")
    assert r.topics() == {"/eha/custom": "fake_pkg/msg/Thing"}
    assert [m[3] for m in r.messages()] == [b"\x00\x01\x00\x00\x07\x00\x00\x00"]
    with pytest.raises(BagError, match="unknown message type 'fake_pkg/msg/Thing'"):
        r.decoded()


# --------------------------------------------------------------------- truncation / recover
def _messages_per_chunk(mcap_path):
    from mcap.stream_reader import breakup_chunk
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader
    out = []
    with open(mcap_path, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                out.append(sum(isinstance(r, Message) for r in breakup_chunk(rec)))
    return out


def test_truncated_file_and_recover(tmp):
    msgs = make_messages(30)
    # no out-of-order times here so that "a prefix of the chunks" is "a prefix in time"
    msgs = [(t, i, i, m) for i, (t, _, _, m) in enumerate(msgs, start=1)]
    write_bag(tmp / "full", msgs, chunk_size=1500)
    full = tmp / "full" / "full_0.mcap"
    with open(full, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    per_chunk = _messages_per_chunk(full)
    assert len(chunks) == len(per_chunk) > 5
    data = full.read_bytes()
    k = 4  # cut in the middle of chunk k
    cut = chunks[k].chunk_start_offset + chunks[k].chunk_length // 2
    crashed = tmp / "crashed"
    crashed.mkdir()
    (crashed / "crashed_0.mcap").write_bytes(data[:cut])
    with pytest.raises(BagError, match=r"truncated.*recover"):
        BagReader(crashed)
    partial = BagReader(crashed, allow_truncated=True)
    assert not partial.complete
    n_complete = sum(per_chunk[:k])
    assert sum(partial.counts().values()) == n_complete
    report = recover(crashed, tmp / "recovered")
    assert report["messages"] == n_complete and report["complete_chunks"] == k
    r = BagReader(tmp / "recovered")
    assert r.complete and (tmp / "recovered" / "metadata.yaml").is_file()
    got = list(r.decoded())
    assert [(t, log) for t, log, _ in got] == [(m[0], m[1]) for m in msgs[:n_complete]]
    assert all(a[2] == b[3] for a, b in zip(got, msgs))
    assert r.qos_profiles("/eha/pressure") == BagReader(tmp / "full").qos_profiles("/eha/pressure")
    assert r.schema("sensor_msgs/msg/JointState") == BagReader(full).schema(
        "sensor_msgs/msg/JointState")
    # cut right after the data section: every chunk is complete
    end = summary.chunk_indexes[-1]
    whole = tmp / "nosummary.mcap"
    whole.write_bytes(data[:end.chunk_start_offset + end.chunk_length])
    assert recover(whole, tmp / "recovered2")["messages"] == len(msgs)
    # recovering a healthy bag is a plain copy
    assert recover(tmp / "full", tmp / "copy")["counts"] == BagReader(tmp / "full").counts()
    with pytest.raises(BagError, match="refusing to overwrite"):
        recover(crashed, tmp / "copy")


def test_recover_skips_a_damaged_chunk_and_keeps_the_rest(tmp, capsys):
    """A chunk with flipped bytes (its record length intact) stopped bag recover there: every
    intact chunk after it was lost too.  Now it is skipped, named on stderr and in the report,
    and the chunks after it are recovered."""
    from eha_ftc_ros.bag.recover import main as bag_main
    msgs = make_messages(30)
    msgs = [(t, i, i, m) for i, (t, _, _, m) in enumerate(msgs, start=1)]
    write_bag(tmp / "full", msgs, chunk_size=1500)
    full = tmp / "full" / "full_0.mcap"
    with open(full, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    per_chunk = _messages_per_chunk(full)
    k = 3
    data = bytearray(full.read_bytes())
    mid = chunks[k].chunk_start_offset + chunks[k].chunk_length // 2
    for i in range(mid, mid + 16):
        data[i] ^= 0xFF
    damaged = tmp / "damaged"
    damaged.mkdir()
    (damaged / "damaged_0.mcap").write_bytes(bytes(data))
    report = recover(damaged, tmp / "rec")
    assert report["messages"] == sum(per_chunk) - per_chunk[k]
    assert report["complete_chunks"] == len(per_chunk) - 1 and len(report["damaged_chunks"]) == 1
    kept = [m for j, n in enumerate(per_chunk) if j != k
            for m in msgs[sum(per_chunk[:j]):sum(per_chunk[:j + 1])]]
    got = list(BagReader(tmp / "rec").decoded())
    assert [(t, log) for t, log, _ in got] == [(m[0], m[1]) for m in kept]
    capsys.readouterr()
    assert bag_main(["recover", str(damaged), str(tmp / "rec2")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bag: warning: skipped a damaged chunk, its messages are lost:"), err


def test_sigkill_writer_then_recover(tmp):
    sys.path.insert(0, str(Path(__file__).parent))
    from _bag_kill_child import message
    out = tmp / "killed"
    proc = subprocess.Popen([sys.executable, str(Path(__file__).parent / "_bag_kill_child.py"),
                             str(out)], stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    flushed = []
    deadline = time.monotonic() + 30
    try:
        while len(flushed) < 6 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("FLUSHED"):
                flushed.append(int(line.split()[1]))
        time.sleep(0.05)  # let it write some more into the in-memory chunk
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert len(flushed) >= 6, "child did not write chunks"
    assert not (out / "metadata.yaml").exists()
    with pytest.raises(BagError, match=r"truncated.*recover"):
        BagReader(out)
    report = recover(out, tmp / "killed_recovered")
    n = report["messages"]
    assert n >= flushed[-1]  # everything that had reached the file is back
    r = BagReader(tmp / "killed_recovered")
    got = list(r.decoded())
    assert len(got) == n
    for i, (topic, log, msg) in enumerate(got):  # exactly messages 0..n-1, in order
        want_topic, want = message(i)
        assert (topic, log) == (want_topic, 1_000_000_000 + i * 1000)
        assert msg == want
    meta = yaml.safe_load((tmp / "killed_recovered" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == n
    shutil.rmtree(out)
