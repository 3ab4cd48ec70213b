"""Progress and stall detection of a running node graph, from /diagnostics alone.

Every node publishes its status every ``diagnostics_period_samples`` samples, stamped with the
sample time t_k; ``Monitor`` subscribes to /diagnostics (its own rclpy context on the graph's
domain) and keeps the newest sample per node.  ``Progress`` formats samples done/total, steps/s
and ETA: a live bar on a TTY, a line every ``period_s`` otherwise.
"""
from __future__ import annotations

import sys
import time

#: the monitor subscribes this (std_msgs/Empty) once it listens to /diagnostics: run_scenario's
#: plant waits for it (wait_for_subscribers), as for the recorder's ready topic
MONITOR_READY_TOPIC = "/eha_ftc_ros/monitor_ready"

#: diagnostic status name -> node name
STATUS_NODES = {"eha/plant": "plant", "eha/fault_injector": "fault_injector", "eha/estimator": "estimator",
                "eha/controller": "controller"}


class Progress:
    """Prints progress of one run (``label``, ``total`` samples) to ``stream``."""

    def __init__(self, label: str, total: int, stream=None, period_s: float = 5.0, clock=time.monotonic,
                 unit: str = "samples", rate_unit: str = "steps/s"):
        self.label, self.total, self.stream = label, int(total), stream or sys.stdout
        self.unit, self.rate_unit = unit, rate_unit
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period_s, self.clock = period_s, clock
        self.t0 = self.t_first = None
        self.k_first = 0
        self.t_print = -1e9
        self.done = 0

    def line(self, k: int, now: float) -> str:
        """'label  k/total  pct  steps/s  ETA' for sample k at time now (rates from the first update)."""
        rate = (k - self.k_first) / (now - self.t_first) if self.t_first is not None and now > self.t_first else 0.0
        eta = (self.total - k) / rate if rate > 0 else float("nan")
        pct = 100.0 * k / self.total if self.total else 100.0
        eta_s = f"ETA {eta:5.1f} s" if eta == eta else "ETA   ?"
        return f"{self.label}: {k:>7}/{self.total} {self.unit} {pct:5.1f} % {rate:6.0f} {self.rate_unit} {eta_s}"

    def _write(self, text: str) -> None:
        """Write and flush; a closed reader (``... | head``) ends the progress output, not the job."""
        if self.stream is None:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (BrokenPipeError, ValueError):  # ValueError: the stream was closed
            self.stream = None

    def update(self, k: int) -> None:
        now = self.clock()
        if self.t_first is None:
            self.t_first, self.k_first = now, k
        self.done = k
        if self.tty:
            bar_w = 24
            fill = int(bar_w * k / self.total) if self.total else bar_w
            self._write("\r[" + "#" * fill + "." * (bar_w - fill) + "] " + self.line(k, now))
        elif now - self.t_print >= self.period_s:
            self.t_print = now
            self._write(self.line(k, now) + "\n")

    def close(self) -> None:
        if self.tty:
            self._write("\n")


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
        self.node = Node("run_scenario_monitor", context=self.ctx)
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
            self.ex.spin_once(timeout_sec=min(left, 0.05))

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
