"""Writing a rosbag2 MCAP bag: the layout ``ros2 bag record -s mcap -o NAME`` produces on Jazzy.

::

    NAME/
      metadata.yaml      rosbag2 BagMetadata, version 9
      NAME_0.mcap        profile "ros2", message encoding "cdr", schemas "ros2msg"

Channel metadata: ``offered_qos_profiles`` (:mod:`.qos`) and ``topic_type_hash``
(``RIHS01_...``, read from the installed ``Type.json``). On close, an MCAP metadata record
``rosbag2`` with ``serialized_metadata`` (the same BagMetadata as ``metadata.yaml``), as
``MCAPStorage::update_metadata`` writes it. At the start, the bag's ``custom_data`` (if any) as a
metadata record ``eha_ftc_ros.custom_data`` too: it reaches the file with the first chunk, so
:mod:`.recover` gives a killed recording's custom_data back (``run``, ``ftc_enabled``, ``mode``
of a run_scenario bag). Chunked (zstd by default), with message
indexes, chunk indexes, statistics and summary offsets (``mcap.writer.Writer``'s defaults).
Every byte reaches the OS at once, so a killed writer leaves its complete chunks readable
(:mod:`.recover`).
"""

from __future__ import annotations

import errno
import os
import queue
import struct
import threading
import zlib
from pathlib import Path
from typing import Dict, Optional, Union

import yaml
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from .errors import BagError
from .qos import dump_yaml, qos_profiles_to_yaml
from .schema import _split_type_name, message_definition
from .schema import type_description_hash as _type_hash

__all__ = ["BagWriter", "CUSTOM_DATA_RECORD", "DEFAULT_CHUNK_SIZE"]

LIBRARY = "eha_ftc_ros.bag.rosbag2_mcap 0.1.0"  # unchanged by the split: bags stay byte-compatible
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: a file of chunk_size + RESERVE_EXTRA bytes kept in the bag directory while recording and
#: deleted first on a full disk, so the bag can still be closed (chunk, summary, metadata.yaml)
RESERVE_NAME = ".space_reserve"
RESERVE_EXTRA = 256 * 1024
#: name of the MCAP metadata record that carries the bag's custom_data from the start
CUSTOM_DATA_RECORD = "eha_ftc_ros.custom_data"

PathLike = Union[str, "os.PathLike[str]"]


class _UnbufferedSink:
    """File sink whose every write reaches the OS at once (survives SIGKILL of the writer).

    ``reserve``: a file deleted on the first full-disk error, after which the write is retried
    (and ``disk_full`` set), so the record in progress and the bag's summary still fit."""

    def __init__(self, path: Path, reserve: Optional[Path] = None):
        self._fd = os.open(str(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self.reserve = reserve
        self.disk_full: Optional[OSError] = None

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._fd, view)
            except OSError as err:
                if err.errno not in _DISK_FULL or not self.release_reserve():
                    raise
                self.disk_full = err
                continue
            view = view[n:]
            self._pos += n
        return len(data)

    def release_reserve(self) -> bool:
        """Delete the reserve file; False if there was none left."""
        if self.reserve is None:
            return False
        try:
            self.reserve.unlink()
        except FileNotFoundError:
            pass
        self.reserve = None
        return True

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def truncate(self, pos: int) -> None:
        """Cut the file back to ``pos`` bytes (drop a record a failed write left half done)."""
        os.ftruncate(self._fd, pos)
        os.lseek(self._fd, pos, os.SEEK_SET)
        self._pos = pos

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}


