"""rosbag2-compatible MCAP bags, written and read without rosbag2 and without a ROS graph.

A bag written here has the layout ``ros2 bag record -s mcap -o NAME`` produces on Jazzy::

    NAME/
      metadata.yaml      rosbag2 BagMetadata, version 9
      NAME_0.mcap        profile "ros2", message encoding "cdr", schemas "ros2msg"

so ``ros2 bag info/play``, Foxglove, ``mcap`` CLI, ``mcap_ros2`` and ``rosbags`` all read it.

Formats (checked against rosbag2's sources, Jazzy era):

* Schema: one per type, named ``pkg/msg/Type``, encoding ``ros2msg``. Its data is the
  type's installed ``.msg`` text, followed for each (transitive) dependency by
  ``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n"`` and that dependency's text, exactly as
  ``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text`` builds it: depth first,
  each dependency once, the dependencies of one message in sorted (``std::set``) order,
  and the name after ``MSG:`` as the parent ``.msg`` spells it (``std_msgs/Header``).
* Channel metadata: ``offered_qos_profiles`` (the YAML ``rosbag2_storage`` dumps for
  version 9: a list of profiles with string policies and ``{sec, nsec}`` durations) and
  ``topic_type_hash`` (``RIHS01_...``; read from the installed ``Type.json``).
* An MCAP metadata record ``rosbag2`` with ``serialized_metadata`` (the same BagMetadata as
  ``metadata.yaml``), as ``MCAPStorage::update_metadata`` writes it on close.
* Chunked (zstd by default), with message indexes, chunk indexes, statistics and summary
  offsets (the defaults of ``mcap.writer.Writer``).

Recovering a bag after a crash
------------------------------
A recording that was killed (SIGKILL, power loss of the process, OOM) has no MCAP footer
or summary and no ``metadata.yaml``. Every chunk that reached the file before the kill is
intact. :class:`BagReader` refuses such a file with a :class:`BagError` that says it is
truncated (pass ``allow_truncated=True`` to read its complete chunks anyway). To turn it
into a normal bag::

    python -m eha_ftc_ros.bag.rosbag2_mcap recover bags/crashed_run bags/crashed_run_recovered

or from Python ``recover("bags/crashed_run", "bags/crashed_run_recovered")``. The new bag
holds every message of every complete chunk, with the original schemas, QoS metadata and
timestamps; the messages that were still buffered in memory when the process died (at most
one chunk, or one ``flush_chunk()`` period of the recorder) are lost.
"""

from __future__ import annotations

import argparse
import heapq
import importlib
import io
import json
import os
import re
import sys
import threading
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import yaml
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

__all__ = [
    "BagError",
    "BagReader",
    "BagWriter",
    "copy_bag",
    "SEPARATOR",
    "default_qos_profiles",
    "message_definition",
    "parse_msg_dependencies",
    "qos_profiles_to_yaml",
    "recover",
    "type_description_hash",
]

LIBRARY = "eha_ftc_ros.bag.rosbag2_mcap 0.1.0"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
SEPARATOR = "=" * 80
MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFAULT_CHUNK_SIZE = 1024 * 1024

PathLike = Union[str, "os.PathLike[str]"]

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})

# rmw enum values -> the strings rmw_qos_*_policy_to_str() gives (metadata version 9).
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
               5: "best_available"}
INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE == {sec 9223372036, nsec 854775807}


class BagError(ValueError):
    """A bag cannot be written or read as asked; the message says why and what to do."""


# --------------------------------------------------------------------------------------
# Message definitions
# --------------------------------------------------------------------------------------

