"""Every topic of the EHA node graph in one place: name, message type, publisher, role (no rclpy).

Names are RELATIVE (``eha/...``), so ``--ros-args -r __ns:=/left_aileron`` (or the graph's
``actuators`` parameter) moves a whole actuator into its own namespace; ``/diagnostics`` and
``/clock`` stay absolute, as ROS convention has them.  ``resolve(name, ns)`` gives the fully
qualified name a node in namespace ``ns`` uses, e.g. for the recorder's topic list or a probe.

Roles:
* ``hot``       -- one message per sample on the closed loop, published as hand-packed CDR
                   (interfaces/cdr.py) and always published;
* ``on_demand`` -- one message per sample, published only while it has a subscriber;
* ``diagnostics`` / ``clock`` -- as their names say.
"""
from __future__ import annotations

from dataclasses import dataclass

FRAME_ID = "eha"
SENSORS = ("position", "head_pressure", "rod_pressure")

JOINT_STATE = "sensor_msgs/msg/JointState"
FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


@dataclass(frozen=True)
class Topic:
    """One topic: ``name`` (relative unless it starts with '/'), ``type`` ('pkg/msg/Type'),
    ``publisher`` (node name), ``role`` (hot | on_demand | diagnostics | clock), ``content``,
    ``consumers`` (the nodes of the graph that subscribe to it)."""
    name: str
    type: str
    publisher: str
    role: str
    content: str = ""
    consumers: tuple = ()


# --- the hot loop (one message per sample each)
RAW_ALL = "eha/sensors/raw/all"           # Vector3Stamped: x = position m, y = head Pa, z = rod Pa (healthy)
SENSORS_ALL = "eha/sensors/all"           # the same after faults
PUMP_COMMAND = "eha/pump/command"         # JointState [pump] velocity rad/s
PUMP_APPLIED = "eha/pump/applied"         # JointState [pump] velocity really applied over [t_k, t_k+1)
ESTIMATE_ALPHA = "eha/estimate/alpha"     # JointState name = faulty sensors, position = alpha, effort = f-hat
# --- per-sensor and auxiliary topics (on demand)
RAW = {s: f"eha/sensors/raw/{s}" for s in SENSORS}
FAULTED = {s: f"eha/sensors/{s}" for s in SENSORS}
INJECTED = {s: f"eha/fault/injected/{s}" for s in SENSORS}
TRUTH_JOINT = "eha/truth/joint_state"
TRUTH_PRESSURE = {s: f"eha/truth/{s}" for s in SENSORS[1:]}
ESTIMATE_JOINT = "eha/estimate/joint_state"
ESTIMATE_PRESSURE = {s: f"eha/estimate/{s}" for s in SENSORS[1:]}
ESTIMATE_FAULT = {s: f"eha/estimate/fault/{s}" for s in SENSORS}
ESTIMATE_RESIDUAL = "eha/estimate/residual"
REFERENCE = "eha/reference"
# --- absolute by convention
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
#: the recorder's "ready" flag topic (a subscription on it = ready; std_msgs/Empty)
RECORDER_READY = "eha_ftc_ros/recorder_ready"


def _sensor_type(s: str) -> str:
    return JOINT_STATE if s == "position" else FLUID_PRESSURE


def graph_topics(faulty_sensors=("rod_pressure",)) -> list:
    """Every topic the four nodes publish (``faulty_sensors``: those with an estimate/fault topic)."""
    T = [Topic(CLOCK, CLOCK_TYPE, "plant", "clock", "t_k once per sample"),
         Topic(RAW_ALL, VECTOR3_STAMPED, "plant", "hot", "healthy readings x/y/z", ("fault_injector",)),
         *[Topic(RAW[s], _sensor_type(s), "plant", "on_demand", "healthy reading") for s in SENSORS],
         Topic(TRUTH_JOINT, JOINT_STATE, "plant", "on_demand", "true position, velocity, load force"),
         *[Topic(TRUTH_PRESSURE[s], FLUID_PRESSURE, "plant", "on_demand", "true pressure") for s in SENSORS[1:]],
         Topic(PUMP_APPLIED, JOINT_STATE, "plant", "on_demand", "pump speed applied over [t_k, t_k+1)",
               ("estimator",)),  # realtime
         Topic(SENSORS_ALL, VECTOR3_STAMPED, "fault_injector", "hot", "faulted readings x/y/z",
               ("estimator", "controller")),
         *[Topic(FAULTED[s], _sensor_type(s), "fault_injector", "on_demand", "faulted reading") for s in SENSORS],
         *[Topic(INJECTED[s], _sensor_type(s), "fault_injector", "on_demand", "faulted - healthy")
           for s in SENSORS],
         Topic(ESTIMATE_ALPHA, JOINT_STATE, "estimator", "hot", "position = alpha, effort = f-hat", ("controller",)),
         Topic(ESTIMATE_JOINT, JOINT_STATE, "estimator", "on_demand", "estimated position, velocity"),
         *[Topic(ESTIMATE_PRESSURE[s], FLUID_PRESSURE, "estimator", "on_demand", "estimated pressure")
           for s in SENSORS[1:]],
         Topic(ESTIMATE_RESIDUAL, JOINT_STATE, "estimator", "on_demand", "residual y - C x-hat"),
         *[Topic(ESTIMATE_FAULT[s], FLUID_PRESSURE, "estimator", "on_demand", "fault estimate")
           for s in faulty_sensors],
         Topic(PUMP_COMMAND, JOINT_STATE, "controller", "hot", "pump speed command rad/s", ("plant", "estimator")),
         Topic(REFERENCE, JOINT_STATE, "controller", "on_demand", "reference position, velocity"),
         Topic(DIAGNOSTICS, DIAGNOSTIC_ARRAY, "*", "diagnostics", "every diagnostics_period_samples")]
    return T


def consumers_of(name: str):
    """The graph nodes that consume topic ``name`` (relative, as a node publishes it): a tuple,
    () for a topic no node of the graph needs, None for a topic outside the contract."""
    for t in graph_topics(SENSORS):
        if t.name == name:
            return t.consumers
    return None


def resolve(name: str, namespace: str = "/") -> str:
    """Fully qualified name of ``name`` for a node in ``namespace`` ('/', '/left_aileron', ...)."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/")
    return (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name


def contract_type(fq_name: str, namespace: str = "/"):
    """The message type ('pkg/msg/Type') the graph publishes on ``fq_name`` (fully qualified, as
    ``ros2 topic list`` shows it) for nodes in ``namespace``, or None for a topic outside the
    graph's contract."""
    for t in graph_topics(SENSORS):
        if resolve(t.name, namespace) == fq_name:
            return t.type
    return None


def topic_counts(items, param: str, example: str) -> list:
    """A topic-count list parameter (the plant's ``wait_for_subscribers``, the recorder's
    ``expect_topics``) as [(topic, count)]: 'topic:count' (count an integer >= 0) or 'topic'
    (= 1); '' entries are skipped. ValueError for anything else, naming ``param``: 'foo:x' used to
    hang the lockstep plant in its start timer, and the recorder waited for a topic 'foo:x'."""
    out = []
    for item in items or []:
        item = str(item).strip()
        if not item:
            continue
        topic, sep, cnt = item.rpartition(":")
        if not sep:
            topic, cnt = item, "1"
        if not topic or not cnt.strip().isdigit():
            raise ValueError(f"parameter {param}: {item!r} is not 'topic:count' "
                             f"(count an integer >= 0, e.g. {example!r})")
        out.append((topic, int(cnt)))
    return out
