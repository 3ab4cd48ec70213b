"""graph: host any subset of plant, fault_injector, estimator, controller and record in ONE
process on ONE EventsExecutor -- the rclpy counterpart of an rclcpp component container.

Each node keeps the name, parameters, services and topics it has as its own executable, so
``ros2 node list``, ``ros2 param set /fault_injector ...`` and the services behave the same.

    graph                                                # the four nodes, lockstep
    graph --ros-args -p nodes:=[plant,fault_injector]    # "the hardware" only
    graph --ros-args -p mode:=realtime -p controller.ftc_enabled:=false
    graph --ros-args --params-file all.yaml              # per-node sections: plant:, estimator:, ...
    graph --ros-args -r __ns:=/left_aileron              # a second actuator beside the first
    graph --ros-args -p actuators:=[left_aileron,right_aileron]   # two actuators, one process

Parameters of the graph itself (global ``-p`` or a ``graph:`` section): ``nodes`` (string
array, default the four; add ``record`` for an in-process recorder), ``actuators`` (string
array of namespaces; default none = the process namespace) and ``intra_process`` (bool,
default true: messages between hosted nodes go through nodes.bus, not DDS; see there).  Every other ``-p name:=value``
goes to every node, as with separate executables; ``-p NODE.name:=value`` (NODE one of the
hosted node names) goes to that node only (of every actuator), ``-p ACTUATOR.NODE.name:=value``
to that node of one actuator.  A physical parameter ``plant.<field>`` keeps its global meaning
(it is declared on plant, estimator and controller alike).  In a params file, sections are
matched by rcl against the fully qualified node name: ``/left_aileron/controller:`` for one
actuator, ``/**/controller:`` for every one (``controller:`` means ``/controller`` only).
"""
from __future__ import annotations

import importlib
import sys

NODE_CLASSES = {
    "plant": ("eha_ftc_ros.nodes.plant_node", "PlantNode"),
    "fault_injector": ("eha_ftc_ros.nodes.fault_injector_node", "FaultInjectorNode"),
    "estimator": ("eha_ftc_ros.nodes.estimator_node", "EstimatorNode"),
    "controller": ("eha_ftc_ros.nodes.controller_node", "ControllerNode"),
    "record": None,
}
DEFAULT_NODES = ("plant", "fault_injector", "estimator", "controller")
#: start order: consumers first, the plant (which starts the loop) last
ORDER = ("record", "estimator", "controller", "fault_injector", "plant")


def node_overrides(argv, actuators=()) -> dict:
    """{node: {param: value}} from ``-p NODE.param:=value`` in the ROS arguments (values parsed as
    YAML, as rcl does), and {(actuator, node): {param: value}} from ``-p ACTUATOR.NODE.param:=value``
    (one actuator's node; ``actuators``: the graph's namespaces).  The arguments themselves are
    left to rcl (as globals they are harmless: a node ignores parameters it does not declare).
    Raises ValueError for ``X.NODE.param`` when X is not one of the actuators (it would be
    ignored without a word)."""
    import yaml
    out: dict = {}
    argv = list(argv)
    acts = {a.strip("/") for a in actuators}
    for i, a in enumerate(argv[:-1]):
        if a not in ("-p", "--param"):
            continue
        name, sep, val = argv[i + 1].partition(":=")
        parts = name.split(".")
        as_node = ["record" if x == "recorder" else x for x in parts[:2]]
        if as_node[0] in NODE_CLASSES:                            # NODE.param
            key = node = as_node[0]
            param = ".".join(parts[1:])
        elif len(parts) >= 3 and as_node[1] in NODE_CLASSES:      # ACTUATOR.NODE.param
            node, param = as_node[1], ".".join(parts[2:])
            key = (parts[0], node)
        else:
            continue
        if not (sep and param) or (node == "plant" and _is_physical(param)):
            continue
        if isinstance(key, tuple) and key[0] not in acts:
            raise ValueError(f"parameter {name}: {key[0]!r} is not one of the actuators "
                             f"{sorted(acts) or '(none: set -p actuators:=[...])'}")
        out.setdefault(key, {})[param] = yaml.safe_load(val) if val else ""
    return out


def _is_physical(param: str) -> bool:
    import dataclasses

    from ..core.params import PlantParams
    return param in {f.name for f in dataclasses.fields(PlantParams)}


class RecordNode:
    """The recorder hosted in the graph: a node ``recorder`` with bag.record_node.Recorder on it."""

    def __new__(cls, namespace=None, parameter_overrides=None, context=None, bus=None):
        from rclpy.node import Node

        from ..bag.record_node import Recorder
        node = Node("recorder", namespace=namespace, parameter_overrides=parameter_overrides, context=context)
        rec = Recorder(node, message_info=False, bus=bus)  # EventsExecutor: no message info; bus: taps
        node.done = True  # never holds the graph open: the graph ends when the loop's nodes are done

        def finish():
            rec.drain()   # what DDS delivered (diagnostics, other processes' topics), then close
            rec.close()
        node.finish = finish
        node.discard = lambda: rec.close(discard=True)  # a start-up error: no bag is left behind
        node.recorder = rec
        return node