def _split_type_name(type_name: str) -> Tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, 'msg', Type)."""
    parts = type_name.split("/")
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise BagError(f"message type name {type_name!r} is not of the form 'pkg/msg/Type'")


def _share_dirs(package: str) -> List[Path]:
    """Candidate share directories of ``package``: ament index first, then prefixes."""
    dirs: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(package)))
    except Exception:  # not found, or AMENT_PREFIX_PATH unset
        pass
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidate = Path(prefix) / "share" / package
        if candidate not in dirs:
            dirs.append(candidate)
    return dirs


def _find_interface_file(package: str, subfolder: str, name: str, ext: str) -> Optional[Path]:
    for share in _share_dirs(package):
        path = share / subfolder / f"{name}{ext}"
        if path.is_file():
            return path
    return None


def _field_base_type(token: str) -> str:
    """Strip array suffix (``[]``, ``[N]``, ``[<=N]``) and string bound (``<=N``)."""
    token = token.split("[", 1)[0]
    token = token.split("<=", 1)[0]
    return token


def parse_msg_dependencies(text: str, package: str) -> List[str]:
    """Non-primitive field types of a ``.msg`` text, as rosbag2 names them, sorted.

    ``Type`` (no package) means ``package/Type``; ``Header`` means ``std_msgs/Header``;
    constants, comments, arrays and bounded strings are handled.
    """
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        base = _field_base_type(parts[0])
        if not base or base in PRIMITIVE_TYPES:
            continue
        if "/" in base:
            deps.add(base)
        elif base == "Header":
            deps.add("std_msgs/Header")
        else:
            deps.add(f"{package}/{base}")
    return sorted(deps)


def _parse_idl_dependencies(text: str) -> List[str]:
    return sorted(set(re.findall(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)', text)))


def message_definition(type_name: str) -> Tuple[str, str]:
    """(encoding, full text) of ``type_name`` as rosbag2 stores it in an MCAP schema.

    Uses the ``.msg`` files (``ros2msg``); falls back to ``.idl`` (``ros2idl``) like rosbag2.
    Raises :class:`BagError` if no definition is installed.
    """
    for ext, encoding in ((".msg", "ros2msg"), (".idl", "ros2idl")):
        seen: set = set()
        try:
            body = _full_text(type_name, ext, seen, depth=50)
        except FileNotFoundError:
            continue
        if ext == ".idl":
            body = f"{SEPARATOR}\nIDL: {type_name}\n" + body
        return encoding, body
    pkg = type_name.split("/", 1)[0]
    raise BagError(
        f"no message definition found for {type_name!r}: looked for {pkg}/msg/*.msg and *.idl "
        f"in {', '.join(str(d) for d in _share_dirs(pkg))} (set AMENT_PREFIX_PATH?)")


def _full_text(type_name: str, ext: str, seen: set, depth: int) -> str:
    if depth <= 0:
        raise BagError(f"maximum recursion depth reached resolving {type_name!r}")
    package, subfolder, name = _split_type_name(type_name)
    path = _find_interface_file(package, subfolder, name, ext)
    if path is None:
        raise FileNotFoundError(type_name)
    text = path.read_text(encoding="utf-8")
    deps = parse_msg_dependencies(text, package) if ext == ".msg" else _parse_idl_dependencies(text)
    out = text
    for dep in deps:
        if dep in seen:
            continue
        seen.add(dep)
        tag = "MSG" if ext == ".msg" else "IDL"
        out += f"\n{SEPARATOR}\n{tag}: {dep}\n" + _full_text(dep, ext, seen, depth - 1)
    return out


def type_description_hash(type_name: str) -> str:
    """``RIHS01_...`` hash of ``type_name`` from its installed ``Type.json``, or ''."""
    try:
        package, subfolder, name = _split_type_name(type_name)
    except BagError:
        return ""
    path = _find_interface_file(package, subfolder, name, ".json")
    if path is None:
        return ""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        full = f"{package}/{subfolder}/{name}"
        for entry in data.get("type_hashes", []):
            if entry.get("type_name") == full:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError, AttributeError):
        pass
    return ""


_lookup_type_hash = type_description_hash


# --------------------------------------------------------------------------------------
# QoS profiles
# --------------------------------------------------------------------------------------

def _duration(value) -> Dict[str, int]:
    """rclpy Duration / ns int / {sec, nsec} dict -> {sec, nsec}."""
    if isinstance(value, dict):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = getattr(value, "nanoseconds", value)
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(value, table: Dict[int, str]) -> str:
    if isinstance(value, str):
        return value.lower()
    return table.get(int(value), "unknown")


def _profile_dict(profile) -> Dict:
    """A QoS profile (rclpy QoSProfile or dict) -> rosbag2 version-9 dict."""
    if isinstance(profile, dict):
        get = profile.get
    else:
        def get(key, default=None):
            return getattr(profile, key, default)
    return {
        "history": _policy(get("history", 1), _HISTORY),
        "depth": int(get("depth", 0) or 0),
        "reliability": _policy(get("reliability", 1), _RELIABILITY),
        "durability": _policy(get("durability", 2), _DURABILITY),
        "deadline": _duration(get("deadline", INFINITE_NS)),
        "lifespan": _duration(get("lifespan", INFINITE_NS)),
        "liveliness": _policy(get("liveliness", 1), _LIVELINESS),
        "liveliness_lease_duration": _duration(get("liveliness_lease_duration", INFINITE_NS)),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions", False)),
    }


def default_qos_profiles() -> List[Dict]:
    """One profile like rclpy's default publisher: reliable, volatile, keep_last 10."""
    return [_profile_dict({"history": 1, "depth": 10, "reliability": 1, "durability": 2})]


