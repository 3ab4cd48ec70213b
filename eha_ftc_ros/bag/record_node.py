"""``record``: an rclpy node that records topics into a rosbag2 MCAP bag (no rosbag2 needed).

Run::

    record --ros-args -p output:=bags/run1 -p "topics:=['/eha/state', '/diagnostics']"
    python -m eha_ftc_ros.bag.record_node --ros-args -p output:=bags/run1

Parameters (node ``recorder``):

* ``topics`` (string array): topics to record; empty (default) = every topic under
  ``/eha/`` plus ``/diagnostics`` and ``/clock``.
* ``output`` (string): bag directory, must not exist; default ``bags/rosbag2_<timestamp>``.
* ``discovery_period_s`` (double, 0.2): how often the graph is checked for new topics;
  topics that appear later are subscribed when they appear.
* ``flush_period_s`` (double, 1.0): the chunk in progress is written to disk at least
  this often, so a crash loses at most that much (see ``rosbag2_mcap.recover``).
* ``diagnostics_period_s`` (double, 1.0): period of the ``/diagnostics`` status
  ``recorder`` (``messages_written``, ``bytes_written``, ``topics``).
* ``use_sim_time``: receive (log) times come from the node clock, so ``/clock`` if set.

Messages are taken serialized (``raw=True``) and written as received; the log time is the
receive time on the node clock, the publish time the DDS source timestamp. Subscriptions
are RELIABLE (BEST_EFFORT if any publisher is best effort), KEEP_LAST 1000, TRANSIENT_LOCAL
if every publisher is; ``/clock`` is BEST_EFFORT KEEP_LAST 100. The publishers' offered
QoS is stored as the channel's ``offered_qos_profiles``. SIGINT or SIGTERM closes the bag
(footer, summary, ``metadata.yaml``).
"""

from __future__ import annotations

import datetime
import importlib
import signal
import sys
import threading
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import rclpy
import rclpy.context
import rclpy.signals
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from eha_ftc_ros.bag.rosbag2_mcap import BagError, BagWriter

DEFAULT_PREFIXES = ("/eha/",)
DEFAULT_EXACT = ("/diagnostics", "/clock")
DEPTH = 1000
CLOCK_DEPTH = 100


def default_output() -> str:
    stamp = datetime.datetime.now().strftime("%Y_%m_%d-%H_%M_%S")
    return f"bags/rosbag2_{stamp}"


def _declare(node: Node, name: str, value, ptype: int, description: str):
    if not node.has_parameter(name):
        node.declare_parameter(name, value, ParameterDescriptor(type=ptype,
                                                                description=description))
    try:
        return node.get_parameter(name).value
    except Exception:  # declared by type only and not set (ParameterUninitializedException)
        return None


def _import_type(type_name: str):
    package, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{sub}"), name)


