"""The graph's contract without rclpy: topic names, types and roles (topics.py) and the CDR codec
of the hot messages (cdr.py)."""
