"""Reading a rosbag2 MCAP bag (a bag directory or one ``.mcap`` file), complete or truncated.

Messages come as named records, in log-time order: :class:`BagMessage` (``topic``,
``type_name``, ``log_time_ns``, ``data``), :class:`TimedBagMessage` (with
``publish_time_ns``) and :class:`DecodedMessage` (``topic``, ``log_time_ns``, ``msg``). They
are NamedTuples, so ``for topic, type_name, log_ns, data in reader.messages()`` still works.

A file without MCAP footer (a recorder killed by SIGKILL) is refused with a
:class:`BagError` that says so and names the recover command; ``allow_truncated=True``
reads its complete chunks.
"""

from __future__ import annotations

import heapq
import io
import os
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, NamedTuple, Optional, Tuple, Union

import yaml
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .errors import BagError
from .schema import message_class as _message_class

__all__ = ["BagMessage", "BagReader", "DecodedMessage", "TimedBagMessage", "mcap_files",
           "truncated_hint"]

MCAP_MAGIC = b"\x89MCAP0\r\n"

PathLike = Union[str, "os.PathLike[str]"]


class BagMessage(NamedTuple):
    """One recorded message: serialized CDR ``data`` of ``type_name`` on ``topic``."""
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


class TimedBagMessage(NamedTuple):
    """A recorded message with its DDS publish (source) time as well."""
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


class DecodedMessage(NamedTuple):
    """A recorded message deserialized into its ROS message class."""
    topic: str
    log_time_ns: int
    msg: object


def truncated_hint(bag) -> str:
    """What to do with the unfinalised bag ``bag`` (a killed recorder's): the recover command."""
    bag = Path(bag)
    new = bag.with_name(bag.stem + "_recovered") if bag.suffix == ".mcap" else \
        bag.with_name(bag.name + "_recovered")
    return (f"the recording was killed before it was closed: recover its complete chunks "
            f"with `bag recover {bag} {new}` (ros2 run eha_ftc_ros bag recover ...), then use "
            f"{new}")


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


