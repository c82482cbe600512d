"""Recover a rosbag2 (MCAP) recording whose writer was killed (``scripts/mm recover BAG_DIR``).

A recorder killed with SIGKILL (or by a power cut) leaves an MCAP file without its summary
section, footer and closing magic, and no ``metadata.yaml``: rosbags and ``ros2 bag`` refuse it.
The recorder (:mod:`mm_bringup.recorder`) closes and flushes an MCAP chunk every
``chunk_kib`` KiB or ``flush_period_s`` seconds, so every chunk but the one being filled is
already on disk. This module reads the file front to back with the ``mcap`` library's streaming
(non-seeking) :class:`mcap.stream_reader.StreamReader`, keeps every complete chunk (schemas,
channels and messages), stops at the first truncated record, and writes a new, readable bag.

Where the recovered bag goes: a *new* directory, ``BAG_DIR.recovered`` by default (``--out``
to choose). The broken recording is never modified, so a failed recovery loses nothing and it
can be retried or inspected with other tools.

This module imports no rclpy: it runs anywhere rosbags and mcap are installed.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from mm_bringup.mcapbag import BagError, McapBagWriter

__all__ = [
    "BagError",
    "RecoveryReport",
    "add_arguments",
    "default_recovered_path",
    "recover_bag",
    "run",
]


@dataclass
class RecoveryReport:
    """What a recovery found and wrote.

    Attributes:
        source: The broken ``.mcap`` file read.
        output: The recovered bag directory written.
        chunks: Complete chunks recovered.
        messages: Messages written, per topic.
        truncated: True if the file ended inside a record (the expected case after SIGKILL).
        skipped_topics: Topics seen without a usable schema (not written).
    """

    source: Path
    output: Path
    chunks: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    truncated: bool = False
    skipped_topics: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        """Messages written over all topics."""
        return sum(self.messages.values())


def default_recovered_path(bag_dir: Path) -> Path:
    """The directory ``recover_bag`` writes to when no output is given: ``BAG_DIR.recovered``."""
    bag_dir = Path(bag_dir)
    return bag_dir.with_name(bag_dir.name + ".recovered")


def _find_mcap(bag: Path) -> Path:
    if bag.is_file():
        if bag.suffix != ".mcap":
            raise BagError(f"{bag}: not an .mcap file")
        return bag
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag directory or .mcap file")
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: bag directory holds no .mcap file")
    if len(files) > 1:
        names = ", ".join(f.name for f in files)
        raise BagError(f"{bag}: several .mcap files ({names}); pass the one to recover")
    return files[0]


def _iter_complete_records(path: Path, report: RecoveryReport):  # noqa: ANN202 - generator of mcap records
    """Yield schema, channel and message records of every complete chunk, in file order.

    Stops quietly at a truncated tail (sets ``report.truncated``); a damaged record in the
    middle of the file also ends the scan there, since nothing after it can be trusted.
    """
    with path.open("rb") as stream:
        reader = StreamReader(stream, emit_chunks=True, validate_crcs=False)
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except EndOfFile:  # the normal SIGKILL case: the file ends inside a record
                report.truncated = True
                return
            except Exception as error:  # noqa: BLE001 - a torn header raises struct.error, etc.
                report.truncated = True
                print(f"mm recover: {path}: scan stopped at a damaged record ({error!r})", file=sys.stderr)
                return
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=False)
                except Exception as error:  # noqa: BLE001 - a chunk whose content does not parse
                    report.truncated = True
                    print(f"mm recover: {path}: chunk does not parse ({error!r}); stopping", file=sys.stderr)
                    return
                report.chunks += 1
                yield from inner
            elif isinstance(record, (Schema, Channel, Message)):
                yield record


def _qos_of(channel: Channel) -> list:
    text = channel.metadata.get("offered_qos_profiles", "")
    if not text:
        return []
    try:
        return parse_qos(text)
    except Exception:  # noqa: BLE001 - QoS is informative only; a bad string must not stop recovery
        return []


def recover_bag(bag: Path | str, out: Path | str | None = None) -> RecoveryReport:
    """Rebuild a readable rosbag2 (MCAP + metadata.yaml) from a killed recording.

    Args:
        bag: The broken bag directory (or its ``.mcap`` file).
        out: The new bag directory; ``BAG_DIR.recovered`` if None. Must not exist.

    Returns:
        What was recovered.

    Raises:
        BagError: no MCAP file, output exists, or nothing could be read.
    """
    bag = Path(bag)
    source = _find_mcap(bag)
    bag_dir = bag if bag.is_dir() else bag.parent
    output = Path(out) if out is not None else default_recovered_path(bag_dir)
    if output.exists():
        raise BagError(f"{output}: output path exists already; not overwriting (choose another --out)")
    report = RecoveryReport(source=source, output=output)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    connections: dict[int, object] = {}
    writer = McapBagWriter(output, typestore=typestore)
    writer.open()
    try:
        for record in _iter_complete_records(source, report):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                conn = connections.get(record.channel_id)
                if conn is None:
                    conn = _connect(writer, typestore, record.channel_id, channels, schemas, report)
                    if conn is None:
                        continue
                    connections[record.channel_id] = conn
                writer.write(conn, record.log_time, record.data)
                topic = channels[record.channel_id].topic
                report.messages[topic] = report.messages.get(topic, 0) + 1
    finally:
        writer.close()
    if report.chunks == 0:
        raise BagError(
            f"{source}: no complete chunk found (the recorder was killed before its first flush); "
            f"an empty bag was written to {output}"
        )
    return report


def _connect(writer: McapBagWriter, typestore, channel_id: int, channels: dict, schemas: dict,  # noqa: ANN001
             report: RecoveryReport):  # noqa: ANN202
    channel = channels.get(channel_id)
    if channel is None:
        return None
    schema = schemas.get(channel.schema_id)
    if schema is None or schema.encoding not in ("ros2msg", "ros2idl"):
        if channel.topic not in report.skipped_topics:
            report.skipped_topics.append(channel.topic)
        return None
    msgdef = schema.data.decode("utf-8")
    if schema.name not in typestore.types and schema.encoding == "ros2msg":
        try:
            typestore.register(_types_from_msgdef(msgdef, schema.name))
        except Exception:  # noqa: BLE001 - an unknown, unparsable type: skip that topic only
            if channel.topic not in report.skipped_topics:
                report.skipped_topics.append(channel.topic)
            return None
    try:
        rihs01 = typestore.hash_rihs01(schema.name)
    except Exception:  # noqa: BLE001
        if channel.topic not in report.skipped_topics:
            report.skipped_topics.append(channel.topic)
        return None
    return writer.add_connection(channel.topic, schema.name, _qos_of(channel), msgdef=msgdef, digest=rihs01)


def _types_from_msgdef(msgdef: str, name: str) -> dict:
    """Parse a concatenated ros2msg definition (main type, then ``===`` separated dependencies)."""
    types: dict = {}
    parts = msgdef.split("\n" + "=" * 80 + "\n")
    types.update(get_types_from_msg(parts[0], name))
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        if header.startswith("MSG: "):
            types.update(get_types_from_msg(body, header[5:].strip()))
    return types


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``mm recover``."""
    parser.add_argument("bag", type=Path, help="the killed bag directory (or its .mcap file)")
    parser.add_argument("--out", type=Path, default=None,
                        help="directory of the recovered bag (default: BAG_DIR.recovered; must not exist)")


def run(args: argparse.Namespace) -> int:
    """``mm recover``: write the recovered bag, print a summary; 0 on success, 2 on error."""
    try:
        report = recover_bag(args.bag, args.out)
    except BagError as error:
        print(f"mm recover: {error}", file=sys.stderr)
        return 2
    tail = "truncated tail dropped" if report.truncated else "file was complete"
    print(f"mm recover: {report.total} messages in {report.chunks} chunks from {report.source} "
          f"({tail}) -> {report.output}")
    for topic, count in sorted(report.messages.items()):
        print(f"  {topic}: {count}")
    for topic in report.skipped_topics:
        print(f"  {topic}: skipped (no usable schema)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="mm recover", description=__doc__.splitlines()[0])
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