class _FastAppend:
    """Appends a Message record to the open chunk of a mcap ``Writer`` exactly as its
    ``add_message`` does (the same bytes, statistics and message index), with one
    ``struct.pack`` instead of a dataclass and seven RecordBuilder calls: mcap's per-message
    Python was most of the recorder's cost (~20 of ~28 us per message, measured here).

    It reaches into mcap 1.x internals (name-mangled ``_Writer__*``); :meth:`bind` returns
    None when they are not as expected (another mcap version, no chunking), and the writer
    then calls ``add_message``. The test suite compares both paths byte for byte.
    """

    HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish

    def __init__(self, writer: Writer, chunk_size: int):
        self.writer = writer
        self.worker: Optional[_ChunkWorker] = None
        self.stats = writer._Writer__statistics
        self.chunk = writer._Writer__chunk_builder
        self.finalize = writer._Writer__finalize_chunk
        self.chunk_size = int(chunk_size)

    @classmethod
    def bind(cls, writer: Writer, chunk_size: int) -> Optional["_FastAppend"]:
        try:
            fast = cls(writer, chunk_size)
            chunk, stats = fast.chunk, fast.stats
            ok = (chunk is not None and hasattr(chunk.record_writer, "_buffer")
                  and isinstance(chunk.message_indices, dict)
                  and all(hasattr(chunk, a) for a in ("num_messages", "message_start_time",
                                                       "message_end_time"))
                  and all(hasattr(stats, a) for a in ("message_count", "message_start_time",
                                                       "message_end_time",
                                                       "channel_message_counts")))
            return fast if ok else None
        except AttributeError:
            return None

    def detach(self) -> None:
        """Background finalize: from now on a full chunk is handed to a _ChunkWorker (its own
        thread compresses and writes it) and appending goes on into a fresh chunk builder."""
        self.worker = _ChunkWorker(self.writer)
        self.finalize = self._hand_off

    def _hand_off(self) -> None:
        rb = self.writer._Writer__record_builder
        if rb.count:  # records mcap keeps outside chunks (an attachment): into the file first, in order
            self.worker.sync()
            self.writer._Writer__flush()
        full = self.chunk
        fresh = type(full)()
        self.writer._Writer__chunk_builder = self.chunk = fresh
        self.worker.submit(full)

    def __call__(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                 sequence: int) -> None:
        stats, chunk = self.stats, self.chunk
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        buf = chunk.record_writer._buffer
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        offset = buf.tell()
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        buf.write(self.HEADER.pack(0x05, 22 + len(data), channel_id, sequence, log_time,
                                   publish_time))
        buf.write(data)
        if offset + 31 + len(data) > self.chunk_size:
            self.finalize()


class _ChunkWorker:
    """Compresses and writes full chunks on a thread of its own, so that a recording node's
    executor never waits for zstd (1 MB: 3-5 ms quiet, up to 70 ms loaded; a realtime loop has
    1 ms per sample).  zstd, lz4, zlib.crc32 and os.write release the GIL: the work runs on
    the other core.  The records are mcap's own ``Writer.__finalize_chunk`` ones, in the same
    order (the fast-append test compares the files byte for byte).

    Only the worker writes to the file while a chunk is pending: every other write
    (BagWriter.add_topic, add_attachment, flush_chunk, close) calls :meth:`sync` first.  A
    write error is kept and raised by the next ``sync``/``check`` in the caller's thread."""

    def __init__(self, writer: Writer):
        self.w = writer
        self.q: "queue.Queue" = queue.Queue()
        self.error: Optional[BaseException] = None
        self.error_pos = 0
        self.raised_pos: Optional[int] = None
        self.thread = threading.Thread(target=self._run, name="bag-chunk-writer", daemon=True)
        self.thread.start()

    def submit(self, builder) -> None:
        self.check()
        self.q.put(builder)

    def check(self) -> None:
        """Raise the worker's write error (once), here, in the caller's thread; ``raised_pos``
        is then where the failed chunk began (the file is cut back there)."""
        if self.error is not None:
            err, self.error = self.error, None
            self.raised_pos = self.error_pos
            raise err

    def sync(self) -> None:
        """Wait until every handed-off chunk is in the file; raise its write error if any."""
        self.q.join()
        self.check()

    def stop(self) -> None:
        self.q.put(None)
        self.thread.join(timeout=30)

    def _run(self) -> None:
        while True:
            builder = self.q.get()
            try:
                if builder is None:
                    return
                if self.error is None:
                    self._finalize(builder)
            except BaseException as err:  # noqa: BLE001 - raised in the caller's thread by check()
                self.error = err
            finally:
                self.q.task_done()

    def _finalize(self, cb) -> None:
        w = self.w
        stream = w._Writer__stream
        self.error_pos = stream.tell()
        w._Writer__statistics.chunk_count += 1
        chunk_data = cb.end()
        comp = w._Writer__compression
        if comp == CompressionType.LZ4:
            import lz4.frame
            name, data = "lz4", lz4.frame.compress(chunk_data)
        elif comp == CompressionType.ZSTD:
            import zstandard
            name, data = "zstd", zstandard.compress(chunk_data)
        else:
            name, data = "", chunk_data
        chunk = Chunk(compression=name, data=data, message_start_time=cb.message_start_time,
                      message_end_time=cb.message_end_time,
                      uncompressed_crc=zlib.crc32(chunk_data) if w._Writer__enable_crcs else 0,
                      uncompressed_size=len(chunk_data))
        rb = type(w._Writer__record_builder)()
        start = stream.tell()
        chunk.write(rb)
        index = ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                           chunk_start_offset=start, chunk_length=rb.count, message_index_offsets={},
                           message_index_length=0, compression=chunk.compression, compressed_size=len(data),
                           uncompressed_size=chunk.uncompressed_size)
        index_start = start + rb.count
        mark = rb.count
        if w._Writer__index_types & IndexType.MESSAGE:
            for cid, mi in cb.message_indices.items():
                index.message_index_offsets[cid] = index_start + rb.count - mark
                mi.write(rb)
        index.message_index_length = rb.count - mark
        out = rb.end()
        if w._Writer__enable_data_crcs:
            w._Writer__data_section_crc = zlib.crc32(out, w._Writer__data_section_crc)
        stream.write(out)
        w._Writer__chunk_indices.append(index)


