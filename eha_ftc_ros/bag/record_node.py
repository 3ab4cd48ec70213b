"""``record``: an rclpy node that records topics into a rosbag2 MCAP bag (no rosbag2 needed).

Run::

    record --ros-args -p output:=bags/run1 -p "topics:=['/eha/sensors/all', '/eha/pump/command', '/diagnostics']"
    python -m eha_ftc_ros.bag.record_node --ros-args -p output:=bags/run1

Parameters (node ``recorder``):

* ``topics`` (string array): topics to record; empty (default) = every topic under
  ``eha/`` in the recorder's namespace (``/eha/``, or ``/left_aileron/eha/`` for
  ``-r __ns:=/left_aileron``) plus ``/diagnostics`` and ``/clock``.
* ``output`` (string): bag directory, must not exist; default ``bags/rosbag2_<timestamp>``
  (``bags/rosbag2_<timestamp>_left_aileron`` in a namespace).
* ``discovery_period_s`` (double, 0.2): how often the graph is checked for new topics;
  topics that appear later are subscribed when they appear.
* ``flush_period_s`` (double, 1.0): the chunk in progress is written to disk at least
  this often, so a crash loses at most that much (see ``eha_ftc_ros.bag.recover``).
* ``diagnostics_period_s`` (double, 1.0): period of the ``/diagnostics`` status
  ``recorder`` (``messages_written``, ``bytes_written``, ``topics``).
* ``use_sim_time``: receive (log) times come from the node clock, so ``/clock`` if set.
* ``log_time`` (string, ``receive``): ``receive`` = log time is the receive time on the
  node clock (what ``ros2 bag record`` does); ``header`` = log time is the message's own
  ``header.stamp`` (or the ``builtin_interfaces/Time`` that starts it, as in
  ``rosgraph_msgs/Clock``), read from the first 8 CDR bytes without deserialising; types
  that do not start with a stamp keep the receive time. For lockstep runs this makes the
  bag's time line the simulated time (t_k = k T), so ``ros2 bag play`` replays at 1 kHz.
* ``expect_topics`` (string array of ``topic`` or ``topic:count``) and ``ready_topic``
  (string): once every expected topic is subscribed and matched to at least ``count``
  (default 1) publishers, and ``ready_grace_s`` (double, 0.3) more seconds have passed,
  the recorder creates a subscription on ``ready_topic`` (type std_msgs/Empty) -- a
  "ready" flag other nodes see with ``count_subscribers`` (the plant's lockstep
  ``wait_for_subscribers`` gate).
* ``attachments`` (string array): files stored in the MCAP as attachments (e.g. the
  scenario and config YAML of a run, so ``analyze`` needs nothing but the bag);
  ``NAME=PATH`` stores PATH under the name NAME.
* ``custom_data`` (string array of ``key=value``): the bag's ``custom_data`` metadata.
* ``expect_samples`` (int, 0) and ``stop_timeout_s`` (double, 20.0): when the message count of
  each sample topic is known (``expect_samples`` messages on every topic of ``expect_topics``,
  or without it of ``topics``, but ``/diagnostics``), a stop signal does not cut the
  recording: the recorder keeps spinning until every sample topic has that many messages, at
  most ``stop_timeout_s``, then drains and closes the bag.  A bag closed short logs one line
  (``bag incomplete (...): 1 of 23 topics short of 1001 messages: /eha/reference 998``) and
  ``record`` exits 3.  The wait ends early at a second signal, or once every short topic has
  lost its publishers and nothing came for ``STOP_QUIET_S`` (2 s).  0 (default) = unknown:
  the stop described below.  ``run_scenario`` sets both (the run's sample count, 20 s) for its
  recorder process of a lockstep run: the recorder is slower than the graph and can still be
  behind when the node processes exit.

Messages are taken serialized (``raw=True``) and written as received; the log time is the
receive time on the node clock, the publish time the DDS source timestamp. Subscriptions
are RELIABLE (BEST_EFFORT if any publisher is best effort), KEEP_LAST ``DEPTH`` (30000),
TRANSIENT_LOCAL if every publisher is; ``/clock`` likewise (BEST_EFFORT KEEP_LAST 100 if a
publisher is best effort). In a ``graph`` process with intra-process delivery the hosted
publishers' topics are recorded by tap instead (``bus``: the published bytes as they are
published, nothing through DDS). The publishers' offered QoS is stored as the channel's
``offered_qos_profiles``. Without ``expect_samples``, SIGINT or SIGTERM stops recording
within a second, even while the graph keeps publishing: the messages the DDS readers already hold are taken and
written (without spinning, so nothing new is accepted; at most ``STOP_DRAIN_S``, 0.5 s),
then the bag is closed (footer, summary, ``metadata.yaml``). There is no ``drain_s``
parameter any more (it spun until 0.3 s of silence, which a running graph never gives).
"""