def qos_profiles_to_yaml(profiles) -> str:
    """Profiles (list of rclpy QoSProfile / dicts, or None for the default) -> YAML string."""
    if profiles is None:
        profiles = default_qos_profiles()
    data = [_profile_dict(p) for p in profiles]
    if not data:
        return ""
    return yaml.dump(data, Dumper=_Rosbag2Dumper, sort_keys=False,
                     default_flow_style=False).rstrip("\n")


class _Rosbag2Dumper(yaml.SafeDumper):
    """Indents block sequences under their key (``key:\\n  - item``) as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


# --------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------

class _UnbufferedSink:
    """File sink whose every write reaches the OS at once (survives SIGKILL of the writer)."""

    def __init__(self, path: Path):
        self._fd = os.open(str(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}


class BagWriter:
    """Writes a rosbag2 MCAP bag directory (``bag_dir/metadata.yaml`` + ``bag_dir/NAME_0.mcap``).

    ``compression``: "zstd" (default), "lz4" or "none" (MCAP chunk compression; the
    bag's ``compression_format`` stays '' as rosbag2 reports for storage-level compression).
    ``chunk_size``: uncompressed bytes per chunk before it is compressed and written.
    Thread-safe. Use as a context manager or call :meth:`close`.
    """

    def __init__(self, bag_dir: PathLike, compression: Optional[str] = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE, *, custom_data: Optional[Dict] = None,
                 ros_distro: Optional[str] = None):
        self.path = Path(bag_dir)
        if self.path.exists():
            raise BagError(f"refusing to overwrite existing path {str(self.path)!r}: "
                           "choose a new bag directory")
        key = (compression or "none").lower()
        if key not in _COMPRESSION:
            raise BagError(f"unknown compression {compression!r}: use 'zstd', 'lz4' or 'none'")
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._sink = _UnbufferedSink(self.mcap_path)
        self._writer = Writer(self._sink, chunk_size=int(chunk_size),
                              compression=_COMPRESSION[key])
        self._writer.start(profile="ros2", library=LIBRARY)
        self._lock = threading.RLock()
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._topics: Dict[str, Dict] = {}  # topic -> {type, qos_yaml, hash}
        self.counts: Dict[str, int] = {}
        self.bytes_written = 0
        self.message_count = 0
        self._start_ns: Optional[int] = None
        self._end_ns: Optional[int] = None
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro or ROS_DISTRO
        self.closed = False

    # -- topics --------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos_profile_yaml=None, *,
                  type_description_hash: Optional[str] = None,
                  schema_text: Union[str, bytes, None] = None,
                  schema_encoding: Optional[str] = None, strict: bool = True) -> int:
        """Declare ``topic`` of ``type_name`` (``pkg/msg/Type``); returns the channel id.

        ``qos_profile_yaml``: offered QoS profiles as the YAML string rosbag2 stores, or a
        list of rclpy ``QoSProfile`` / dicts, or None (reliable keep_last 10 volatile).
        ``schema_text``/``schema_encoding`` override the definition looked up from the
        installed ``.msg`` files. If no definition is found: :class:`BagError` when
        ``strict``, else the channel gets an empty schema (encoding '').
        Adding the same topic again with the same type is a no-op.
        """
        with self._lock:
            self._check_open()
            if not topic.startswith("/"):
                raise BagError(f"topic {topic!r} must be an absolute name starting with '/'")
            if topic in self._channels:
                if self._topics[topic]["type"] != type_name:
                    raise BagError(f"topic {topic!r} already added with type "
                                   f"{self._topics[topic]['type']!r}, not {type_name!r}")
                return self._channels[topic]
            _split_type_name(type_name)
            if isinstance(qos_profile_yaml, (str, bytes)):
                qos_yaml = qos_profile_yaml.decode() if isinstance(qos_profile_yaml, bytes) \
                    else qos_profile_yaml
            else:
                qos_yaml = qos_profiles_to_yaml(qos_profile_yaml)
            if type_description_hash is None:
                type_description_hash = _lookup_type_hash(type_name)
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if schema_text is None:
                    try:
                        encoding, text = message_definition(type_name)
                    except BagError:
                        if strict:
                            raise
                        encoding, text = "", ""
                else:
                    encoding = "ros2msg" if schema_encoding is None else schema_encoding
                    text = schema_text
                data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
                schema_id = self._writer.register_schema(name=type_name, encoding=encoding,
                                                         data=data)
                self._schemas[type_name] = schema_id
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id,
                metadata={"offered_qos_profiles": qos_yaml,
                          "topic_type_hash": type_description_hash})
            self._channels[topic] = channel_id
            self._topics[topic] = {"type": type_name, "qos": qos_yaml,
                                   "hash": type_description_hash}
            self.counts[topic] = 0
            return channel_id

    def topics(self) -> Dict[str, str]:
        """topic -> type name, in the order added."""
        return {t: info["type"] for t, info in self._topics.items()}

    # -- messages ------------------------------------------------------------------------
    def write(self, topic: str, serialized: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """Append one CDR-serialized message; ``log_time_ns`` is the receive time."""
        with self._lock:
            self._check_open()
            channel_id = self._channels.get(topic)
            if channel_id is None:
                raise BagError(f"topic {topic!r} was not added: call add_topic() first")
            log_time_ns = int(log_time_ns)
            if log_time_ns < 0:
                raise BagError(f"log time {log_time_ns} is negative")
            publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
            data = bytes(serialized)
            self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                     publish_time=publish, sequence=int(sequence) & 0xFFFFFFFF)
            self.counts[topic] += 1
            self.message_count += 1
            self.bytes_written += len(data)
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if self._end_ns is None or log_time_ns > self._end_ns:
                self._end_ns = log_time_ns

    def add_attachment(self, name: str, data: Union[bytes, str],
                       media_type: str = "application/x-yaml",
                       log_time_ns: int = 0) -> None:
        """Store a file (e.g. the scenario YAML of a run) as an MCAP attachment."""
        with self._lock:
            self._check_open()
            payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
            self._writer.add_attachment(create_time=int(log_time_ns), log_time=int(log_time_ns),
                                        name=str(name), media_type=media_type, data=payload)

    def flush_chunk(self) -> None:
        """Write the chunk in progress to the file now (bounds what a crash can lose)."""
        with self._lock:
            if not self.closed:
                self._writer.flush()

    @property
    def file_size(self) -> int:
        """Bytes handed to the OS so far."""
        return self._sink.tell()

    # -- metadata ------------------------------------------------------------------------
    def metadata(self) -> Dict:
        """The ``rosbag2_bagfile_information`` mapping (rosbag2 BagMetadata, version 9)."""
        start = self._start_ns or 0
        duration = (self._end_ns - self._start_ns) if self._start_ns is not None else 0
        rel = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": info["type"],
                        "serialization_format": "cdr",
                        "offered_qos_profiles": (yaml.safe_load(info["qos"]) or [])
                        if info["qos"] else [],
                        "type_description_hash": info["hash"],
                    },
                    "message_count": self.counts[topic],
                }
                for topic, info in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel],
            "files": [{
                "path": rel,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": self.message_count,
            }],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def close(self) -> Path:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``. Idempotent."""
        with self._lock:
            if self.closed:
                return self.path
            info = self.metadata()
            try:
                self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump_yaml(info)})
                self._writer.finish()
                self._sink.fsync()
            finally:
                self._sink.close()
                self.closed = True
            tmp = self.path / "metadata.yaml.tmp"
            tmp.write_text(_dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
            os.replace(tmp, self.path / "metadata.yaml")
            return self.path

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"bag {str(self.path)!r} is already closed")

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_Rosbag2Dumper, sort_keys=False, default_flow_style=False)


