"""BagWriter's fast append (one struct.pack per message into mcap's open chunk) writes exactly
the bytes mcap's own Writer.add_message writes: same file, byte for byte, over several chunks,
channels, out-of-order log times, sequences and message sizes."""
import random
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402


def _write(path, fast, compression, background=True):
    rng = random.Random(7)
    w = BagWriter(path, fast=fast, chunk_size=16 * 1024, compression=compression, background=background)
    assert (w._append is not None) == fast
    assert (fast and w._append.worker is not None) == (fast and background)
    topics = {"/eha/a": "sensor_msgs/msg/FluidPressure", "/eha/b": "sensor_msgs/msg/JointState",
              "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    for t, ty in topics.items():
        w.add_topic(t, ty)
    names = list(topics)
    for i in range(5000):
        t = names[rng.randrange(3)]
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
        log = 10_000 + i * 1000 + rng.randrange(-3000, 3000)  # not monotonic
        w.write(t, data, log, log - rng.randrange(100), sequence=rng.randrange(2 ** 33))
        if i % 1777 == 0:
            w.flush_chunk()
        if i == 2500:  # a record outside the chunks, mid-run: stays in order with the background chunks
            w.add_attachment("mid.yaml", "a: 1\n", log_time_ns=log)
    w.close()
    return w.mcap_path


def test_fast_append_writes_the_same_bytes(tmp_path):
    for compression in ("zstd", "lz4", "none"):
        fast = _write(tmp_path / f"fast_{compression}" / "bag", True, compression)        # chunks on a thread
        inline = _write(tmp_path / f"inline_{compression}" / "bag", True, compression, background=False)
        slow = _write(tmp_path / f"slow_{compression}" / "bag", False, compression)
        assert fast.read_bytes() == slow.read_bytes() == inline.read_bytes()
        reader = BagReader(fast.parent)
        assert sum(reader.counts().values()) == 5000
        assert reader.metadata["message_count"] == 5000
        ordered = list(reader.messages())
        times = [m.log_time_ns for m in ordered]
        assert times == sorted(times)
        unordered = list(reader.messages(ordered=False))  # file order: the same messages
        assert [m.log_time_ns for m in unordered] != times
        assert sorted(unordered) == sorted(ordered)