class BagWriter:
    """Writes a rosbag2 MCAP bag directory (``bag_dir/metadata.yaml`` + ``bag_dir/NAME_0.mcap``).

    ``compression``: "zstd" (default), "lz4" or "none" (MCAP chunk compression; the
    bag's ``compression_format`` stays '' as rosbag2 reports for storage-level compression).
    ``chunk_size``: uncompressed bytes per chunk before it is compressed and written.
    ``background`` (with the fast append): full chunks are compressed and written by a thread
    of their own (_ChunkWorker), so ``write`` never waits for compression.
    Thread-safe. Use as a context manager or call :meth:`close`.
    """

    def __init__(self, bag_dir: PathLike, compression: Optional[str] = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE, *, custom_data: Optional[Dict] = None,
                 ros_distro: Optional[str] = None, fast: bool = True, background: bool = True):
        self.path = Path(bag_dir)
        if self.path.exists():
            raise BagError(f"refusing to overwrite existing path {str(self.path)!r}: "
                           "choose a new bag directory")
        key = (compression or "none").lower()
        if key not in _COMPRESSION:
            raise BagError(f"unknown compression {compression!r}: use 'zstd', 'lz4' or 'none'")
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._reserve_path = self.path / RESERVE_NAME
        created = []  # directories made here, removed again if the bag cannot be started
        try:
            for d in reversed([self.path] + list(self.path.parents)):
                if not d.exists():
                    d.mkdir()
                    created.append(d)
            self._sink = _UnbufferedSink(self.mcap_path, self._reserve_path)
            try:
                # space to close the bag with on a full disk (freed first, see _fail)
                with open(self._reserve_path, "wb") as f:
                    f.write(b"\0" * (int(chunk_size) + RESERVE_EXTRA))
                self._writer = Writer(self._sink, chunk_size=int(chunk_size),
                                      compression=_COMPRESSION[key])
                self._writer.start(profile="ros2", library=LIBRARY)
                self._append = _FastAppend.bind(self._writer, int(chunk_size)) \
                    if fast else None
                if self._append is not None and background:
                    self._append.detach()
            except BaseException:
                self._sink.close()
                raise
        except OSError as err:
            for f in (self.mcap_path, self._reserve_path):
                try:
                    f.unlink()
                except OSError:
                    pass
            for d in reversed(created):
                try:
                    d.rmdir()
                except OSError:
                    pass
            where = "" if err.filename in (None, str(self.path)) else f" ({err.filename!r})"
            raise BagError(f"cannot create bag {str(self.path)!r}: "
                           f"{err.strerror or err}{where}") from None
        self.failed = ""  # why writing stopped early (disk full, I/O error), '' if it did not
        self._created = created  # removed again by discard()
        self._lock = threading.RLock()
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._topics: Dict[str, Dict] = {}  # topic -> {type, qos_yaml, hash}
        self.counts: Dict[str, int] = {}
        self.bytes_written = 0
        self.message_count = 0
        self._start_ns: Optional[int] = None
        self._end_ns: Optional[int] = None
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.ros_distro = ros_distro or ROS_DISTRO
        self.closed = False
        if self.custom_data:  # early, for recover: the rosbag2 record and metadata.yaml come at close
            self._guarded(self._writer.add_metadata, CUSTOM_DATA_RECORD, dict(self.custom_data))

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
            self._sync()  # schema and channel go into the open chunk, which may be finalized here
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
                type_description_hash = _type_hash(type_name)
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
                schema_id = self._guarded(self._writer.register_schema, name=type_name,
                                          encoding=encoding, data=data)
                self._schemas[type_name] = schema_id
            channel_id = self._guarded(
                self._writer.register_channel, topic=topic, message_encoding="cdr", schema_id=schema_id,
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
            # counted first: after a failed write the message is in the chunk _fail() writes
            self.counts[topic] += 1
            self.message_count += 1
            self.bytes_written += len(data)
            if self._start_ns is None or log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            if self._end_ns is None or log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
            sequence = int(sequence) & 0xFFFFFFFF
            if self._append is None:
                self._guarded(self._writer.add_message, channel_id=channel_id,
                              log_time=log_time_ns, data=data, publish_time=publish,
                              sequence=sequence)
                return
            pos = self._sink._pos
            try:
                self._append(channel_id, log_time_ns, data, publish, sequence)
            except OSError as err:
                worker = self._append.worker
                self._write_failed(err, worker.raised_pos if worker is not None and worker.raised_pos is not None
                                   else pos)
            if self._sink.disk_full is not None:
                self._close_full()

    def add_attachment(self, name: str, data: Union[bytes, str],
                       media_type: str = "application/x-yaml",
                       log_time_ns: int = 0) -> None:
        """Store a file (e.g. the scenario YAML of a run) as an MCAP attachment."""
        with self._lock:
            self._check_open()
            self._sync()
            payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
            self._guarded(self._writer.add_attachment, create_time=int(log_time_ns),
                          log_time=int(log_time_ns), name=str(name), media_type=media_type,
                          data=payload)

    def flush_chunk(self, wait: bool = True) -> None:
        """Write the chunk in progress to the file now (bounds what a crash can lose).
        With the background worker, ``wait=False`` only hands the chunk to it (the caller
        never compresses: a recorder's periodic flush must not stall its executor)."""
        with self._lock:
            if self.closed:
                return
            if self._append is not None and self._append.worker is not None:
                if self._append.chunk.num_messages:
                    pos = self._sink.tell()
                    try:
                        self._append.finalize()      # the hand-off
                    except OSError as err:
                        w = self._append.worker
                        self._write_failed(err, w.raised_pos if w.raised_pos is not None else pos)
                if wait:
                    self._sync()
                    if self._writer._Writer__record_builder.count:  # records outside chunks
                        self._guarded(self._writer._Writer__flush)
                return
            self._guarded(self._writer.flush)

    def _sync(self) -> None:
        """Every handed-off chunk is in the file (before anything else writes to it)."""
        worker = self._append.worker if self._append is not None else None
        if worker is not None:
            pos = self._sink.tell()
            try:
                worker.sync()
            except OSError as err:
                self._write_failed(err, worker.raised_pos if worker.raised_pos is not None else pos)

    def _guarded(self, fn, *args, **kwargs):
        """Call a mcap Writer method; when the disk fills up, close the bag with what it has
        (the sink's reserve makes room for that) and raise BagError saying so. Any other
        OSError leaves the file cut after its last complete record (recoverable)."""
        pos = self._sink.tell()
        try:
            result = fn(*args, **kwargs)
        except OSError as err:
            self._write_failed(err, pos)
        if self._sink.disk_full is not None and not self.closed and fn != self._finish_file:
            self._close_full()
        return result

    def _write_failed(self, err: OSError, pos: int) -> None:
        """Cut the file after its last complete record, close it, raise BagError."""
        cause = err.strerror or str(err)
        self.failed = cause
        try:
            self._sink.truncate(pos)
        except OSError:
            pass
        self._sink.close()
        self.closed = True
        raise BagError(f"writing {str(self.mcap_path)!r} failed: {cause}; its complete "
                       "chunks are recoverable: bag recover "
                       f"{self.path} NEW_BAG") from None

    def _close_full(self) -> None:
        """The disk filled up (the reserve took the write): close the bag, raise BagError."""
        full = self._sink.disk_full
        self.failed = full.strerror or str(full)
        try:
            self._guarded(self._finish_file)
        finally:
            self._sink.close()
            self.closed = True
        raise BagError(f"writing {str(self.mcap_path)!r} failed: {self.failed}; closed it as "
                       f"a readable bag with {self.message_count} messages (nothing more "
                       "is recorded)")

    def _release_reserve(self) -> None:
        self._sink.release_reserve()

    def _finish_file(self) -> None:
        """Summary, footer, fsync and ``metadata.yaml`` (the file must be open)."""
        self._sync()
        info = self.metadata()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(info)})
        self._writer.finish()
        self._sink.fsync()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")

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
            try:
                self._release_reserve()
                self._guarded(self._finish_file)
            finally:
                if not self.closed:
                    self._sink.close()
                    self.closed = True
                self._stop_worker()
            return self.path

    def discard(self) -> None:
        """Close the bag and remove it again: its files and the directories this writer made (a
        start-up error after the bag was opened leaves nothing behind, so the same command can be
        run again once it is fixed).  Files someone else put there are left alone."""
        self.close()
        for name in (self.mcap_path.name, "metadata.yaml", "metadata.yaml.tmp", RESERVE_NAME):
            try:
                (self.path / name).unlink()
            except OSError:
                pass
        for d in reversed(self._created):
            try:
                d.rmdir()
            except OSError:
                pass

    def _stop_worker(self) -> None:
        worker = self._append.worker if self._append is not None else None
        if worker is not None and worker.thread.is_alive():
            worker.stop()

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"bag {str(self.path)!r} is already closed")

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