def mcap_files(path: PathLike) -> List[Path]:
    """The ``.mcap`` files of a bag directory (or ``[path]`` for a file); BagError if none."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {str(path)!r}: path does not exist")
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise BagError(f"{str(path)!r} holds no .mcap file")
        return files
    return [path]


class _Scanned:
    """Schemas, channels and messages of the complete part of an MCAP file, in file order."""

    def __init__(self):
        self.header_ok = False
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.messages: List[Message] = []
        self.attachments: List[Attachment] = []  # the scenario / config YAML of a run_scenario bag
        self.metadata: Dict[str, Dict[str, str]] = {}  # MCAP metadata records: name -> dict
        self.complete_chunks = 0
        self.damaged_chunks: List[str] = []  # "offset N: why" of chunks skipped (their framing intact)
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
                    # its length was intact (the reader is past it): skip it, read the chunks after it
                    out.damaged_chunks.append(f"chunk ending at byte {f.tell()}: {type(err).__name__}: {err}")
                    out.good_bytes = f.tell()
                    continue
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
    elif isinstance(rec, Attachment):
        out.attachments.append(rec)
    elif isinstance(rec, Metadata):
        out.metadata[rec.name] = dict(rec.metadata)


class _File:
    """One .mcap file of a bag."""

    def __init__(self, path: Path, allow_truncated: bool, bag: Optional[Path] = None):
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
                           + truncated_hint(bag or path))
        if self.summary is None:
            self.scanned = _scan_complete(path)
        schemas = self.summary.schemas if self.summary else self.scanned.schemas
        channels = self.summary.channels if self.summary else self.scanned.channels
        self.channels: Dict[int, Channel] = dict(channels)
        self.schemas: Dict[int, Schema] = dict(schemas)

    def type_of(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""

    def time_range(self) -> Optional[Tuple[int, int]]:
        """(first, last) log time in ns of the file's messages; None if it holds none."""
        stats = self.summary.statistics if self.summary else None
        if stats is not None:
            return (stats.message_start_time, stats.message_end_time) if stats.message_count else None
        times = [m.log_time for m in self._scanned_messages()]
        return (min(times), max(times)) if times else None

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

    def iter(self, topics: Optional[set], start_ns, end_ns, ordered: bool = True
             ) -> Iterator[Tuple]:
        """(log_time, order, topic, type, data, publish_time) in log-time order (file order
        if not ``ordered``)."""
        if self.summary is not None and self.summary.chunk_indexes:
            from mcap.reader import SeekingReader
            try:
                with open(self.path, "rb") as f:
                    reader = SeekingReader(f, validate_crcs=True)
                    for i, (_schema, channel, msg) in enumerate(reader.iter_messages(
                            topics=sorted(topics) if topics is not None else None,
                            starting_at=start_ns, ending_before=end_ns,
                            log_time_order=ordered)):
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
        if ordered:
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
        self._files = [_File(f, allow_truncated, self.path) for f in files]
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

    def time_range(self) -> Optional[Tuple[int, int]]:
        """(first, last) log time in ns over all files; None for a bag without messages."""
        ranges = [r for r in (f.time_range() for f in self._files) if r is not None]
        if not ranges:
            return None
        return min(r[0] for r in ranges), max(r[1] for r in ranges)

    def channel_metadata(self, topic: str) -> Dict[str, str]:
        self.check_topics([topic])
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

    def check_topics(self, topics) -> Optional[set]:
        """The set of ``topics`` (a name or names; None = all), BagError if one is absent."""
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
                 end_ns: Optional[int] = None, *, ordered: bool = True) -> Iterator[BagMessage]:
        """:class:`BagMessage` (topic, type_name, log_time_ns, data) in log-time order.

        ``start_ns`` is inclusive, ``end_ns`` exclusive. Unknown topics raise at once.
        ``ordered=False``: in file order instead, for consumers that key messages by their
        own stamps (several times faster: mcap's log-time merge is pure Python).
        """
        items = self._iter(self.check_topics(topics), start_ns, end_ns, ordered)
        return (BagMessage(i[2], i[3], i[0], i[4]) for i in items)

    def messages_with_publish_time(self, topics=None, start_ns=None, end_ns=None, *,
                                   ordered: bool = True) -> Iterator[TimedBagMessage]:
        """:class:`TimedBagMessage` (topic, type_name, log_time_ns, publish_time_ns, data)
        in log-time order (file order if not ``ordered``)."""
        items = self._iter(self.check_topics(topics), start_ns, end_ns, ordered)
        return (TimedBagMessage(i[2], i[3], i[0], i[5], i[4]) for i in items)

    def _iter(self, wanted: Optional[set], start_ns, end_ns, ordered: bool = True):
        if not ordered:
            for f in self._files:
                yield from f.iter(wanted, start_ns, end_ns, ordered=False)
            return
        iters = [((t[0], n, t[1]) + t[2:] for t in f.iter(wanted, start_ns, end_ns))
                 for n, f in enumerate(self._files)]
        for item in heapq.merge(*iters, key=lambda t: (t[0], t[1], t[2])):
            yield (item[0],) + item[2:]

    _check_topics = check_topics  # the name before the split

    def message_class(self, type_name: str):
        """The Python message class of ``type_name`` (cached); BagError if not importable."""
        cls = self._class_cache.get(type_name)
        if cls is None:
            cls = self._class_cache[type_name] = _message_class(type_name)
        return cls

    def decoded(self, topics: Union[str, Iterable[str], None] = None,
                start_ns: Optional[int] = None,
                end_ns: Optional[int] = None, *, ordered: bool = True
                ) -> Iterator[DecodedMessage]:
        """:class:`DecodedMessage` (topic, log_time_ns, msg) in log-time order (needs rclpy
        and the message packages).

        Unknown topics and types without an importable Python module raise at once.
        """
        from rclpy.serialization import deserialize_message
        wanted = self.check_topics(topics)
        types = {t: ty for t, ty in self.topics().items() if wanted is None or t in wanted}
        classes = {ty: self.message_class(ty) for ty in set(types.values())}

        def gen():
            for topic, type_name, log_time, data in self.messages(wanted, start_ns, end_ns,
                                                                  ordered=ordered):
                try:
                    msg = deserialize_message(data, classes[type_name])
                except Exception as err:
                    # Ctrl-C while rclpy's C++ deserializer calls back into Python comes out of
                    # pybind as TypeError 'Unable to convert function return value' caused by the
                    # KeyboardInterrupt: it is an interrupt, not a damaged message
                    if isinstance(err.__cause__, KeyboardInterrupt) or isinstance(err.__context__, KeyboardInterrupt):
                        raise KeyboardInterrupt from None
                    raise BagError(f"cannot deserialize a {type_name} message on {topic} at "
                                   f"{log_time}: {err}") from None
                yield DecodedMessage(topic, log_time, msg)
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