from __future__ import annotations

import datetime
import importlib
import math
import os
import signal
import struct
import time
import sys
import threading
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import rclpy
import rclpy.context
import rclpy.exceptions
import rclpy.signals
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from eha_ftc_ros.bag.errors import BagError
from eha_ftc_ros.bag.writer import BagWriter
from eha_ftc_ros.interfaces.topics import contract_type, topic_counts

DEFAULT_PREFIXES = ("/eha/",)
DEFAULT_EXACT = ("/diagnostics", "/clock")
DEPTH = 30_000  # a lockstep run may outpace the recorder by many seconds: keep them all (nodes.wire.LOCKSTEP_DEPTH)
CLOCK_DEPTH = 100
#: at SIGINT/SIGTERM, time allowed to write what the DDS readers hold (then the bag closes)
STOP_DRAIN_S = 0.5
#: at SIGINT/SIGTERM with ``expect_samples``: longest wait for the expected counts (parameter
#: ``stop_timeout_s``)
STOP_TIMEOUT_S = 20.0
#: ... which ends early once every short topic has lost its publishers and nothing has come for
#: this long (what was not delivered is lost with them)
STOP_QUIET_S = 2.0
#: while expected topics are unmatched (ready_topic), say which every this many seconds
READY_REPORT_S = 5.0
#: ``record``'s exit code when the bag was closed short of ``expect_samples``
EXIT_INCOMPLETE = 3


def default_output(namespace: str = "/") -> str:
    """bags/rosbag2_<timestamp>, with the namespace appended for a recorder in one
    (bags/rosbag2_<timestamp>_left_aileron): a graph with two actuators and ``record`` built two
    recorders with the same default directory, and the second refused to overwrite the first's."""
    stamp = datetime.datetime.now().strftime("%Y_%m_%d-%H_%M_%S")
    ns = namespace.strip("/").replace("/", "_")
    return f"bags/rosbag2_{stamp}" + (f"_{ns}" if ns else "")


def default_prefixes(namespace: str = "/") -> tuple:
    """The topic prefixes recorded by default: ``eha/`` in the recorder's namespace (the topic names
    are relative: /left_aileron/eha/... for a node in /left_aileron; a recorder there recorded
    only /clock and /diagnostics)."""
    ns = namespace.rstrip("/")
    return tuple(f"{ns}{p}" for p in DEFAULT_PREFIXES)


def _declare(node: Node, name: str, value, ptype: int, description: str):
    """Declare a read-only parameter (the recorder reads its parameters once, at start: a
    ``ros2 param set /recorder output ...`` used to answer "successful" and change nothing); a
    value of the wrong type is a BagError (one line) instead of rclpy's traceback."""
    if not node.has_parameter(name):
        try:
            node.declare_parameter(name, value, ParameterDescriptor(type=ptype, read_only=True,
                                                                    description=description))
        except rclpy.exceptions.InvalidParameterTypeException as err:
            raise BagError(f"parameter {name!r}: {' '.join(str(err).split())}") from None
    try:
        return node.get_parameter(name).value
    except Exception:  # declared by type only and not set (ParameterUninitializedException)
        return None


_STAMP_LE = struct.Struct("<iI")
_STAMP_TYPES = ("std_msgs/Header", "std_msgs/msg/Header", "builtin_interfaces/Time",
                "builtin_interfaces/msg/Time")
_stamp_cache: Dict[str, bool] = {}


def _starts_with_stamp(type_name: str) -> bool:
    """True if the first field of ``type_name`` is a std_msgs/Header or builtin Time."""
    if type_name in _stamp_cache:
        return _stamp_cache[type_name]
    result = False
    try:
        from eha_ftc_ros.bag.schema import message_definition
        _enc, text = message_definition(type_name)
        for line in text.splitlines():
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            field_type = line.split()[0]
            result = field_type in _STAMP_TYPES or field_type == "Header"
            break
    except Exception:
        result = False
    _stamp_cache[type_name] = result
    return result