class Recorder:
    """Records topics of ``node``'s graph into a bag. Spin ``node`` to record; ``close()``.

    ``node``: an existing node to use (parameters are declared on it if absent), or None
    to create a node named ``recorder`` (in ``context``). Keyword arguments override the
    node's parameters.
    """

    def __init__(self, node: Optional[Node] = None, *, output: Optional[str] = None,
                 topics: Optional[Sequence[str]] = None,
                 discovery_period_s: Optional[float] = None,
                 flush_period_s: Optional[float] = None,
                 diagnostics_period_s: Optional[float] = None,
                 context=None, compression: str = "zstd", chunk_size: int = 1024 * 1024):
        self._own_node = node is None
        self.node = node if node is not None else Node("recorder", context=context)
        n = self.node
        # an empty list literal would be typed BYTE_ARRAY: declare by type, without default
        p_topics = _declare(n, "topics", Parameter.Type.STRING_ARRAY,
                            ParameterType.PARAMETER_STRING_ARRAY,
                            "topics to record; empty = /eha/*, /diagnostics, /clock")
        p_output = _declare(n, "output", "", ParameterType.PARAMETER_STRING,
                            "bag directory (default bags/rosbag2_<timestamp>)")
        p_disc = _declare(n, "discovery_period_s", 0.2, ParameterType.PARAMETER_DOUBLE,
                          "period of the topic discovery")
        p_flush = _declare(n, "flush_period_s", 1.0, ParameterType.PARAMETER_DOUBLE,
                           "max time a message stays in memory before reaching the file")
        p_diag = _declare(n, "diagnostics_period_s", 1.0, ParameterType.PARAMETER_DOUBLE,
                          "period of the /diagnostics status")
        self.topics_filter: List[str] = list(topics if topics is not None else (p_topics or []))
        self.output = str(output or p_output or default_output())
        self.discovery_period_s = float(discovery_period_s or p_disc)
        self.flush_period_s = float(flush_period_s or p_flush)
        self.diagnostics_period_s = float(diagnostics_period_s or p_diag)

        self._lock = threading.RLock()
        self.writer = BagWriter(self.output, compression=compression, chunk_size=chunk_size)
        self._subs: Dict[str, object] = {}
        self._sub_reliability: Dict[str, ReliabilityPolicy] = {}
        self._skipped: Dict[str, str] = {}
        self.closed = False

        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = n.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timers = [
            n.create_timer(self.discovery_period_s, self.discover),
            n.create_timer(self.flush_period_s, self._flush),
            n.create_timer(self.diagnostics_period_s, self.publish_diagnostics),
        ]
        n.get_logger().info(f"recording to {self.writer.path}")
        self.discover()

    # -- selection -------------------------------------------------------------------------
    def wants(self, topic: str) -> bool:
        if self.topics_filter:
            return topic in self.topics_filter
        return topic.startswith(DEFAULT_PREFIXES) or topic in DEFAULT_EXACT

    @property
    def counts(self) -> Dict[str, int]:
        return dict(self.writer.counts)

    @property
    def message_count(self) -> int:
        return self.writer.message_count

    @property
    def bytes_written(self) -> int:
        return self.writer.bytes_written

    @property
    def subscribed_topics(self) -> List[str]:
        return sorted(self._subs)

    # -- discovery -------------------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe to matching topics that appeared since the last call."""
        if self.closed:
            return
        try:
            names_and_types = self.node.get_topic_names_and_types()
        except Exception:  # context shutting down
            return
        for topic, types in names_and_types:
            if not self.wants(topic) or topic in self._skipped:
                continue
            infos = self._publishers(topic)
            if topic in self._subs:
                self._maybe_downgrade(topic, infos)
                continue
            if not infos:
                continue  # only subscribers so far: wait for a publisher's offer
            type_name = types[0]
            if len(types) > 1:
                self.node.get_logger().warning(
                    f"topic {topic} has several types {types}; recording {type_name}")
            self._subscribe(topic, type_name, infos)

    def _publishers(self, topic: str):
        try:
            return self.node.get_publishers_info_by_topic(topic)
        except Exception:
            return []

    def _request_qos(self, topic: str, infos) -> QoSProfile:
        if topic == "/clock":
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CLOCK_DEPTH,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE)
        offers = [i.qos_profile for i in infos]
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
        transient = bool(offers) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
            else DurabilityPolicy.VOLATILE)

    def _subscribe(self, topic: str, type_name: str, infos) -> None:
        try:
            msg_type = _import_type(type_name)
        except Exception as err:
            self._skipped[topic] = f"unknown type {type_name}: {err}"
            self.node.get_logger().error(f"not recording {topic}: {self._skipped[topic]}")
            return
        offers = [i.qos_profile for i in infos]
        type_hash = ""
        if infos:
            try:
                type_hash = str(infos[0].topic_type_hash)
            except Exception:
                type_hash = ""
        if type_hash.endswith("_" + "0" * 64) or not type_hash.startswith("RIHS"):
            type_hash = None  # unset in the endpoint info: look it up from the .json
        with self._lock:
            try:
                self.writer.add_topic(topic, type_name, offers, type_description_hash=type_hash,
                                      strict=False)
            except BagError as err:
                self._skipped[topic] = str(err)
                self.node.get_logger().error(f"not recording {topic}: {err}")
                return
        qos = self._request_qos(topic, infos)
        self._create_sub(topic, msg_type, qos)
        self.node.get_logger().info(
            f"recording {topic} [{type_name}] ({qos.reliability.name.lower()})")

    def _create_sub(self, topic: str, msg_type, qos: QoSProfile) -> None:
        writer = self.writer
        clock = self.node.get_clock()

        def callback(data, info):
            now = clock.now().nanoseconds
            publish, seq = None, 0
            if isinstance(info, dict):
                publish = info.get("source_timestamp") or None
                seq = info.get("publication_sequence_number") or 0
            with self._lock:
                if self.closed:
                    return
                try:
                    writer.write(topic, data, now, publish, seq)
                except BagError:
                    pass

        self._subs[topic] = self.node.create_subscription(msg_type, topic, callback, qos,
                                                          raw=True)
        self._sub_reliability[topic] = qos.reliability

    def _maybe_downgrade(self, topic: str, infos) -> None:
        """A best-effort publisher appeared on a topic subscribed reliably: resubscribe."""
        if self._sub_reliability.get(topic) != ReliabilityPolicy.RELIABLE:
            return
        if all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos):
            return
        sub = self._subs.pop(topic)
        msg_type = sub.msg_type
        self.node.destroy_subscription(sub)
        qos = self._request_qos(topic, infos)
        self._create_sub(topic, msg_type, qos)
        self.node.get_logger().info(f"resubscribed {topic} best effort")

    # -- periodic --------------------------------------------------------------------------
    def _flush(self) -> None:
        with self._lock:
            if not self.closed:
                self.writer.flush_chunk()

    def diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="recorder",
                                  message=f"recording to {self.writer.path}",
                                  hardware_id="")
        status.values = [
            KeyValue(key="messages_written", value=str(self.writer.message_count)),
            KeyValue(key="bytes_written", value=str(self.writer.bytes_written)),
            KeyValue(key="topics", value=str(len(self._subs))),
            KeyValue(key="output", value=str(self.writer.path)),
        ]
        arr.status = [status]
        return arr

    def publish_diagnostics(self) -> None:
        if not self.closed:
            try:
                self._diag_pub.publish(self.diagnostics())
            except Exception:
                pass

    # -- shutdown --------------------------------------------------------------------------
    def close(self) -> Path:
        """Stop recording and finalise the bag (idempotent). Returns the bag directory."""
        with self._lock:
            if self.closed:
                return self.writer.path
            self.closed = True
        for timer in self._timers:
            try:
                self.node.destroy_timer(timer)
            except Exception:
                pass
        for sub in list(self._subs.values()):
            try:
                self.node.destroy_subscription(sub)
            except Exception:
                pass
        self._subs.clear()
        try:
            self.node.destroy_publisher(self._diag_pub)
        except Exception:
            pass
        with self._lock:
            path = self.writer.close()
        try:
            self.node.get_logger().info(
                f"bag closed: {path} ({self.writer.message_count} messages)")
        except Exception:
            pass
        if self._own_node:
            try:
                self.node.destroy_node()
            except Exception:
                pass
        return path

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(args: Optional[List[str]] = None) -> int:
    """Console script ``record``: record until SIGINT/SIGTERM, then close the bag."""
    stop = threading.Event()

    def _on_signal(signum, _frame):
        stop.set()

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    rclpy.init(args=args, context=context,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    from rclpy.executors import SingleThreadedExecutor
    recorder = None
    executor = SingleThreadedExecutor(context=context)
    code = 0
    try:
        node = Node("recorder", context=context)
        try:
            recorder = Recorder(node)
        except BagError as err:
            node.get_logger().error(str(err))
            node.destroy_node()
            return 2
        executor.add_node(node)
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        if recorder is not None:
            recorder.close()
            try:
                recorder.node.destroy_node()
            except Exception:
                pass
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


if __name__ == "__main__":
    sys.exit(main())
