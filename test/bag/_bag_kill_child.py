"""Child process for the SIGKILL test: writes a bag forever, reports what reached the file.

Usage: python _bag_kill_child.py BAG_DIR. Prints "FLUSHED n" each time a chunk has been
written to the file, n = messages 0..n-1 that are on disk then. Never closes the bag.
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import FluidPressure, JointState  # noqa: E402

from eha_ftc_ros.bag.writer import BagWriter  # noqa: E402


def message(i):
    """Message number i: even numbers JointState on /eha/joint, odd FluidPressure."""
    if i % 2 == 0:
        m = JointState(name=[f"j{i}"], position=[i * 0.5], velocity=[1.0], effort=[2.0])
        m.header.stamp.sec = i
        return "/eha/joint", m
    m = FluidPressure(fluid_pressure=1e5 + i, variance=0.25)
    m.header.stamp.sec = i
    return "/eha/pressure", m


def main():
    writer = BagWriter(sys.argv[1], chunk_size=2048)
    writer.add_topic("/eha/joint", "sensor_msgs/msg/JointState")
    writer.add_topic("/eha/pressure", "sensor_msgs/msg/FluidPressure")
    size = writer.file_size
    i = 0
    while True:
        topic, msg = message(i)
        writer.write(topic, serialize_message(msg), 1_000_000_000 + i * 1000)
        i += 1
        if writer.file_size != size:
            size = writer.file_size
            print(f"FLUSHED {i}", flush=True)
        time.sleep(0.0005)


if __name__ == "__main__":
    main()
