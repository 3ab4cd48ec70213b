"""Child process for the recorder-behind test: a node process's end of a lockstep run.

Usage: python _bag_publish_child.py TOPIC N (ROS_DOMAIN_ID from the environment). Once a
subscriber matches, publishes N JointState samples (velocity = i) with the lockstep data QoS,
prints "PUBLISHED", then waits like a node's spin() does at the end of its run
(runtime.wait_acked, END_ACK_TIMEOUT_S), prints "ACKED <seconds> <unacknowledged topics>" and exits.
"""
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from eha_ftc_ros.nodes.runtime import END_ACK_TIMEOUT_S, wait_acked  # noqa: E402


def main():
    topic, n = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("behind_test_publisher")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30_000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(JointState, topic, qos)
    t_end = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
        time.sleep(0.02)
    for i in range(n):
        pub.publish(JointState(name=["rod"], position=[0.001 * i], velocity=[float(i)]))
    print("PUBLISHED", flush=True)
    t0 = time.monotonic()
    late = wait_acked([node], END_ACK_TIMEOUT_S)
    print(f"ACKED {time.monotonic() - t0:.2f} {','.join(late) or '-'}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
