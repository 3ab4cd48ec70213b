"""Recovering a bag after a crash, and the bag command line (``info`` / ``recover``).

A recording that was killed (SIGKILL, power loss of the process, OOM) has no MCAP footer or
summary and no ``metadata.yaml``. Every chunk that reached the file before the kill is
intact. To turn it into a normal bag (the equivalent of ``ros2 bag reindex``)::

    bag recover bags/crashed_run bags/crashed_run_recovered
    bag info bags/run1
    # the same: ros2 run eha_ftc_ros bag ..., python -m eha_ftc_ros.bag.recover ...

or from Python ``recover("bags/crashed_run", "bags/crashed_run_recovered")``. The new bag
holds every message of every complete chunk, with the original schemas, QoS metadata and
timestamps, the attachments (run_scenario's scenario and config YAML: ``analyze`` needs nothing
else) and the bag's ``custom_data`` (from the early ``eha_ftc_ros.custom_data`` record, or the
source's ``metadata.yaml`` / ``rosbag2`` record when it has one); the messages that were still buffered in memory when the process died (at most
one chunk, or one ``flush_chunk()`` period of the recorder) are lost.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import Dict, Optional, Sequence, Union

from .errors import BagError
from .reader import BagReader, _check_mcap_file, _scan_complete, mcap_files
from .writer import CUSTOM_DATA_RECORD, DEFAULT_CHUNK_SIZE, BagWriter
from ..cli.options import Parser, pipe_safe

__all__ = ["main", "recover"]

PathLike = Union[str, "os.PathLike[str]"]


def recover(src: PathLike, dst: PathLike, *, compression: str = "zstd",
            chunk_size: int = DEFAULT_CHUNK_SIZE) -> Dict:
    """Write a valid bag ``dst`` from the complete part of a crashed recording ``src``.

    ``src`` is the crashed bag directory (every ``*.mcap`` in it) or one ``.mcap`` file;
    ``dst`` is a new bag directory (must not exist). The recording is read sequentially,
    without its (missing) summary, chunk by chunk; it stops at the first truncated or
    damaged record. All messages of the complete chunks are written, with their original
    schemas, channel metadata (QoS, type hash) and log/publish times. A damaged chunk whose
    record length is intact (a bad sector, bit flips: its CRC or decompression fails) is skipped
    and named in ``damaged_chunks``; the chunks after it are recovered.

    Returns a report: ``{"messages": n, "counts": {topic: n}, "complete_chunks": n,
    "damaged_chunks": [where and why], "stopped": reason, "path": dst}``.

    From a shell: ``bag recover SRC DST``.
    """
    files = mcap_files(src)
    for f in files:
        _check_mcap_file(f)  # raises BagError if it is not MCAP at all
    made = Path(os.path.abspath(dst))  # the first directory of dst that does not exist yet: what we create
    while not made.parent.exists():
        made = made.parent
    if Path(dst).exists():  # before the scan (BagWriter says the same)
        raise BagError(f"refusing to overwrite existing path {str(dst)!r}: choose a new bag directory")
    scans = [(f, _scan_complete(f)) for f in files]
    writer = BagWriter(dst, compression=compression, chunk_size=chunk_size,  # refuses an existing dst
                       custom_data=_custom_data(src, scans))
    report = {"messages": 0, "complete_chunks": 0, "damaged_chunks": [], "stopped": [],
              "path": str(writer.path)}
    ok = False
    try:
        seen_attachments = set()  # first, as the recorder writes them: a cut copy keeps them too
        for att in (a for _f, sc in scans for a in sc.attachments):
            if att.name not in seen_attachments:  # a split bag repeats them in every file: once
                seen_attachments.add(att.name)
                writer.add_attachment(att.name, att.data, att.media_type, att.log_time)
        for f, scanned in scans:
            report["complete_chunks"] += scanned.complete_chunks
            report["damaged_chunks"] += [f"{f.name}: {d}" for d in scanned.damaged_chunks]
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
        if writer.message_count == 0:  # an empty bag would look like a recovered one
            raise BagError(f"nothing to recover from {str(src)!r}: no complete chunk with messages "
                           f"({'; '.join(report['stopped'] + report['damaged_chunks'])}); no bag written")
        writer.close()  # here, not only in finally: a write the background worker failed surfaces here
        ok = True
    except BagError:
        if writer.failed:  # a full disk / I/O error: the writer's "closed it as a readable bag" is removed below
            need = sum(f.stat().st_size for f in files)
            raise BagError(f"cannot write the recovered bag {str(dst)!r}: {writer.failed}; removed it, "
                           f"nothing written (the recording is {need / 1e6:.1f} MB)") from None
        raise
    finally:
        if not ok:
            try:
                writer.close()
            except BagError:
                pass  # dst did not exist before (BagWriter refuses it): leave nothing half-written
            shutil.rmtree(made, ignore_errors=True)
    report["messages"] = writer.message_count
    report["counts"] = dict(writer.counts)
    return report


def _custom_data(src: PathLike, scans) -> Dict[str, str]:
    """The custom_data of the bag being recovered: its metadata.yaml's (a closed bag), else the
    rosbag2 record's (a file cut after it), else the early record the writer puts at the start."""
    meta = Path(src) / "metadata.yaml"
    if Path(src).is_dir() and meta.is_file():
        try:
            import yaml
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            return dict(info.get("custom_data") or {})
        except Exception:  # noqa: BLE001 -- a damaged metadata.yaml: the records below
            pass
    out: Dict[str, str] = {}
    for _f, scanned in scans:
        rosbag2 = scanned.metadata.get("rosbag2", {}).get("serialized_metadata")
        if rosbag2:
            try:
                import yaml
                info = yaml.safe_load(rosbag2)
                info = info.get("rosbag2_bagfile_information", info)
                return dict(info.get("custom_data") or {})
            except Exception:  # noqa: BLE001
                pass
        for k, v in scanned.metadata.get(CUSTOM_DATA_RECORD, {}).items():
            out.setdefault(k, v)
    return out


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = Parser(prog="bag",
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
            span = reader.time_range()
            print(f"bag: {args.path}  files: {len(reader.files)}  messages: {sum(counts.values())}  "
                  + (f"duration: {(span[1] - span[0]) * 1e-9:.3f} s (log time {span[0] * 1e-9:.3f} .. "
                     f"{span[1] * 1e-9:.3f} s)" if span else "duration: - (no messages)"))
            for topic, type_name in sorted(reader.topics().items()):
                print(f"{topic}  {type_name}  {counts.get(topic, 0)}")
        else:
            report = recover(args.src, args.dst)
            print(f"recovered {report['messages']} messages from "
                  f"{report['complete_chunks']} complete chunks into {report['path']}")
            for d in report["damaged_chunks"]:  # skipped: their messages are not in the new bag
                print(f"bag: warning: skipped a damaged chunk, its messages are lost: {d}", file=sys.stderr)
            for topic, n in sorted(report["counts"].items()):
                print(f"  {topic}: {n}")
    except BagError as err:  # bad input (missing, empty, truncated, foreign bag; dst in the way): 2
        print(f"bag: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: one line; recover() removed its half-written destination
        print("bag: interrupted" + (f", {args.dst} not written" if args.cmd == "recover" else ""), file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