def node_class(name: str):
    if name == "record":
        return RecordNode
    mod, cls = NODE_CLASSES[name]
    return getattr(importlib.import_module(mod), cls)


def read_graph_params(context=None) -> tuple:
    """(nodes, actuators, intra_process) from the graph's own parameters (global -p or a graph: section)."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    n = Node("graph", context=context)
    try:
        nodes = n.declare_parameter("nodes", list(DEFAULT_NODES)).value
        actuators = n.declare_parameter("actuators", Parameter.Type.STRING_ARRAY).value or []
        intra = n.declare_parameter("intra_process", True).value
    finally:
        n.destroy_node()
    nodes = [x for x in (nodes or []) if x]  # nodes:=[] is no array at all for rcl: None
    if not nodes:
        raise ValueError(f"parameter nodes is empty: host at least one of {list(NODE_CLASSES)}")
    bad = [x for x in nodes if x not in NODE_CLASSES]
    if bad:
        raise ValueError(f"parameter nodes: unknown node(s) {bad}; choose from {list(NODE_CLASSES)}")
    if len(set(nodes)) != len(nodes):
        raise ValueError(f"parameter nodes lists a node twice: {nodes}")
    for a in actuators:
        if not a or not all(ch.isalnum() or ch in "_/" for ch in a):
            raise ValueError(f"parameter actuators: {a!r} is not a valid namespace")
    names = ["/" + a.strip("/") for a in actuators]
    if len(set(names)) != len(names):
        raise ValueError(f"parameter actuators lists a namespace twice: {actuators} (the two would mix "
                         "their samples and split their parameter requests)")
    if not isinstance(intra, bool):
        raise ValueError(f"parameter intra_process: expected true or false, got {intra!r}")
    return nodes, list(actuators), intra


def global_remaps(argv) -> dict:
    """{name: value} of the global ``-r __ns:=`` / ``-r __node:=`` (``__name``) remaps in the ROS
    arguments (``-r NODE:__ns:=...`` is one node's, not global)."""
    from .runtime import ros_arg_values
    out = {}
    for arg in ros_arg_values(argv, ("-r", "--remap")):
        src, sep, val = arg.partition(":=")
        if sep and src in ("__ns", "__node", "__name"):
            out["__node" if src == "__name" else src] = val
    return out


def check_remaps(argv, nodes, actuators) -> None:
    """Refuse the global remaps that a container cannot give every hosted node (rcl applies them
    to each, over the namespace and name the graph gives): ``__ns`` with ``actuators`` put every
    actuator's nodes into that one namespace, mixing their loops; ``__node`` gave every hosted node
    the one name."""
    g = global_remaps(argv)
    if "__ns" in g and actuators:
        ns = g["__ns"].strip("/")
        raise ValueError(f"-r __ns:={g['__ns']} with actuators {actuators}: the remap would put every actuator's "
                         f"nodes into {g['__ns']} (it wins over their namespaces); give the whole namespaces in "
                         f"actuators instead: actuators:=[{','.join(ns + '/' + a.strip('/') for a in actuators)}]")
    if "__node" in g and len(nodes) > 1:  # one node per actuator: /a/NAME and /b/NAME are distinct
        raise ValueError(f"-r __node:={g['__node']} would give every hosted node the name {g['__node']!r}; rename "
                         f"one node with -r NODE:__node:=NEW (e.g. -r plant:__node:={g['__node']})")


def factories(nodes, actuators, overrides, context=None, bus=None) -> list:
    """Callables that build each hosted node (per actuator namespace), in start order; ``bus``:
    the process's nodes.bus.LocalBus (intra-process delivery), None = DDS only."""
    from rclpy.parameter import Parameter
    out = []
    for ns in (actuators or [None]):
        for name in ORDER:
            if name not in nodes:
                continue
            per = {**overrides.get(name, {}), **(overrides.get((ns.strip("/"), name), {}) if ns else {})}
            over = [Parameter(k, value=v) for k, v in per.items()]
            kw = {"parameter_overrides": over, "context": context, "bus": bus}
            if ns is not None:
                kw["namespace"] = "/" + ns.strip("/")
            out.append(lambda cls=node_class(name), kw=kw: cls(**kw))
    return out


def main(args=None) -> int:
    from . import runtime
    argv = sys.argv[1:] if args is None else list(args)
    if runtime.help_requested(argv, "graph", __doc__):
        return 0
    try:
        runtime.init(argv)
    except runtime.StartupError as exc:
        print(f"graph: {exc}", file=sys.stderr)
        return 1
    try:
        nodes, actuators, intra = read_graph_params()
        check_remaps(argv, nodes, actuators)
        over = node_overrides(argv, actuators)
    except Exception as exc:  # noqa: BLE001
        print(f"graph: {' '.join(str(exc).split())}", file=sys.stderr)
        import rclpy
        rclpy.try_shutdown()
        return 1
    from .bus import LocalBus
    bus = LocalBus() if intra else None
    return runtime.run_nodes(factories(nodes, actuators, over, bus=bus), argv, prog="graph",
                             initialised=True, bus=bus)


if __name__ == "__main__":
    raise SystemExit(main())
