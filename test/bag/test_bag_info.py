"""`bag info` says how long a bag is: it listed topics and counts only, so a user could not tell
a 25-s run from one cut short at 3 s without `analyze`."""
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from eha_ftc_ros.bag.reader import BagReader  # noqa: E402
from eha_ftc_ros.bag.recover import main as bag_main  # noqa: E402
from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402


def _bag(path, times_ns):
    with BagWriter(path, chunk_size=4096) as w:
        w.add_topic("/eha/a", "sensor_msgs/msg/FluidPressure")
        w.add_topic("/eha/b", "sensor_msgs/msg/JointState")
        for i, t in enumerate(times_ns):
            w.write("/eha/a" if i % 3 else "/eha/b", bytes(200), t)
    return path


def test_info_prints_the_duration_and_the_message_count(tmp_path, capsys):
    # not in time order: the range is the earliest and the latest, not the first and the last written
    times = [2_000_000_000 + 1_000_000 * ((i * 37) % 3001) for i in range(3001)]
    bag = _bag(tmp_path / "bag", times)
    assert BagReader(bag).time_range() == (2_000_000_000, 5_000_000_000)
    assert bag_main(["info", str(bag)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == (f"bag: {bag}  files: 1  messages: 3001  duration: 3.000 s "
                        "(log time 2.000 .. 5.000 s)"), lines[0]
    assert lines[1:] == ["/eha/a  sensor_msgs/msg/FluidPressure  2000",
                         "/eha/b  sensor_msgs/msg/JointState  1001"]


def test_time_range_of_a_truncated_file_is_that_of_its_complete_chunks(tmp_path):
    bag = _bag(tmp_path / "bag", [1_000_000 * i for i in range(3000)])
    f = next(bag.glob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    r = BagReader(cut, allow_truncated=True)
    first, last = r.time_range()
    n = sum(r.counts().values())
    assert first == 0 and 0 < n < 3000 and last == 1_000_000 * (n - 1)


def test_info_of_a_bag_without_messages(tmp_path, capsys):
    bag = _bag(tmp_path / "bag", [])
    assert BagReader(bag).time_range() is None
    assert bag_main(["info", str(bag)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("messages: 0  duration: - (no messages)"), out[0]
    shutil.rmtree(bag)
