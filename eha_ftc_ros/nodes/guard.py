"""Bad inputs and diagnostics of the EHA nodes: BadInput, the Guard that wraps every
subscription callback (a bad message is counted, logged, reported, and changes nothing), and
DiagnosticStatus helpers."""
from __future__ import annotations

import math
import os
import struct

import numpy as np


def kv(key, value):
    from diagnostic_msgs.msg import KeyValue
    return KeyValue(key=key, value=str(value))


def in_namespace(namespace: str, name: str) -> str:
    """``name`` of a /diagnostics status (or hardware_id) for a node in ``namespace``: unchanged in
    the root namespace ('eha/plant'), else prefixed with it ('left_aileron/eha/plant').
    /diagnostics is one absolute topic for every actuator, so without the prefix the two
    actuators' statuses had the same names (a fault on the left one read 'eha/fault_injector:
    fault active on rod_pressure' for both, and a monitor keyed by name mixed them up)."""
    ns = namespace.strip("/")
    return f"{ns}/{name}" if ns else name


def status(name, level, message, values, hardware_id="eha", namespace="/"):
    """A DiagnosticStatus; ``namespace``: the publishing node's, which prefixes name and hardware_id."""
    from diagnostic_msgs.msg import DiagnosticStatus
    return DiagnosticStatus(level=level, name=in_namespace(namespace, name), message=message,
                            hardware_id=in_namespace(namespace, hardware_id) if hardware_id else hardware_id,
                            values=[kv(k, v) for k, v in values.items()])


# ---------------------------------------------------------------------- bad inputs
class BadInput(ValueError):
    """A received message that cannot be used (non-finite, wrong length, wrong names, bad stamp)."""


def joint_values(msg, names, field: str) -> list:
    """``msg.<field>`` of a JointState whose ``name`` is exactly ``names``; all finite."""
    if list(msg.name) != list(names):
        raise BadInput(f"joint names {list(msg.name)} (expected {list(names)})")
    vals = getattr(msg, field)
    if len(vals) != len(names):
        raise BadInput(f"{field} has {len(vals)} values (expected {len(names)})")
    vals = list(vals)
    for v in vals:
        if not math.isfinite(v):
            raise BadInput(f"non-finite {field} {vals}")
    return vals


class Guard:
    """Counts and reports rejected inputs of a node: throttled log, immediate (throttled) diagnostics.

    ``wrap(topic, cb)`` returns a subscription callback that never raises: BadInput (and any
    other exception of ``cb``) is reported and the message dropped; the node's state is unchanged.
    """

    LOG_PERIOD_S = 1.0
    HOLD_S = 2.0

    def __init__(self, node, on_report=None):
        self.node = node
        self.count = 0
        self.since_report = 0
        self.last = ""
        self.on_report = on_report
        self._t_log = -math.inf
        self._t_diag = self._t_bad = -math.inf

    def wrap(self, topic, cb):
        if os.environ.get("EHA_TRACE"):  # profiling aid: (stamp ns, entry ns, exit ns) per callback -> DIR/*.npy
            import atexit
            import time
            TR = []
            nn = self.node.get_name()
            atexit.register(lambda: np.save(os.environ["EHA_TRACE"] + f"/{nn}_{topic.replace('/', '_')}.npy", np.array(TR, dtype=np.int64)))
            def traced(msg):
                t0 = time.perf_counter_ns()
                try:
                    cb(msg)
                except Exception as exc:
                    self.bad(topic, str(exc))
                if isinstance(msg, bytes):
                    sec, nsec = struct.unpack_from("<iI", msg, 4)
                else:
                    sec, nsec = msg.header.stamp.sec, msg.header.stamp.nanosec
                TR.append((sec * 1_000_000_000 + nsec, t0, time.perf_counter_ns()))
            return traced
        def guarded(msg):
            try:
                cb(msg)
            except BadInput as exc:
                self.bad(topic, str(exc))
            except Exception as exc:  # noqa: BLE001 - a callback must never take the node down
                self.bad(topic, f"{type(exc).__name__}: {exc}")
        return guarded

    def bad(self, topic, why):
        import time
        self.count += 1
        self.since_report += 1
        self.last = f"{topic}: {why}"
        now = self._t_bad = time.monotonic()
        if now - self._t_log >= self.LOG_PERIOD_S:
            self._t_log = now
            self.node.get_logger().warning(f"rejected input ({self.count} so far) on {self.last}; "
                                           "keeping the last valid state")
        if self.on_report is not None and now - self._t_diag >= self.LOG_PERIOD_S:
            self._t_diag = now
            self.on_report()

    #: set by the runtime while the graph has another node of this node's name (runtime.name_clash)
    name_clash = ""

    def status(self, level, message, values):
        """Fold rejected inputs into a diagnostic status: level >= WARN while the last one is < HOLD_S
        old; ERROR while another node has this node's name."""
        import time
        if self.name_clash:
            from diagnostic_msgs.msg import DiagnosticStatus
            level, message = max(level, DiagnosticStatus.ERROR), self.name_clash + "; " + message
        values["rejected_inputs"] = self.count
        if self.since_report or time.monotonic() - self._t_bad < self.HOLD_S:
            from diagnostic_msgs.msg import DiagnosticStatus
            values["last_rejected_input"] = self.last
            message = f"rejected {self.count} bad input(s) so far, last {self.last}; " + message
            level = max(level, DiagnosticStatus.WARN)
            self.since_report = 0
        return level, message, values