# --------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------

_TRUNCATED_HINT = ("the recording was probably killed before it was closed. Recover its "
                   "complete chunks with `python -m eha_ftc_ros.bag.rosbag2_mcap recover "
                   "SRC DST` (eha_ftc_ros.bag.rosbag2_mcap.recover), or open it with "
                   "BagReader(path, allow_truncated=True)")


def _check_mcap_file(path: Path) -> bool:
    """True if complete, False if truncated (valid start, no footer); BagError otherwise."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            if size == 0:
                raise BagError(f"{str(path)!r} is empty: not an MCAP file")
            raise BagError(f"{str(path)!r} is not an MCAP file (bad magic bytes {head[:8]!r})")
        if size < 2 * len(MCAP_MAGIC) + 9 + 20:
            return False
        f.seek(-len(MCAP_MAGIC), io.SEEK_END)
        return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC


def _message_class(type_name: str):
    """Python class of ``pkg/msg/Type`` (imports ``pkg.msg``); BagError if unknown."""
    package, subfolder, name = _split_type_name(type_name)
    try:
        module = importlib.import_module(f"{package}.{subfolder}")
    except ImportError as err:
        raise BagError(f"unknown message type {type_name!r}: cannot import "
                       f"{package}.{subfolder} ({err})") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise BagError(f"unknown message type {type_name!r}: {package}.{subfolder} has no {name}")
    return cls


class _Scanned:
    """Schemas, channels and messages of the complete part of an MCAP file, in file order."""

    def __init__(self):
        self.header_ok = False
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.messages: List[Message] = []
        self.complete_chunks = 0
        self.stopped_reason = ""
        self.good_bytes = 0


def _scan_complete(path: Path) -> _Scanned:
    """Read every complete record of a possibly truncated file, stopping at the damage."""
    out = _Scanned()
    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=False)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                out.stopped_reason = "end of file"
                break
            except Exception as err:  # truncated / corrupt record: stop here
                out.stopped_reason = f"{type(err).__name__}: {err}" if str(err) else \
                    type(err).__name__
                break
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as err:
                    out.stopped_reason = f"damaged chunk ({type(err).__name__}: {err})"
                    break
                out.complete_chunks += 1
                for rec in inner:
                    _collect(out, rec)
            elif isinstance(record, (DataEnd, Footer)):
                out.stopped_reason = "end of data section"
                break
            else:
                _collect(out, record)
            out.good_bytes = f.tell()
    return out


def _collect(out: _Scanned, rec) -> None:
    if isinstance(rec, Schema):
        out.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        out.channels[rec.id] = rec
    elif isinstance(rec, Message):
        out.messages.append(rec)


class _File:
    """One .mcap file of a bag."""

    def __init__(self, path: Path, allow_truncated: bool):
        self.path = path
        self.complete = _check_mcap_file(path)
        self.scanned: Optional[_Scanned] = None
        self.summary = None
        if self.complete:
            from mcap.reader import SeekingReader
            try:
                with open(path, "rb") as f:
                    self.summary = SeekingReader(f).get_summary()
            except Exception as err:
                raise BagError(f"{str(path)!r} is a damaged MCAP file: cannot read its "
                               f"summary ({type(err).__name__}: {err})") from None
        elif not allow_truncated:
            raise BagError(f"{str(path)!r} is truncated (no MCAP footer/summary): "
                           + _TRUNCATED_HINT)
        if self.summary is None:
            self.scanned = _scan_complete(path)
        schemas = self.summary.schemas if self.summary else self.scanned.schemas
        channels = self.summary.channels if self.summary else self.scanned.channels
        self.channels: Dict[int, Channel] = dict(channels)
        self.schemas: Dict[int, Schema] = dict(schemas)

    def type_of(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""

    def counts(self) -> Dict[str, int]:
        counts = {c.topic: 0 for c in self.channels.values()}
        stats = self.summary.statistics if self.summary else None
        if stats is not None:
            for cid, n in stats.channel_message_counts.items():
                if cid in self.channels:
                    counts[self.channels[cid].topic] += n
        else:
            for msg in self._scanned_messages():
                counts[self.channels[msg.channel_id].topic] += 1
        return counts

    def _scanned_messages(self) -> List[Message]:
        if self.scanned is None:
            self.scanned = _scan_complete(self.path)
        return self.scanned.messages

    def iter(self, topics: Optional[set], start_ns, end_ns) -> Iterator[Tuple]:
        """(log_time, order, topic, type, data, publish_time) in log-time order."""
        if self.summary is not None and self.summary.chunk_indexes:
            from mcap.reader import SeekingReader
            try:
                with open(self.path, "rb") as f:
                    reader = SeekingReader(f, validate_crcs=True)
                    for i, (_schema, channel, msg) in enumerate(reader.iter_messages(
                            topics=sorted(topics) if topics is not None else None,
                            starting_at=start_ns, ending_before=end_ns,
                            log_time_order=True)):
                        yield (msg.log_time, i, channel.topic, self.type_of(channel),
                               msg.data, msg.publish_time)
            except BagError:
                raise
            except Exception as err:
                raise BagError(f"{str(self.path)!r} is corrupt: {type(err).__name__}: {err}") \
                    from None
            return
        msgs = []
        for i, msg in enumerate(self._scanned_messages()):
            channel = self.channels.get(msg.channel_id)
            if channel is None:
                continue
            if topics is not None and channel.topic not in topics:
                continue
            if start_ns is not None and msg.log_time < start_ns:
                continue
            if end_ns is not None and msg.log_time >= end_ns:
                continue
            msgs.append((msg.log_time, i, channel.topic, self.type_of(channel), msg.data,
                         msg.publish_time))
        msgs.sort(key=lambda m: (m[0], m[1]))
        yield from msgs


class BagReader:
    """Reads a rosbag2 MCAP bag: ``path`` is the bag directory or a ``.mcap`` file.

    Raises :class:`BagError` for a missing path, a file that is not MCAP, and a truncated
    file (unless ``allow_truncated``; then only its complete chunks are read).
    """

    def __init__(self, path: PathLike, *, allow_truncated: bool = False):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"no bag at {str(self.path)!r}: path does not exist")
        self.metadata: Optional[Dict] = None
        if self.path.is_dir():
            files = self._files_of_dir(self.path)
        else:
            files = [self.path]
        self._files = [_File(f, allow_truncated) for f in files]
        self._class_cache: Dict[str, type] = {}

    def _files_of_dir(self, directory: Path) -> List[Path]:
        meta_path = directory / "metadata.yaml"
        if meta_path.is_file():
            try:
                meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
                info = meta["rosbag2_bagfile_information"]
                rel = list(info["relative_file_paths"])
            except Exception as err:
                raise BagError(f"{str(meta_path)!r} is not a rosbag2 metadata file: "
                               f"{type(err).__name__}: {err}") from None
            if info.get("storage_identifier") != "mcap":
                raise BagError(f"bag {str(directory)!r} uses storage "
                               f"{info.get('storage_identifier')!r}, not mcap")
            self.metadata = info
            files = [directory / Path(r).name for r in rel]
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagError(f"bag {str(directory)!r} lists missing files {missing}")
            return files
        files = sorted(directory.glob("*.mcap"))
        if not files:
            raise BagError(f"{str(directory)!r} is not a bag: no metadata.yaml and no .mcap file")
        return files

    @property
    def files(self) -> List[Path]:
        return [f.path for f in self._files]

    @property
    def complete(self) -> bool:
        """False if any file is truncated (opened with ``allow_truncated``)."""
        return all(f.complete for f in self._files)

    def topics(self) -> Dict[str, str]:
        """topic -> type name (``pkg/msg/Type``)."""
        out: Dict[str, str] = {}
        for f in self._files:
            for channel in f.channels.values():
                out.setdefault(channel.topic, f.type_of(channel))
        return out

    def counts(self) -> Dict[str, int]:
        """topic -> number of messages."""
        out: Dict[str, int] = {}
        for f in self._files:
            for topic, n in f.counts().items():
                out[topic] = out.get(topic, 0) + n
        return out

    def channel_metadata(self, topic: str) -> Dict[str, str]:
        self._check_topics([topic])
        for f in self._files:
            for channel in f.channels.values():
                if channel.topic == topic:
                    return dict(channel.metadata)
        return {}

    def qos_profiles(self, topic: str) -> List[Dict]:
        """The offered QoS profiles recorded for ``topic`` (list of dicts)."""
        text = self.channel_metadata(topic).get("offered_qos_profiles", "")
        return (yaml.safe_load(text) or []) if text else []

    def schema(self, type_name: str) -> Tuple[str, str]:
        """(encoding, text) of the schema stored for ``type_name``."""
        for f in self._files:
            for schema in f.schemas.values():
                if schema.name == type_name:
                    return schema.encoding, schema.data.decode("utf-8")
        raise BagError(f"type {type_name!r} is not in the bag (types: "
                       f"{sorted(set(self.topics().values()))})")

    def _check_topics(self, topics) -> Optional[set]:
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics)
        known = self.topics()
        missing = sorted(wanted - set(known))
        if missing:
            raise BagError(f"topic(s) {missing} not in the bag {str(self.path)!r}; "
                           f"it has {sorted(known)}")
        return wanted

    def messages(self, topics: Union[str, Iterable[str], None] = None,
                 start_ns: Optional[int] = None,
                 end_ns: Optional[int] = None) -> Iterator[Tuple[str, str, int, bytes]]:
        """(topic, type_name, log_time_ns, serialized bytes) in log-time order.

        ``start_ns`` is inclusive, ``end_ns`` exclusive. Unknown topics raise at once.
        """
        items = self._iter(self._check_topics(topics), start_ns, end_ns)
        return ((i[2], i[3], i[0], i[4]) for i in items)

    def messages_with_publish_time(self, topics=None, start_ns=None, end_ns=None
                                   ) -> Iterator[Tuple[str, str, int, int, bytes]]:
        """(topic, type_name, log_time_ns, publish_time_ns, bytes) in log-time order."""
        items = self._iter(self._check_topics(topics), start_ns, end_ns)
        return ((i[2], i[3], i[0], i[5], i[4]) for i in items)

    def _iter(self, wanted: Optional[set], start_ns, end_ns):
        iters = [((t[0], n, t[1]) + t[2:] for t in f.iter(wanted, start_ns, end_ns))
                 for n, f in enumerate(self._files)]
        for item in heapq.merge(*iters, key=lambda t: (t[0], t[1], t[2])):
            yield (item[0],) + item[2:]

    def message_class(self, type_name: str):
        cls = self._class_cache.get(type_name)
        if cls is None:
            cls = self._class_cache[type_name] = _message_class(type_name)
        return cls

    def decoded(self, topics: Union[str, Iterable[str], None] = None,
                start_ns: Optional[int] = None,
                end_ns: Optional[int] = None) -> Iterator[Tuple[str, int, object]]:
        """(topic, log_time_ns, ROS message) in log-time order (needs rclpy + msg packages).

        Unknown topics and types without an importable Python module raise at once.
        """
        from rclpy.serialization import deserialize_message
        wanted = self._check_topics(topics)
        types = {t: ty for t, ty in self.topics().items() if wanted is None or t in wanted}
        classes = {ty: self.message_class(ty) for ty in set(types.values())}

        def gen():
            for topic, type_name, log_time, data in self.messages(wanted, start_ns, end_ns):
                try:
                    msg = deserialize_message(data, classes[type_name])
                except Exception as err:
                    raise BagError(f"cannot deserialize a {type_name} message on {topic} at "
                                   f"{log_time}: {err}") from None
                yield topic, log_time, msg
        return gen()

    def attachments(self) -> Dict[str, bytes]:
        """name -> data of the MCAP attachments of every file (complete files only)."""
        from mcap.reader import SeekingReader
        out: Dict[str, bytes] = {}
        for f in self._files:
            if not f.complete:
                continue
            try:
                with open(f.path, "rb") as fh:
                    for att in SeekingReader(fh).iter_attachments():
                        out[att.name] = bytes(att.data)
            except Exception as err:
                raise BagError(f"{str(f.path)!r}: cannot read its attachments "
                               f"({type(err).__name__}: {err})") from None
        return out

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        pass


# --------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------

def _mcap_files(src: Path) -> List[Path]:
    if not src.exists():
        raise BagError(f"no bag at {str(src)!r}: path does not exist")
    if src.is_dir():
        files = sorted(src.glob("*.mcap"))
        if not files:
            raise BagError(f"{str(src)!r} holds no .mcap file to recover")
        return files
    return [src]


def recover(src: PathLike, dst: PathLike, *, compression: str = "zstd",
            chunk_size: int = DEFAULT_CHUNK_SIZE) -> Dict:
    """Write a valid bag ``dst`` from the complete part of a crashed recording ``src``.

    ``src`` is the crashed bag directory (every ``*.mcap`` in it) or one ``.mcap`` file;
    ``dst`` is a new bag directory (must not exist). The recording is read sequentially,
    without its (missing) summary, chunk by chunk; it stops at the first truncated or
    damaged record. All messages of the complete chunks are written, with their original
    schemas, channel metadata (QoS, type hash) and log/publish times.

    Returns a report: ``{"messages": n, "counts": {topic: n}, "complete_chunks": n,
    "stopped": reason, "path": dst}``.

    From a shell: ``python -m eha_ftc_ros.bag.rosbag2_mcap recover SRC DST``.
    """
    files = _mcap_files(Path(src))
    for f in files:
        _check_mcap_file(f)  # raises BagError if it is not MCAP at all
    writer = BagWriter(dst, compression=compression, chunk_size=chunk_size)
    report = {"messages": 0, "complete_chunks": 0, "stopped": [], "path": str(writer.path)}
    try:
        for f in files:
            scanned = _scan_complete(f)
            report["complete_chunks"] += scanned.complete_chunks
            report["stopped"].append(f"{f.name}: {scanned.stopped_reason}")
            for channel in sorted(scanned.channels.values(), key=lambda c: c.id):
                schema = scanned.schemas.get(channel.schema_id)
                if schema is None or channel.topic in writer._channels:
                    continue
                writer.add_topic(
                    channel.topic, schema.name, channel.metadata.get("offered_qos_profiles", ""),
                    type_description_hash=channel.metadata.get("topic_type_hash", ""),
                    schema_text=schema.data, schema_encoding=schema.encoding)
            for msg in scanned.messages:
                channel = scanned.channels.get(msg.channel_id)
                if channel is None or channel.topic not in writer._channels:
                    continue
                writer.write(channel.topic, msg.data, msg.log_time, msg.publish_time,
                             msg.sequence)
    finally:
        writer.close()
    report["messages"] = writer.message_count
    report["counts"] = dict(writer.counts)
    return report


def copy_bag(src: PathLike, dst: PathLike, topics: Optional[Iterable[str]] = None, *,
             compression: str = "zstd", chunk_size: int = 4 * DEFAULT_CHUNK_SIZE,
             custom_data: Optional[Dict] = None) -> Dict[str, int]:
    """Copy the bag ``src`` to the new bag ``dst``, optionally only ``topics``, re-chunked
    (larger chunks compress better), with schemas, QoS metadata, times and attachments.
    Returns the per-topic counts written."""
    reader = BagReader(src)
    wanted = reader._check_topics(list(topics)) if topics is not None else None
    cd = dict((reader.metadata or {}).get("custom_data") or {})
    cd.update(custom_data or {})
    types = reader.topics()
    writer = BagWriter(dst, compression=compression, chunk_size=chunk_size, custom_data=cd)
    try:
        for name, data in reader.attachments().items():
            writer.add_attachment(name, data)
        for topic, type_name in types.items():
            if wanted is not None and topic not in wanted:
                continue
            meta = reader.channel_metadata(topic)
            encoding, text = reader.schema(type_name)
            writer.add_topic(topic, type_name, meta.get("offered_qos_profiles", ""),
                             type_description_hash=meta.get("topic_type_hash", ""),
                             schema_text=text, schema_encoding=encoding)
        for topic, _type, log_ns, pub_ns, data in reader.messages_with_publish_time(wanted):
            writer.write(topic, data, log_ns, pub_ns)
    finally:
        writer.close()
    return dict(writer.counts)


# --------------------------------------------------------------------------------------
# Command line: info / recover
# --------------------------------------------------------------------------------------

def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eha_ftc_ros.bag.rosbag2_mcap",
                                     description="Inspect or recover rosbag2 MCAP bags.")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_info = sub.add_parser("info", help="topics, types and message counts of a bag")
    p_info.add_argument("path")
    p_rec = sub.add_parser("recover", help="rebuild a valid bag from a crashed recording")
    p_rec.add_argument("src")
    p_rec.add_argument("dst")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "info":
            reader = BagReader(args.path)
            counts = reader.counts()
            for topic, type_name in sorted(reader.topics().items()):
                print(f"{topic}  {type_name}  {counts.get(topic, 0)}")
        else:
            report = recover(args.src, args.dst)
            print(f"recovered {report['messages']} messages from "
                  f"{report['complete_chunks']} complete chunks into {report['path']}")
            for topic, n in sorted(report["counts"].items()):
                print(f"  {topic}: {n}")
    except BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
