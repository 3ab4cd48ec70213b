"""Shared plumbing of the four EHA nodes: parameters, QoS, stamps, the spin loop.

Stamps carry the sample index: header.stamp = t_k = k T exactly (integer nanoseconds), and
every node recomputes t_k = k * T from k, so the graph uses the very floats of the offline loop.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.simulate import Scenario, Setup, initial_state, load_setup, package_config_dir  # noqa: F401

FRAME_ID = "eha"
MODES = ("lockstep", "realtime")
DEPTH = 1000

#: every EHA topic: reliable, keep last 1000 (a reader may lag 1 s of samples), transient local (a late-matched subscriber of the
#: pipeline still receives the sample it waits for, so start order does not matter)
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAG_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)

T = ParameterType


def default_scenario() -> str:
    return str(package_config_dir() / "scenarios" / "paper.yaml")


def declare(node, name, value, description, *, ptype=None, int_range=None, float_range=None,
            read_only=False, dynamic=False):
    """declare_parameter with a ParameterDescriptor (description, type, range)."""
    d = ParameterDescriptor(description=description, read_only=read_only, dynamic_typing=dynamic)
    if ptype is not None:
        d.type = ptype
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                     to_value=float(float_range[1]), step=0.0)]
    return node.declare_parameter(name, value, d).value


def declare_common(node) -> dict:
    """scenario, config_dir, mode, log_path, exit_at_end; returns their values."""
    p = {
        "scenario": declare(node, "scenario", default_scenario(), "scenario YAML (reference, faults, duration)",
                            ptype=T.PARAMETER_STRING, read_only=True),
        "config_dir": declare(node, "config_dir", str(package_config_dir()),
                              "directory of eha_params/estimator/controller/uio_gains.yaml",
                              ptype=T.PARAMETER_STRING, read_only=True),
        "mode": declare(node, "mode", "lockstep", "lockstep (plant waits for each command) or realtime",
                        ptype=T.PARAMETER_STRING, read_only=True),
        "log_path": declare(node, "log_path", "", "lockstep: write this node's samples to this .npz at the end",
                            ptype=T.PARAMETER_STRING, read_only=True),
        "exit_at_end": declare(node, "exit_at_end", True, "lockstep: stop the node after the last sample",
                               ptype=T.PARAMETER_BOOL, read_only=True),
        "diagnostics_period_samples": declare(node, "diagnostics_period_samples", 100,
                                              "publish /diagnostics every this many samples",
                                              ptype=T.PARAMETER_INTEGER, int_range=(1, 1000000)),
    }
    if p["mode"] not in MODES:
        raise ValueError(f"parameter mode must be one of {MODES}, got {p['mode']!r}")
    if p["mode"] == "lockstep" and node.get_name() != "plant":
        node.set_parameters([Parameter("use_sim_time", value=True)])
    return p


def load(p: dict) -> Setup:
    return load_setup(Scenario.from_yaml(p["scenario"]), p["config_dir"] or None)


def n_samples(setup: Setup) -> int:
    return int(round(setup.scenario.duration_s / setup.plant_cfg.sample_period_s)) + 1


class Stamper:
    """k <-> header.stamp with t_k = k T in integer nanoseconds."""

    def __init__(self, period_s: float):
        self.T = float(period_s)
        self.T_ns = int(round(self.T * 1e9))
        self.half = self.T_ns // 2

    def set(self, header, k: int) -> None:
        ns = k * self.T_ns
        st = header.stamp
        st.sec = ns // 1_000_000_000
        st.nanosec = ns % 1_000_000_000

    def set_time(self, time_msg, k: int) -> None:
        ns = k * self.T_ns
        time_msg.sec = ns // 1_000_000_000
        time_msg.nanosec = ns % 1_000_000_000

    def k_of(self, stamp) -> int:
        return (stamp.sec * 1_000_000_000 + stamp.nanosec + self.half) // self.T_ns


def save_npz(path: str, **arrays) -> None:
    if not path:
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tmp = str(path) + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def make_executor(context=None):
    """EventsExecutor (fast) if available, else SingleThreadedExecutor; spin with spin_once loops."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except Exception:  # noqa: BLE001
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def kv(key, value):
    from diagnostic_msgs.msg import KeyValue
    return KeyValue(key=key, value=str(value))


def status(name, level, message, values, hardware_id="eha"):
    from diagnostic_msgs.msg import DiagnosticStatus
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[kv(k, v) for k, v in values.items()])


def finite(x) -> bool:
    return isinstance(x, float) and math.isfinite(x)


def run_node(cls, args=None):
    """main(): init, build the node, spin_once until it is done (lockstep end) or Ctrl-C."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.duration import Duration
    os.environ.setdefault("ROS_LOG_DIR", os.path.join(os.environ.get("HOME") or "/tmp", ".ros", "log"))
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = cls()
        ex = make_executor()
        ex.add_node(node)
        while rclpy.ok() and not node.done:
            ex.spin_once(timeout_sec=0.1)
        for pub in node.publishers:
            try:
                pub.wait_for_all_acked(Duration(seconds=2.0))
            except Exception:  # noqa: BLE001
                pass
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - configuration errors: one line, exit 1
        import sys
        print(f"{cls.__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            try:
                node.finish()
            except Exception:  # noqa: BLE001
                pass
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code