def _import_type(type_name: str):
    package, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{sub}"), name)


def request_qos(topic: str, infos, depth: int = DEPTH) -> QoSProfile:
    """The QoS to subscribe ``topic`` with, given its publishers' endpoint ``infos``: reliable
    unless a publisher is best effort, transient local if every publisher is, KEEP_LAST depth."""
    offers = [i.qos_profile for i in infos]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    if topic == "/clock" and not reliable:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CLOCK_DEPTH,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    transient = bool(offers) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
        else DurabilityPolicy.VOLATILE)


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
                 context=None, compression: str = "zstd", chunk_size: int = 1024 * 1024,
                 log_time: Optional[str] = None, expect_topics: Optional[Sequence[str]] = None,
                 ready_topic: Optional[str] = None, attachments: Optional[Sequence[str]] = None,
                 custom_data: Optional[Dict[str, str]] = None, message_info: bool = True,
                 bus=None, expect_samples: Optional[int] = None,
                 stop_timeout_s: Optional[float] = None, cli_args: Optional[Sequence[str]] = None):
        self._own_node = node is None
        self._bus = bus            # nodes.bus.LocalBus of a graph process: record its publishers by tap
        self._tapped: Dict[str, object] = {}
        self.message_info = bool(message_info)  # False with rclpy's EventsExecutor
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
        p_logt = _declare(n, "log_time", "receive", ParameterType.PARAMETER_STRING,
                          "log time: receive (node clock) or header (message stamp)")
        p_expect = _declare(n, "expect_topics", Parameter.Type.STRING_ARRAY,
                            ParameterType.PARAMETER_STRING_ARRAY,
                            "topics (topic or topic:count) to be matched before ready_topic")
        p_ready = _declare(n, "ready_topic", "", ParameterType.PARAMETER_STRING,
                           "subscribed (std_msgs/Empty) once every expect_topics is matched")
        p_grace = _declare(n, "ready_grace_s", 0.3, ParameterType.PARAMETER_DOUBLE,
                           "extra wait after the last expected match before ready")
        p_att = _declare(n, "attachments", Parameter.Type.STRING_ARRAY,
                         ParameterType.PARAMETER_STRING_ARRAY,
                         "files to store as MCAP attachments ([NAME=]PATH)")
        p_custom = _declare(n, "custom_data", Parameter.Type.STRING_ARRAY,
                            ParameterType.PARAMETER_STRING_ARRAY,
                            "key=value entries of the bag's custom_data")
        p_samples = _declare(n, "expect_samples", 0, ParameterType.PARAMETER_INTEGER,
                             "messages each per-sample topic will have (0 = unknown): at the "
                             "stop, keep recording until every one has them")
        p_stop = _declare(n, "stop_timeout_s", STOP_TIMEOUT_S, ParameterType.PARAMETER_DOUBLE,
                          "at the stop, longest wait for the expect_samples counts")
        if cli_args is not None:  # the record executable: a -p typo (outptu:=...) recorded with the defaults
            from eha_ftc_ros.nodes.runtime import unknown_cli_params
            why = unknown_cli_params(cli_args, [n])
            if why:
                raise BagError(why)
        self.expect_samples = int(expect_samples if expect_samples is not None else (p_samples or 0))
        self.stop_timeout_s = float(stop_timeout_s if stop_timeout_s is not None else p_stop)
        self.log_time = str(log_time or p_logt or "receive")
        if self.log_time not in ("receive", "header"):
            raise BagError(f"log_time must be 'receive' or 'header', got {self.log_time!r}")
        try:
            self.expect = dict(topic_counts(expect_topics if expect_topics is not None else (p_expect or []),
                                            "expect_topics", "/eha/sensors/all:1"))
        except ValueError as exc:
            raise BagError(str(exc)) from None
        self.ready_topic = str(ready_topic if ready_topic is not None else (p_ready or ""))
        self.ready_grace_s = float(p_grace)
        self.ready = False
        self._ready_since: Optional[float] = None
        self._waiting_since: Optional[float] = None
        self._last_report = 0.0
        self._ready_sub = None
        if custom_data is None:
            custom_data = {}
            for item in p_custom or []:
                key, sep, value = str(item).partition("=")
                if not sep or not key:
                    raise BagError(f"custom_data entry {item!r} is not key=value")
                custom_data[key] = value
        att_list = list(attachments if attachments is not None else (p_att or []))
        att_files = []
        for item in att_list:
            name, sep, path = str(item).partition("=")
            if not sep:
                name, path = Path(item).name, item
            try:
                att_files.append((name, Path(path).read_bytes()))
            except OSError as err:
                raise BagError(f"attachment {path!r} cannot be read: {err}") from None
        self.topics_filter: List[str] = list(topics if topics is not None else (p_topics or []))
        self.output = str(output or p_output or default_output(n.get_namespace()))
        self._prefixes = default_prefixes(n.get_namespace())
        self.discovery_period_s = float(discovery_period_s or p_disc)
        self.flush_period_s = float(flush_period_s or p_flush)
        self.diagnostics_period_s = float(diagnostics_period_s or p_diag)
        # a period <= 0 or NaN was a traceback (< 0, NaN) or a busy timer (0) that starved the
        # executor: the recorder used 90 % CPU and no longer stopped on SIGINT
        for name, v, low in (("discovery_period_s", self.discovery_period_s, "> 0"),
                             ("flush_period_s", self.flush_period_s, "> 0"),
                             ("diagnostics_period_s", self.diagnostics_period_s, "> 0"),
                             ("ready_grace_s", self.ready_grace_s, ">= 0"),
                             ("stop_timeout_s", self.stop_timeout_s, ">= 0")):
            if not (math.isfinite(v) and (v > 0 if low == "> 0" else v >= 0)):
                raise BagError(f"parameter {name!r} must be a finite number {low}, got {v!r}")
        if self.expect_samples < 0:
            raise BagError(f"parameter 'expect_samples' must be >= 0 (0 = unknown), got {self.expect_samples}")

        self._lock = threading.RLock()
        self.writer = BagWriter(self.output, compression=compression, chunk_size=chunk_size,
                                custom_data=custom_data)
        for name, data in att_files:
            self.writer.add_attachment(name, data)
        self._subs: Dict[str, object] = {}
        self._write_fns: Dict[str, object] = {}  # topic -> callback(data, info) that writes
        self._now_ns = [time.time_ns]
        self._stamped: Dict[str, bool] = {}
        self._sub_reliability: Dict[str, ReliabilityPolicy] = {}
        self._skipped: Dict[str, str] = {}
        self._foreign_types: set = set()  # contract topics that also had another type (warned once)
        self.closed = False
        self.failed = ""  # set (one line) when the writer stopped early, e.g. on a full disk

        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = n.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timers = [
            n.create_timer(self.discovery_period_s, self.discover),
            n.create_timer(self.flush_period_s, self._flush),
            n.create_timer(self.diagnostics_period_s, self.publish_diagnostics),
        ]
        if self.ready_topic:
            self._timers.append(n.create_timer(0.05, self.check_ready))
        n.get_logger().info(f"recording to {self.writer.path}")
        if bus is not None:
            bus.listen(self._on_local_publisher)
        self.discover()

    # -- selection -------------------------------------------------------------------------
    def wants(self, topic: str) -> bool:
        if self.topics_filter:
            return topic in self.topics_filter
        return topic.startswith(self._prefixes) or topic in DEFAULT_EXACT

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
        return sorted(set(self._subs) | set(self._tapped))

    @property
    def sample_topics(self) -> List[str]:
        """The topics that get ``expect_samples`` messages each: those of ``expect_topics`` (or,
        without them, of ``topics``) but ``/diagnostics`` and the ready topic (periodic)."""
        names = list(self.expect) or list(self.topics_filter)
        return [t for t in names if t not in ("/diagnostics", self.ready_topic)]

    def missing(self) -> Dict[str, int]:
        """{topic: messages written} of the sample topics short of ``expect_samples``
        (empty when ``expect_samples`` is 0: nothing is expected)."""
        if self.expect_samples <= 0:
            return {}
        counts = self.writer.counts
        return {t: counts.get(t, 0) for t in self.sample_topics
                if counts.get(t, 0) < self.expect_samples}

    # -- discovery -------------------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe to matching topics that appeared since the last call."""
        if self.closed:
            return
        self._update_clock()
        try:
            names_and_types = self.node.get_topic_names_and_types()
        except Exception:  # context shutting down
            return
        for topic, types in names_and_types:
            if not self.wants(topic) or topic in self._skipped or topic in self._tapped:
                continue
            infos = self._publishers(topic)
            if topic in self._subs:
                self._maybe_downgrade(topic, infos)
                continue
            if not infos:
                continue  # only subscribers so far: wait for a publisher's offer
            own = contract_type(topic, self.node.get_namespace())
            if own is not None:  # a topic of the graph: its own type only (another one is a foreign publisher)
                if types != [own] and topic not in self._foreign_types:
                    self._foreign_types.add(topic)
                    self.node.get_logger().warning(
                        f"topic {topic} has types {types}; the graph publishes {own} there: "
                        + ("recording that only" if own in types else "not recorded until it appears")
                        + " (a foreign publisher of another type?)")
                if own not in types:
                    continue
                type_name = own  # and its QoS: every graph topic is reliable (a best-effort one is foreign)
                infos = [i for i in infos if getattr(i, "topic_type", own) == own
                         and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE] or infos
            else:
                type_name = types[0]
                if len(types) > 1:
                    self.node.get_logger().warning(
                        f"topic {topic} has several types {types}; recording {type_name}")
            self._subscribe(topic, type_name, infos)

    def unmatched(self) -> list:
        """(topic, publishers matched, publishers expected) of every expected topic not yet matched."""
        return [(t, have, count) for t, count in self.expect.items() if (have := self.publisher_count(t)) < count]

    def check_ready(self) -> bool:
        """Create the ``ready_topic`` subscription once every expected topic is matched; while
        some are not, say which every READY_REPORT_S (a topic that never comes, e.g. the estimate
        of another faulty sensor, held the lockstep plant at sample 0 without a word)."""
        if self.ready or self.closed:
            return self.ready
        self.discover()
        now = time.monotonic()
        missing = self.unmatched()
        if missing:
            self._ready_since = None
            if self._waiting_since is None:
                self._waiting_since = self._last_report = now
            elif now - self._last_report >= READY_REPORT_S:
                self._last_report = now
                shown = ", ".join(f"{t} ({have} of {count})" for t, have, count in missing[:5])
                self.node.get_logger().info(
                    f"not ready after {now - self._waiting_since:.0f} s: {len(missing)} expected topic(s) without "
                    f"their publishers: {shown}{', ...' if len(missing) > 5 else ''}")
            return False
        if self._ready_since is None:
            self._ready_since = now
        if now - self._ready_since < self.ready_grace_s:
            return False
        from std_msgs.msg import Empty
        self._ready_sub = self.node.create_subscription(
            Empty, self.ready_topic, lambda _m: None, 10)
        self.ready = True
        self.node.get_logger().info(
            f"ready: {len(self.expect)} expected topics matched; subscribed {self.ready_topic}")
        return True

    def publisher_count(self, topic: str) -> int:
        """Publishers matched to the recorder's subscription on ``topic``, or tapped on the
        process's bus (0 if none)."""
        if topic in self._tapped:
            return len(self._bus.senders.get(topic, ()))
        sub = self._subs.get(topic)
        try:
            return sub.get_publisher_count() if sub is not None else 0
        except Exception:  # noqa: BLE001 - destroyed or context shut down
            return 0

    def _publishers(self, topic: str):
        try:
            return self.node.get_publishers_info_by_topic(topic)
        except Exception:
            return []

    def _request_qos(self, topic: str, infos) -> QoSProfile:
        return request_qos(topic, infos)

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
            if self.writer.closed:
                return
            try:
                self.writer.add_topic(topic, type_name, offers, type_description_hash=type_hash,
                                      strict=False)
            except BagError as err:
                if self.writer.failed:
                    self._writer_failed(err)
                    return
                self._skipped[topic] = str(err)
                self.node.get_logger().error(f"not recording {topic}: {err}")
                return
        qos = self._request_qos(topic, infos)
        self._create_sub(topic, msg_type, qos)
        self.node.get_logger().info(
            f"recording {topic} [{type_name}] ({qos.reliability.name.lower()})")

    def _writers(self, topic: str):
        """(write_one(data, info), write(data)) for ``topic``: the log time (header stamp or
        receive time) and the write, with and without DDS message info."""
        writer = self.writer
        type_name = writer.topics().get(topic, "")
        stamped = self.log_time == "header" and _starts_with_stamp(type_name)
        unpack = _STAMP_LE.unpack_from
        now = self._now_ns  # [fn]: the node clock's now in ns (see _update_clock)
        write = writer.write
        failed = self._writer_failed

        def write_one(data, info):
            if stamped and len(data) >= 12 and data[1] == 1:
                sec, nsec = unpack(data, 4)
                log = sec * 1_000_000_000 + nsec
                received = now[0]()
                if log < 0:
                    log = received
            else:
                log = received = now[0]()
            publish, seq = received, 0
            if info is not None:
                publish = info.get("source_timestamp") or received
                seq = info.get("publication_sequence_number") or 0
            try:
                write(topic, data, log, publish, seq)
            except BagError as err:  # closed, or the disk is full
                failed(err)

        # the one-argument form (rclpy's EventsExecutor cannot pass message info, and a bus tap
        # has none): the same body without info, one Python call per message, not two
        def write_data(data):
            if stamped and len(data) >= 12 and data[1] == 1:
                sec, nsec = unpack(data, 4)
                log = sec * 1_000_000_000 + nsec
                received = now[0]()
                if log < 0:
                    log = received
            else:
                log = received = now[0]()
            try:
                write(topic, data, log, received, 0)
            except BagError as err:
                failed(err)
        return write_one, write_data

    def _create_sub(self, topic: str, msg_type, qos: QoSProfile) -> None:
        write_one, write_data = self._writers(topic)
        self._write_fns[topic] = write_one
        callback = write_one if self.message_info else write_data
        self._subs[topic] = self.node.create_subscription(msg_type, topic, callback, qos,
                                                          raw=True)
        self._sub_reliability[topic] = qos.reliability

    def _on_local_publisher(self, sender) -> None:
        """A publisher hosted in this process (nodes.bus): record its bytes as it publishes them
        (a tap), not through DDS."""
        topic = sender.topic_name
        if self.closed or not self.wants(topic) or topic in self._tapped or topic in self._subs:
            return
        with self._lock:
            if self.writer.closed:
                return
            try:
                self.writer.add_topic(topic, sender.type_name, [sender.qos], strict=False)
            except BagError as err:
                self._skipped[topic] = str(err)
                self.node.get_logger().error(f"not recording {topic}: {err}")
                return
        tap = self._writers(topic)[1]
        self._tapped[topic] = tap
        self._bus.tap(topic, tap)
        self.node.get_logger().info(f"recording {topic} [{sender.type_name}] (in-process)")

    def _maybe_downgrade(self, topic: str, infos) -> None:
        """A best-effort publisher appeared on a topic subscribed reliably: resubscribe -- except on
        a topic of the graph, which is reliable in every mode: there it is a foreign publisher, and
        following it made the recorder a best-effort reader of the genuine stream (it may lose
        samples)."""
        if self._sub_reliability.get(topic) != ReliabilityPolicy.RELIABLE:
            return
        if contract_type(topic, self.node.get_namespace()) is not None:
            return
        if all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos):
            return
        sub = self._subs.pop(topic)
        msg_type = sub.msg_type
        self.node.destroy_subscription(sub)
        qos = self._request_qos(topic, infos)
        self._create_sub(topic, msg_type, qos)
        self.node.get_logger().info(f"resubscribed {topic} best effort")

    def _update_clock(self) -> None:
        """Receive times: ``time.time_ns`` while the node clock is plain ROS time (it then
        equals system time, and costs a fraction of ``clock.now()``), the clock itself while
        sim time (/clock) drives it. Re-checked with every discovery."""
        clock = self.node.get_clock()
        if getattr(clock, "ros_time_is_active", True):
            self._now_ns[0] = lambda: clock.now().nanoseconds
        else:
            self._now_ns[0] = time.time_ns

    def _writer_failed(self, err: BagError) -> None:
        """Once the writer stopped (full disk, I/O error): say it in one line, record no more."""
        if self.writer.failed and not self.failed:
            self.failed = str(err)
            self.node.get_logger().error(self.failed)

    # -- periodic --------------------------------------------------------------------------
    def _flush(self) -> None:
        with self._lock:
            if not self.closed and not self.writer.closed:
                try:
                    self.writer.flush_chunk(wait=False)  # to the chunk thread: never compresses here
                except BagError as err:
                    self._writer_failed(err)

    def diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        arr = DiagnosticArray()
        if self.log_time == "header":
            # keep the bag on one time line: stamp with the newest log time written so far
            ns = self.writer._end_ns or 0
            arr.header.stamp.sec, arr.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        else:
            arr.header.stamp = self.node.get_clock().now().to_msg()
        from eha_ftc_ros.nodes.guard import in_namespace  # one recorder per actuator namespace in a graph
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=in_namespace(self.node.get_namespace(), "recorder"),
                                  message=f"recording to {self.writer.path}",
                                  hardware_id="")
        status.values = [
            KeyValue(key="messages_written", value=str(self.writer.message_count)),
            KeyValue(key="bytes_written", value=str(self.writer.bytes_written)),
            KeyValue(key="topics", value=str(len(self._subs) + len(self._tapped))),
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
    def drain(self, max_s: float = 0.5) -> int:
        """Write what the DDS readers already hold, without spinning; returns the count.

        Takes every subscription's queued messages directly (``take_message``) until each
        reader is empty, so nothing that had arrived is lost, and stops there: a graph that
        keeps publishing cannot hold the recorder up. Messages whose DDS source time is
        after this call are left unrecorded. ``max_s`` bounds the whole drain (seconds).
        """
        if self.closed:
            return 0
        t_cut = time.time_ns()
        t_end = time.monotonic() + max(0.0, float(max_s))
        taken = 0
        for topic, sub in list(self._subs.items()):
            write = self._write_fns.get(topic)
            while write is not None and time.monotonic() < t_end:
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001 - destroyed or context shut down
                    break
                if got is None:
                    break
                data, info = got
                if isinstance(info, dict) and (info.get("source_timestamp") or 0) > t_cut:
                    break  # published after the stop: not part of the recording
                write(data, info)
                taken += 1
        return taken

    def close(self, discard: bool = False) -> Path:
        """Stop recording and finalise the bag (idempotent). Returns the bag directory.
        ``discard``: remove the bag instead (a start-up error: nothing is left behind)."""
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
        for tap in self._tapped.values():
            self._bus.untap(tap)
        try:
            self.node.destroy_publisher(self._diag_pub)
        except Exception:
            pass
        with self._lock:
            if discard:
                self.writer.discard()
                path = self.writer.path
            else:
                path = self.writer.close()
        if not discard:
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


def _make_executor(context):
    """EventsExecutor (several times faster callbacks) if this rclpy has it."""
    if os.environ.get("EHA_RECORDER_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except Exception:  # noqa: BLE001
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def _spin_batches(executor, context):
    """spin(timeout_s): handle every event that comes within ``timeout_s``.

    EventsExecutor: one ``spin_until_future_complete`` on a future that never completes
    handles them all in C++; ``spin_once`` there handles one event per call, and at 10k
    messages/s its per-call cost was most of the recorder's CPU (profiled, bag_speed.py)."""
    if not _is_events(executor):
        return lambda timeout_s: executor.spin_once(timeout_sec=timeout_s)
    from rclpy.task import Future
    never = Future()
    return lambda timeout_s: executor.spin_until_future_complete(never, timeout_sec=timeout_s)


def _is_events(executor) -> bool:
    return type(executor).__name__ == "EventsExecutor"


def drain(executor, recorder: "Recorder", quiet_s: float = 0.3, max_s: float = 0.5) -> None:
    """Write what ``recorder``'s DDS readers hold (see :meth:`Recorder.drain`).

    ``executor`` and ``quiet_s`` are unused; they stay for callers of the old signature,
    which spun until ``quiet_s`` of silence (up to 10 s while a graph kept publishing)."""
    if recorder is not None:
        recorder.drain(max_s=max_s)


def finish(recorder: "Recorder", spin, abort=lambda: False,
           timeout_s: Optional[float] = None) -> Dict[str, int]:
    """The end of a recording, after the stop signal, before ``recorder.close()``.

    With ``expect_samples`` set, keep spinning (``spin(timeout_s)`` handles the node's events)
    until every sample topic has that many messages, at most ``timeout_s`` (default the
    ``stop_timeout_s`` parameter); it ends early if ``abort()`` (a second signal) or once every
    short topic has no publisher left and nothing came for ``STOP_QUIET_S``.  Then
    :meth:`Recorder.drain` takes what the readers hold.  Without ``expect_samples``, only the
    drain (the stop within a second of a by-hand ``record``).  Returns ``recorder.missing()``:
    the short topics and their counts, empty when the bag is complete; if not empty, it was
    logged as one line."""
    log = recorder.node.get_logger()
    timeout_s = recorder.stop_timeout_s if timeout_s is None else float(timeout_s)
    t0 = time.monotonic()
    short = recorder.missing()
    why = ""
    if short:
        log.info(f"stop: waiting (at most {timeout_s:g} s) for {len(short)} topic(s) to reach "
                 f"{recorder.expect_samples} messages")
        progress = lambda: sum(recorder.writer.counts.get(t, 0) for t in recorder.sample_topics)  # noqa: E731
        last_n, last_t = progress(), t0
        while short:
            now = time.monotonic()
            if now - t0 >= timeout_s:
                why = f"stop timeout {timeout_s:g} s"
                break
            if abort():
                why = "second stop signal"
                break
            if recorder.failed or recorder.closed:
                why = "writer failed"
                break
            spin(0.05)
            if progress() != last_n:
                last_n, last_t = progress(), time.monotonic()
            elif time.monotonic() - last_t >= STOP_QUIET_S and not any(
                    recorder.publisher_count(t) for t in short):
                why = f"their publishers are gone and nothing came for {STOP_QUIET_S:g} s"
                break
            short = recorder.missing()
    if not recorder.failed:
        recorder.drain(max_s=STOP_DRAIN_S)
    short = recorder.missing()
    if recorder.expect_samples > 0:
        if short:
            log.error(
                f"bag incomplete ({why or 'after the drain'}, {time.monotonic() - t0:.1f} s after "
                f"the stop): {len(short)} of {len(recorder.sample_topics)} topics short of "
                f"{recorder.expect_samples} messages: "
                + ", ".join(f"{t} {n}" for t, n in sorted(short.items())))
        else:
            log.info(f"stop: all {len(recorder.sample_topics)} sample topics have "
                     f"{recorder.expect_samples} messages ({time.monotonic() - t0:.2f} s after "
                     f"the stop)")
    return short


def main(args: Optional[List[str]] = None) -> int:
    """Console script ``record``: record until SIGINT/SIGTERM, then close the bag."""
    from eha_ftc_ros.nodes.runtime import apply_dds_profile, dump_stacks_on_sigusr1, exit_guard, help_requested
    if help_requested(args, "record", __doc__):
        return 0
    apply_dds_profile()  # its writers (ready gate, diagnostics) heartbeat like the nodes'
    dump_stacks_on_sigusr1()  # kill -USR1: where it waits (run_scenario asks a stalled run's processes)
    stop = threading.Event()
    signals = []

    def _on_signal(signum, _frame):
        signals.append(signum)
        stop.set()

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    try:
        rclpy.init(args=args, context=context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - RCLError (e.g. -p expect_topics:=[/a:1] unquoted): a traceback
        print(f"record: ROS initialisation failed: {' '.join(str(err).split())[:300]}", file=sys.stderr)
        for s, handler in previous.items():
            signal.signal(s, handler)
        return 2
    recorder = None
    executor = _make_executor(context)
    code = 0
    try:
        node = Node("recorder", context=context)
        try:
            recorder = Recorder(node, message_info=not _is_events(executor),
                                cli_args=sys.argv[1:] if args is None else args)
        except BagError as err:
            node.get_logger().error(str(err))
            node.destroy_node()
            code = 2
            return code
        executor.add_node(node)
        spin = _spin_batches(executor, context)
        while not stop.is_set() and context.ok() and not recorder.failed:
            spin(0.1)
        if recorder.failed:
            code = 1  # the bag was closed with what it had; the error said so
        else:
            short = finish(recorder, spin, abort=lambda: len(signals) > 1)
            if recorder.failed:
                code = 1
            elif short:
                code = EXIT_INCOMPLETE  # closed and readable, but short of expect_samples
    finally:
        if recorder is not None:
            recorder.close()
        exit_guard(code if sys.exc_info()[0] is None else 1, "record")  # the bag is closed
        if recorder is not None:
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
