"""Shared plumbing of the four EHA nodes: parameters, QoS, stamps, the spin loop.

Stamps carry the sample index: header.stamp = t_k = k T exactly (integer nanoseconds), and
every node recomputes t_k = k * T from k, so the graph uses the very floats of the offline loop.
"""
from __future__ import annotations

import math
import os
import struct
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
#: the combined sensor topics (geometry_msgs/Vector3Stamped: x = position m, y = head Pa, z = rod Pa)
RAW_ALL = "/eha/sensors/raw/all"
SENSORS_ALL = "/eha/sensors/all"
#: |residual| beyond this (sensor units) = the estimator diverged and restarts
DIVERGED = 1e8
#: on-demand publishers re-check their subscriber count every this many samples
ON_DEMAND_REFRESH = 100

#: lockstep /eha/* topics: reliable, keep last 1000 (a reader may lag 1 s of samples), transient local (a
#: late-matched subscriber of the pipeline still receives the sample it waits for, so start order does not matter)
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: realtime /eha/* topics: only the newest sample matters (no backlog of stale samples)
RT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
DIAG_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def data_qos(mode: str) -> QoSProfile:
    return QOS if mode == "lockstep" else RT_QOS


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


#: estimator parameters that a gains file (synthesize_gains, ``--params-file``) sets: name -> (type, description)
GAIN_PARAMS = {
    "measured_outputs": (Parameter.Type.STRING_ARRAY, "sensors the gains were designed for"),
    "faulty_sensors": (Parameter.Type.STRING_ARRAY, "faultable sensors the gains were designed for"),
    "gains.K": (Parameter.Type.DOUBLE_ARRAY, "observer gain K, row-major, physical units"),
    "gains.K_rows": (Parameter.Type.INTEGER, "rows of K (n + q)"),
    "gains.K_cols": (Parameter.Type.INTEGER, "columns of K (p)"),
    "gains.K_scaled": (Parameter.Type.DOUBLE_ARRAY, "K in the LMI's scaled coordinates"),
    "certificate.config_hash": (Parameter.Type.STRING, "hash of the plant + estimator config of the gains"),
    "certificate.rho_N": (Parameter.Type.DOUBLE, "spectral radius of N certified by synthesize_gains"),
    "residual_gate.threshold_low": (Parameter.Type.DOUBLE_ARRAY, "alpha = 0 below this filtered |r| (per faulty sensor)"),
    "residual_gate.threshold_high": (Parameter.Type.DOUBLE_ARRAY, "alpha = 1 above this filtered |r|"),
    "residual_gate.filter_time_constant_s": (Parameter.Type.DOUBLE, "attack time constant of the |r| filter"),
    "residual_gate.release_time_constant_s": (Parameter.Type.DOUBLE, "release time constant of the |r| filter"),
    "residual_gate.arm_after_s": (Parameter.Type.DOUBLE, "alpha stays 0 for this long after start"),
}


def declare_gains(node) -> dict | None:
    """Declare the gains parameters; return them as the nested ros__parameters mapping of a gains
    file when ``--params-file uio_gains.yaml`` set them, or None (then the scenario's gains file
    under config_dir is used)."""
    vals = {}
    for name, (ptype, doc) in GAIN_PARAMS.items():
        d = ParameterDescriptor(description=doc, read_only=True, type=ptype.value)
        vals[name] = node.declare_parameter(name, ptype, d).value
    if vals["gains.K"] is None:
        return None
    missing = [k for k, v in vals.items() if v is None and k != "gains.K_scaled"]
    if missing:
        raise ValueError(f"gains parameters incomplete (missing {missing}): pass the whole file "
                         "that synthesize_gains wrote with --params-file")
    out: dict = {}
    for name, v in vals.items():
        parts = name.split(".")
        tgt = out
        for part in parts[:-1]:
            tgt = tgt.setdefault(part, {})
        tgt[parts[-1]] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v
    return out


def load(p: dict, gains: dict | None = None) -> Setup:
    """Setup from the scenario and config_dir; ``gains`` (from declare_gains) overrides the
    scenario's gains file and must belong to the same configuration (hash, shape, rho(N))."""
    sc = Scenario.from_yaml(p["scenario"])
    if gains is not None:
        over = {k: tuple(gains[k]) for k in ("measured_outputs", "faulty_sensors")}
        mine = {k: tuple(sc.estimator.get(k, ())) or None for k in over}
        setup = load_setup(sc, p["config_dir"] or None, gains=gains, gains_source="--params-file gains")
        est = setup.design.est
        if (tuple(est.measured_outputs), tuple(est.faulty_sensors)) != (over["measured_outputs"], over["faulty_sensors"]):
            raise ValueError(f"gains are for measured={list(over['measured_outputs'])} faulty="
                             f"{list(over['faulty_sensors'])}, the scenario runs measured="
                             f"{list(est.measured_outputs)} faulty={list(est.faulty_sensors)} ({mine})")
        return setup
    return load_setup(sc, p["config_dir"] or None)


def declare_plant_params(node, setup: Setup, true_plant: bool, estimator: bool = False) -> Setup:
    """Declare every physical parameter as ``plant.<name>`` (description, unit in the name, range),
    defaulting to config/eha_params.yaml (plus the scenario's plant_overrides for the simulated
    plant).  Values set with ``-p`` or ``--params-file`` take effect: for the plant node they change
    the simulated plant; for the estimator and controller they change the model, and gains that
    were not made for that model are refused."""
    import dataclasses

    from ..core.params import ConfigError, PlantParams
    from ..core.simulate import with_model
    base = setup.true_plant if true_plant else setup.plant_cfg.plant
    vals = {}
    for f in dataclasses.fields(PlantParams):
        lo, hi = f.metadata["range"]
        v = getattr(base, f.name)
        if f.name == "substeps":
            vals[f.name] = declare(node, "plant." + f.name, int(v), f.metadata["doc"], ptype=T.PARAMETER_INTEGER,
                                   int_range=(int(lo), int(hi)), read_only=True)
        else:
            vals[f.name] = declare(node, "plant." + f.name, float(v), f.metadata["doc"], ptype=T.PARAMETER_DOUBLE,
                                   float_range=(lo, hi), read_only=True)
    try:
        params = PlantParams(**vals)
    except ConfigError as exc:
        raise ValueError(f"plant parameters: {exc}") from None
    if params == base:
        return setup
    if true_plant:
        return dataclasses.replace(setup, true_plant=params)
    return with_model(setup, params, rebuild_estimator=estimator)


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


def save_lockstep_log(node, **arrays) -> None:
    """A lockstep node's finish(): write its samples to ``log_path`` once (finish may run twice:
    at the last sample and at shutdown)."""
    if node.lockstep and not node.logged and node.p["log_path"]:
        node.logged = True
        save_npz(node.p["log_path"], **arrays)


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


# ---------------------------------------------------------------------- bad inputs
class BadInput(ValueError):
    """A received message that cannot be used (non-finite, wrong length, wrong names, bad stamp)."""


def sample_of(st: "Stamper", msg) -> int:
    k = st.k_of(msg.header.stamp)
    if k < 0:
        raise BadInput(f"negative sample stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}")
    return k


def vec3(msg) -> tuple:
    """(x, y, z) of a Vector3Stamped, all finite."""
    v = msg.vector
    x, y, z = v.x, v.y, v.z
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise BadInput(f"non-finite reading ({x!r}, {y!r}, {z!r})")
    return x, y, z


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


def pressure(msg) -> float:
    v = msg.fluid_pressure
    if not math.isfinite(v):
        raise BadInput(f"non-finite fluid_pressure {v!r}")
    return v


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

    def status(self, level, message, values):
        """Fold rejected inputs into a diagnostic status: level >= WARN while the last one is < HOLD_S old."""
        import time
        values["rejected_inputs"] = self.count
        if self.since_report or time.monotonic() - self._t_bad < self.HOLD_S:
            from diagnostic_msgs.msg import DiagnosticStatus
            values["last_rejected_input"] = self.last
            message = f"rejected {self.count} bad input(s) so far, last {self.last}; " + message
            level = max(level, DiagnosticStatus.WARN)
            self.since_report = 0
        return level, message, values


# ---------------------------------------------------------------------- the hot topics, pre-serialized
#: geometry_msgs/Vector3Stamped in CDR little endian with frame_id "eha" (44 bytes); publishing and taking
#: bytes skips rclpy's Python <-> C message conversion (~20 us per message and side, see docs Performance)
_V3 = struct.Struct("<4siII4s3d")
_CDR_LE = b"\x00\x01\x00\x00"


class Vec3Out:
    """Publishes samples (k, x, y, z) on a Vector3Stamped topic as serialized bytes."""

    def __init__(self, pub, st: "Stamper"):
        self.pub, self.T_ns, self.buf = pub, st.T_ns, bytearray(_V3.size)

    def publish(self, k: int, v) -> None:
        ns = k * self.T_ns
        _V3.pack_into(self.buf, 0, _CDR_LE, ns // 1_000_000_000, ns % 1_000_000_000, 4, b"eha\0", v[0], v[1], v[2])
        self.pub.publish(bytes(self.buf))


def vec3_subscription(node, guard: "Guard", st: "Stamper", topic: str, cb, qos):
    """Raw subscription to a Vector3Stamped topic; ``cb(k, (x, y, z))`` with validated, finite values."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message
    T_ns, half = st.T_ns, st.half

    def on_bytes(b):
        if len(b) == _V3.size and b[:4] == _CDR_LE and b[12:16] == b"\x04\x00\x00\x00":
            _, sec, nsec, _, _, x, y, z = _V3.unpack(b)
        else:  # another layout (frame_id, endianness): the general path
            m = deserialize_message(b, Vector3Stamped)
            sec, nsec, x, y, z = m.header.stamp.sec, m.header.stamp.nanosec, m.vector.x, m.vector.y, m.vector.z
        if sec < 0:
            raise BadInput(f"negative sample stamp {sec}.{nsec:09d}")
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise BadInput(f"non-finite reading ({x!r}, {y!r}, {z!r})")
        cb((sec * 1_000_000_000 + nsec + half) // T_ns, (x, y, z))
    return node.create_subscription(Vector3Stamped, topic, guard.wrap(topic, on_bytes), qos, raw=True)


#: sensor_msgs/JointState name ["pump"], velocity [u], position = effort = [] (56 bytes)
_PUMP = struct.Struct("<4siII4sII5s3xIIdI")


class PumpOut:
    """Publishes pump commands (k, u) on a JointState topic as serialized bytes."""

    def __init__(self, pub, st: "Stamper"):
        self.pub, self.T_ns, self.buf = pub, st.T_ns, bytearray(_PUMP.size)
        self.topic_name = pub.topic_name

    def publish(self, k: int, u: float) -> None:
        ns = k * self.T_ns
        _PUMP.pack_into(self.buf, 0, _CDR_LE, ns // 1_000_000_000, ns % 1_000_000_000, 4, b"eha\0", 1, 5, b"pump\0",
                        0, 1, u, 0)
        self.pub.publish(bytes(self.buf))


def pump_subscription(node, guard: "Guard", st: "Stamper", topic: str, cb, qos):
    """Raw subscription to a pump JointState topic; ``cb(k, u)`` with name == ["pump"] and one finite velocity."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    T_ns, half = st.T_ns, st.half
    ref = _PUMP.pack(_CDR_LE, 0, 0, 4, b"eha\0", 1, 5, b"pump\0", 0, 1, 0.0, 0)

    def on_bytes(b):
        if len(b) == _PUMP.size and b[:4] == _CDR_LE and b[12:33] == ref[12:33] and b[36:44] == ref[36:44] \
                and b[52:] == ref[52:]:
            sec, nsec = struct.unpack_from("<iI", b, 4)
            u = struct.unpack_from("<d", b, 44)[0]
        else:  # another layout (frame_id, more joints, ...): the general path with full validation
            m = deserialize_message(b, JointState)
            sec, nsec = m.header.stamp.sec, m.header.stamp.nanosec
            u = joint_values(m, ("pump",), "velocity")[0]
        if sec < 0:
            raise BadInput(f"negative sample stamp {sec}.{nsec:09d}")
        if not math.isfinite(u):
            raise BadInput(f"non-finite pump velocity {u!r}")
        cb((sec * 1_000_000_000 + nsec + half) // T_ns, u)
    return node.create_subscription(JointState, topic, guard.wrap(topic, on_bytes), qos, raw=True)


def _joint_struct(names, lengths):
    """struct of a JointState (frame_id "eha", fixed names, fixed position/velocity/effort lengths) in CDR LE."""
    fmt, off = ["<4s", "iI", "I4s"], 16           # offsets relative to the CDR body (after the 4-byte header)

    def align(a):
        nonlocal off
        pad = (-off) % a
        if pad:
            fmt.append(f"{pad}x")
        off += pad
    fmt.append("I")
    off += 4
    for n in names:
        align(4)
        b = len(n.encode()) + 1
        fmt.append(f"I{b}s")
        off += 4 + b
    for ln in lengths:
        align(4)
        fmt.append("I")
        off += 4
        if ln:
            align(8)
            fmt.append(f"{ln}d")
            off += 8 * ln
    return struct.Struct("".join(fmt))


class JointOut:
    """Publishes a JointState with fixed names and field lengths as serialized bytes."""

    def __init__(self, pub, st: "Stamper", names, position=0, velocity=0, effort=0):
        self.pub, self.T_ns = pub, st.T_ns
        self.lengths = (position, velocity, effort)
        self.S = _joint_struct(names, self.lengths)
        self.head = [len(names)]
        for n in names:
            b = n.encode() + b"\0"
            self.head += [len(b), b]
        self.buf = bytearray(self.S.size)
        self.topic_name = pub.topic_name

    def publish(self, k: int, position=(), velocity=(), effort=()) -> None:
        ns = k * self.T_ns
        args = [_CDR_LE, ns // 1_000_000_000, ns % 1_000_000_000, 4, b"eha\0"] + self.head
        for ln, v in zip(self.lengths, (position, velocity, effort)):
            args.append(ln)
            if ln:
                args.extend(v)
        self.S.pack_into(self.buf, 0, *args)
        self.pub.publish(bytes(self.buf))


def joint_subscription(node, guard: "Guard", st: "Stamper", topic: str, names, fields, cb, qos):
    """Raw subscription to a JointState topic with exactly ``names``; ``cb(k, [values of each field])``,
    every field of len(names) finite values (the fast path unpacks the bytes the JointOut layout gives)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    T_ns, half, n = st.T_ns, st.half, len(names)
    lengths = tuple(n if f in fields else 0 for f in ("position", "velocity", "effort"))
    S = _joint_struct(names, lengths)
    head = [_CDR_LE, None, None, 4, b"eha\0", n]
    for nm in names:
        b = nm.encode() + b"\0"
        head += [len(b), b]
    const, slots, i = list(enumerate(head)), {}, len(head)
    for f, ln in zip(("position", "velocity", "effort"), lengths):
        const.append((i, ln))
        if ln:
            slots[f] = (i + 1, i + 1 + ln)
        i += 1 + ln
    const = [(j, e) for j, e in const if e is not None]
    order = [slots[f] for f in fields]

    def on_bytes(b):
        if len(b) == S.size and b[:4] == _CDR_LE:
            v = S.unpack(b)
            fast = all(v[j] == e for j, e in const)
        else:
            fast = False
        if fast:
            sec, nsec = v[1], v[2]
            vals = [list(v[a:z]) for a, z in order]
            for x in vals:
                for y in x:
                    if not math.isfinite(y):
                        raise BadInput(f"non-finite values {vals}")
        else:  # another layout: the general path with full validation
            m = deserialize_message(b, JointState)
            sec, nsec = m.header.stamp.sec, m.header.stamp.nanosec
            vals = [joint_values(m, names, f) for f in fields]
        if sec < 0:
            raise BadInput(f"negative sample stamp {sec}.{nsec:09d}")
        cb((sec * 1_000_000_000 + nsec + half) // T_ns, vals)
    return node.create_subscription(JointState, topic, guard.wrap(topic, on_bytes), qos, raw=True)


class OnDemand:
    """Publishers that only publish while they have subscribers (count refreshed every ON_DEMAND_REFRESH samples)."""

    def __init__(self, pubs):
        self.pubs = list(pubs)
        self.on = [False] * len(self.pubs)

    def refresh(self):
        self.on = [getattr(p, "pub", p).get_subscription_count() > 0 for p in self.pubs]
        return self.on


def run_node(cls, args=None):
    """main(): init, build the node, spin_once until it is done (lockstep end) or Ctrl-C."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.duration import Duration
    os.environ.setdefault("ROS_LOG_DIR", os.path.join(os.environ.get("HOME") or "/tmp", ".ros", "log"))
    rclpy.init(args=args)
    node = ex = None
    code = 0
    try:
        node = cls()
        ex = make_executor()
        ex.add_node(node)
        import gc
        gc.freeze()  # the objects built so far are never collected: cheaper collections in the loop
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
        if node is None or rclpy.ok():  # else a callback raced the shutdown (SIGINT/SIGTERM): a normal end
            import sys
            print(f"{cls.__name__}: {exc}", file=sys.stderr)
            code = 1
    finally:
        if node is not None:
            try:
                node.finish()
            except Exception:  # noqa: BLE001
                pass
            if ex is not None:  # release the node from the executor before destroying it
                try:
                    ex.shutdown(timeout_sec=1.0)
                except Exception:  # noqa: BLE001
                    pass
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code
