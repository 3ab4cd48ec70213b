"""A subscriber that stops taking messages after the first one (its callback never returns), with a
RELIABLE KEEP_ALL reader: once the reader's history is full (5000 samples, Fast DDS's default
resource limit) it acknowledges nothing more.  Prints READY once subscribed, FIRST at the first
message.  Usage: python _bag_stuck_subscriber.py TOPIC"""
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState


def main():
    rclpy.init()
    node = rclpy.create_node("stuck_subscriber")

    def on_message(_msg):
        print("FIRST", flush=True)
        while True:
            time.sleep(1.0)
    node.create_subscription(JointState, sys.argv[1], on_message,
                             QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                                        reliability=ReliabilityPolicy.RELIABLE))
    print("READY", flush=True)
    rclpy.spin(node)


if __name__ == "__main__":
    main()
