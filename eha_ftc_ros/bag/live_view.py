"""``live_view``: the graph live in Foxglove, over the Foxglove WebSocket protocol (no foxglove_bridge).

Run, then open Foxglove (app or https://app.foxglove.dev), "Open connection", "Foxglove
WebSocket", ``ws://localhost:8765``, and load the layout ``foxglove/eha_ftc.json``::

    live_view
    ros2 run eha_ftc_ros live_view --ros-args -p port:=8765 -p "topics:=['/eha/estimate/alpha']"

Parameters (node ``live_view``):

* ``host`` (string, ``127.0.0.1``) and ``port`` (int, 8765): where the server listens
  (``0.0.0.0`` to serve other machines; port 0 = any free port, logged).
* ``topics`` (string array): topics to serve; empty (default) = every topic under ``eha/`` in
  the node's namespace (``/eha/``, or ``/left_aileron/eha/`` for ``-r __ns:=/left_aileron``, as
  the recorder) plus ``/diagnostics``, subscribed as they appear (checked every
  ``discovery_period_s``, 0.5).

Each topic becomes one channel encoded as foxglove_bridge encodes ROS 2 data: message encoding
``cdr`` (the serialized bytes exactly as received, ``raw=True``) and a ``ros2msg`` schema whose
text is the one the recorder writes into bags (:func:`eha_ftc_ros.bag.schema.message_definition`),
so Foxglove decodes it with no plugin, and the same layout works live and on a bag. Log times are
receive times on the node clock (ns). SIGINT/SIGTERM stops the server.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from typing import Dict, List, Optional

import rclpy
import rclpy.context
import rclpy.exceptions
import rclpy.signals
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from eha_ftc_ros.bag.errors import BagError
from eha_ftc_ros.bag.record_node import _import_type, default_prefixes, request_qos
from eha_ftc_ros.bag.schema import message_definition

DEFAULT_EXACT = ("/diagnostics",)
DEPTH = 100


class LiveView:
    """Serves the topics of ``node``'s graph to Foxglove clients. Spin ``node``; ``close()``.

    ``context``: a ``foxglove.Context`` of its own (default: a new one), so several servers
    (or tests) do not share channels.
    """

    def __init__(self, node: Node, *, host: Optional[str] = None, port: Optional[int] = None,
                 topics: Optional[List[str]] = None, discovery_period_s: Optional[float] = None,
                 cli_args: Optional[List[str]] = None):
        import foxglove
        self._foxglove = foxglove
        self.node = node

        def declare(name, value, ptype, text):
            if not node.has_parameter(name):
                try:
                    node.declare_parameter(name, value, ParameterDescriptor(type=ptype, description=text,
                                                                            read_only=True))  # read at start only
                except rclpy.exceptions.InvalidParameterTypeException as err:  # -p port:=abc: one line
                    raise BagError(f"live_view: parameter {name!r}: {' '.join(str(err).split())}") from None
            try:
                return node.get_parameter(name).value
            except Exception:  # declared by type only, unset
                return None
        p_host = declare("host", "127.0.0.1", ParameterType.PARAMETER_STRING, "address to listen on")
        p_port = declare("port", 8765, ParameterType.PARAMETER_INTEGER, "WebSocket port (0 = any)")
        p_topics = declare("topics", Parameter.Type.STRING_ARRAY,
                           ParameterType.PARAMETER_STRING_ARRAY,
                           "topics to serve; empty = eha/* in the node's namespace and /diagnostics")
        p_disc = declare("discovery_period_s", 0.5, ParameterType.PARAMETER_DOUBLE,
                         "period of the topic discovery")
        if cli_args is not None:  # the live_view executable: a -p typo (prot:=8766) served on 8765
            from eha_ftc_ros.nodes.runtime import unknown_cli_params
            why = unknown_cli_params(cli_args, [node])
            if why:
                raise BagError(f"live_view: {why}")
        period = float(discovery_period_s or p_disc)
        if not (math.isfinite(period) and period > 0):  # 0 spins a busy timer, < 0 / NaN were tracebacks
            raise BagError(f"live_view: parameter 'discovery_period_s' must be a finite number > 0, got {period!r}")
        self.topics_filter = list(topics if topics is not None else (p_topics or []))
        # the graph's names are relative: in /left_aileron it serves /left_aileron/eha/* (it served the
        # absolute /eha/* of another actuator, or nothing)
        self._prefixes = default_prefixes(node.get_namespace())
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="eha_ftc_ros live_view", host=host or p_host,
                port=int(p_port if port is None else port), context=self.context)
        except Exception as err:  # noqa: BLE001 - port in use, bad address
            raise BagError(f"live_view cannot listen on {host or p_host}:{p_port}: {err}") from None
        self.port = self.server.port
        self.channels: Dict[str, object] = {}
        self._subs: Dict[str, object] = {}
        self._skipped: Dict[str, str] = {}
        self._lock = threading.Lock()
        self._timer = node.create_timer(period, self.discover)
        node.get_logger().info(f"Foxglove WebSocket server on ws://{host or p_host}:{self.port}")
        self.discover()

    def wants(self, topic: str) -> bool:
        if self.topics_filter:
            return topic in self.topics_filter
        return topic.startswith(self._prefixes) or topic in DEFAULT_EXACT

    def discover(self) -> None:
        """Advertise and subscribe the wanted topics that appeared since the last call."""
        try:
            names_and_types = self.node.get_topic_names_and_types()
        except Exception:  # noqa: BLE001 - context shutting down
            return
        for topic, types in names_and_types:
            if topic in self._subs or topic in self._skipped or not self.wants(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if infos:
                self._add(topic, types[0], infos)

    def _add(self, topic: str, type_name: str, infos) -> None:
        foxglove = self._foxglove
        try:
            msg_type = _import_type(type_name)
            encoding, text = message_definition(type_name)
        except Exception as err:  # noqa: BLE001 - unknown type / no definition installed
            self._skipped[topic] = str(err)
            self.node.get_logger().error(f"not serving {topic}: {err}")
            return
        channel = foxglove.Channel(
            topic, schema=foxglove.Schema(name=type_name, encoding=encoding,
                                          data=text.encode("utf-8")),
            message_encoding="cdr", context=self.context)
        clock = self.node.get_clock()

        def forward(data, _log=channel.log, _now=clock.now):
            _log(bytes(data), log_time=_now().nanoseconds)
        self.channels[topic] = channel
        self._subs[topic] = self.node.create_subscription(
            msg_type, topic, forward, request_qos(topic, infos, DEPTH), raw=True)
        self.node.get_logger().info(f"serving {topic} [{type_name}]")

    def close(self) -> None:
        """Stop the server and drop the subscriptions (idempotent)."""
        with self._lock:
            if self.server is None:
                return
            server, self.server = self.server, None
        for sub in self._subs.values():
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # noqa: BLE001
                pass
        self._subs.clear()
        server.stop()


def main(args: Optional[List[str]] = None) -> int:
    """Console script ``live_view``: serve until SIGINT/SIGTERM."""
    from eha_ftc_ros.nodes.runtime import help_requested
    if help_requested(args, "live_view", __doc__):
        return 0
    from eha_ftc_ros.bag.record_node import _make_executor
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    try:
        rclpy.init(args=args, context=context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - RCLError (a malformed -p): one line, not a traceback
        print(f"live_view: ROS initialisation failed: {' '.join(str(err).split())[:300]}", file=sys.stderr)
        for s, handler in previous.items():
            signal.signal(s, handler)
        return 2
    executor = _make_executor(context)
    node = Node("live_view", context=context)
    view = None
    try:
        try:
            view = LiveView(node, cli_args=sys.argv[1:] if args is None else args)
        except BagError as err:
            node.get_logger().error(str(err))
            return 2
        executor.add_node(node)
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
        return 0
    finally:
        if view is not None:
            view.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
