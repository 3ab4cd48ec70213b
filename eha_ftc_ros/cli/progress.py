"""Progress and stall detection of a running node graph, from /diagnostics alone.

Every node publishes its status every ``diagnostics_period_samples`` samples, stamped with the
sample time t_k; ``Monitor`` subscribes to /diagnostics (its own rclpy context on the graph's
domain) and keeps the newest sample per node.  ``Progress`` (core/progress.py) formats samples
done/total, steps/s and ETA: a live bar on a TTY, a line every ``period_s`` otherwise.
"""
from __future__ import annotations

import contextlib
import time

from ..core.progress import Progress  # noqa: F401 -- run_scenario, analyze and the tests take it from here

#: the monitor subscribes this (std_msgs/Empty) once it listens to /diagnostics: run_scenario's
#: plant waits for it (wait_for_subscribers), as for the recorder's ready topic
MONITOR_READY_TOPIC = "/eha_ftc_ros/monitor_ready"

#: diagnostic status name -> node name
STATUS_NODES = {"eha/plant": "plant", "eha/fault_injector": "fault_injector", "eha/estimator": "estimator",
                "eha/controller": "controller"}


class _Shield:
    """SIGINT / SIGTERM without an exception at a bad moment.  While rclpy spins (Monitor.spin) a
    handler must not raise: the exception came out of a callback the executor was running as
    pybind11's RuntimeError "Unable to convert call argument '0' to Python object", and
    run_scenario ended with that line and exit 1 instead of "interrupted" and 130 / 143 (3 of 8
    SIGTERMs at load 6).  Nor while runs are being stopped (run_scenario.close_all): a second Ctrl-C
    there ended the cleanup before the second run was stopped.  ``interrupt(signum)`` (from the
    handler) raises KeyboardInterrupt at once, or, inside ``hold()``, as soon as the outermost
    hold ends.  (Python runs signal handlers in the main thread whichever thread the signal hit,
    so this holds with the DDS threads around, where a signal mask of the main thread did not.)"""

    def __init__(self):
        self.depth = 0
        self.pending = None

    def interrupt(self, signum: int) -> None:
        if self.depth:
            self.pending = signum
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def hold(self):
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if not self.depth and self.pending is not None:
            self.pending = None
            raise KeyboardInterrupt

    def spin_once(self, executor, timeout_sec: float) -> None:
        with self.hold():
            executor.spin_once(timeout_sec=timeout_sec)


SHIELD = _Shield()


class Monitor:
    """Newest sample reported on /diagnostics per node, on ROS domain ``domain_id``."""

    def __init__(self, domain_id: int, sample_period_s: float, namespace_filter=None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.node import Node

        from ..nodes.runtime import make_executor
        from ..nodes.wire import DIAG_QOS
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        # no /rosout: it logs nothing, and rcl's rosout keeps one publisher per node name and process
        # (two runs side by side, two monitors of this name: a WARN at start, and the first one's end
        # would unregister the second one's publisher)
        self.node = Node("run_scenario_monitor", context=self.ctx, enable_rosout=False)
        self.ex = make_executor(self.ctx)
        self.ex.add_node(self.node)
        self.T_ns = int(round(sample_period_s * 1e9))
        self.last = {}            # node -> newest sample
        self.t_change = time.monotonic()
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, DIAG_QOS)
        from std_msgs.msg import Empty
        self.node.create_subscription(Empty, MONITOR_READY_TOPIC, lambda _m: None, 1)

    def _on(self, msg):
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec + self.T_ns // 2) // self.T_ns
        for st in msg.status:
            n = STATUS_NODES.get(st.name)
            if n is not None and k > self.last.get(n, -1):
                self.last[n] = k
                self.t_change = time.monotonic()

    def spin(self, seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while True:
            left = t_end - time.monotonic()
            if left <= 0:
                return
            SHIELD.spin_once(self.ex, min(left, 0.05))

    def sample(self) -> int:
        """The loop's progress: the plant's newest sample (else the newest of any node), -1 before any."""
        return self.last.get("plant", max(self.last.values(), default=-1))

    def stalled_for(self) -> float:
        return time.monotonic() - self.t_change

    def laggard(self) -> str:
        """The node(s) whose newest reported sample is the oldest (where the loop stopped)."""
        if not self.last:
            return "no node reported a sample"
        lo = min(self.last.values())
        return ", ".join(f"{n} (sample {k})" for n, k in sorted(self.last.items()) if k == lo)

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
