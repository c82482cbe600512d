"""Write a rosbag2 directory (one MCAP file + metadata.yaml) with the public APIs of ``mcap``.

The recorder, the bag recovery and the analysed copy of a bag (``/tf`` added) all write through
:class:`McapBagWriter`: the MCAP file has the ``ros2`` profile, ``ros2msg`` schemas from the ROS 2
Jazzy type store of rosbags (tf2_msgs included, which no pip wheel provides), CDR messages,
zstd-compressed chunks of ``chunk_bytes``, and the per-channel ``offered_qos_profiles`` metadata
that ``ros2 bag`` writes; ``metadata.yaml`` (version 9) is what rosbag2 and rosbags read. Each
chunk is handed to the OS as soon as mcap closes it, and :meth:`McapBagWriter.flush` closes the
pending one (mcap's ``Writer.flush``), so a killed process loses one chunk at most.
"""

from __future__ import annotations

from dataclasses import dataclass
from io import StringIO
from pathlib import Path
from typing import Any, BinaryIO, Sequence

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

__all__ = ["BagConnection", "BagError", "McapBagWriter", "jazzy_typestore"]

BAG_VERSION = 9  # rosbag2 metadata version (Jazzy reads 8 and 9)
_TYPESTORE: Any = None


class BagError(Exception):
    """A bag could not be written, read or recovered; the message names the path."""


def jazzy_typestore() -> Any:
    """The ROS 2 Jazzy type store of rosbags (shared; building it takes ~0.1 s)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


@dataclass(frozen=True)
class BagConnection:
    """One topic of the bag.

    Attributes:
        id: MCAP channel id.
        topic: Absolute topic name.
        msgtype: ROS type, e.g. ``sensor_msgs/msg/Joy``.
        digest: RIHS01 type hash.
        qos: The publishers' offered QoS.
    """

    id: int
    topic: str
    msgtype: str
    digest: str
    qos: tuple[Qos, ...]


class McapBagWriter:
    """A rosbag2 (MCAP) bag directory being written.

    Args:
        path: Bag directory to create (must not exist).
        chunk_bytes: Uncompressed chunk size [bytes]; a SIGKILL loses at most one chunk.
        compression: ``"zstd"`` (default), ``"lz4"`` or ``""``, per chunk.
        typestore: Message definitions (default: ROS 2 Jazzy).
    """

    def __init__(self, path: Path | str, chunk_bytes: int = 128 * 1024, compression: str = "zstd",
                 typestore: Any = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: output path exists already; not overwriting")
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
        if compression not in kinds:
            raise BagError(f"{self.path}: unknown chunk compression {compression!r}")
        self.chunk_bytes = int(chunk_bytes)
        self._compression = kinds[compression]
        self._typestore = typestore if typestore is not None else jazzy_typestore()
        self._file: BinaryIO | None = None
        self._writer: Writer | None = None
        self._schemas: dict[str, int] = {}
        self._connections: list[BagConnection] = []
        self._counts: dict[int, int] = {}
        self._t_min: int | None = None
        self._t_max = 0
        self._written_to = 0

    @property
    def typestore(self) -> Any:
        """The type store that supplies message definitions."""
        return self._typestore

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self.path / f"{self.path.name}.mcap"

    @property
    def connections(self) -> tuple[BagConnection, ...]:
        return tuple(self._connections)

    def open(self) -> None:
        """Create the directory and start the MCAP file.

        Raises:
            BagError: the path appeared meanwhile or cannot be created.
        """
        try:
            self.path.mkdir(parents=True, exist_ok=False)
            self._file = self.mcap_path.open("wb")
        except OSError as error:
            raise BagError(f"{self.path}: cannot create the bag: {error}") from error
        self._writer = Writer(self._file, chunk_size=self.chunk_bytes, compression=self._compression)
        self._writer.start(profile="ros2", library="mm_bringup.mcapbag")

    def knows(self, msgtype: str) -> bool:
        """Whether the type store has a definition of ``msgtype``."""
        return msgtype in self._typestore.types

    def add_connection(self, topic: str, msgtype: str, qos: Sequence[Qos] = (),
                       msgdef: str | None = None, digest: str | None = None) -> BagConnection:
        """Register a topic; the definition comes from the type store unless ``msgdef`` is given.

        Raises:
            BagError: not open, or the type is unknown.
        """
        if self._writer is None:
            raise BagError(f"{self.path}: the bag is not open")
        try:
            if msgdef is None:
                msgdef, _md5 = self._typestore.generate_msgdef(msgtype)
            if digest is None:
                digest = self._typestore.hash_rihs01(msgtype)
        except Exception as error:  # noqa: BLE001 - an unknown type, whatever rosbags raises
            raise BagError(f"{self.path}: topic {topic}: no definition of {msgtype}: {error}") from error
        schema = self._schemas.get(msgtype)
        if schema is None:
            schema = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode("utf-8"))
            self._schemas[msgtype] = schema
        channel = self._writer.register_channel(
            topic, "cdr", schema, metadata={"offered_qos_profiles": _qos_text(qos)})
        connection = BagConnection(channel, topic, msgtype, digest, tuple(qos))
        self._connections.append(connection)
        self._counts[channel] = 0
        return connection

    def write(self, connection: BagConnection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message; a chunk that mcap closes goes to the OS at once."""
        assert self._writer is not None and self._file is not None
        self._writer.add_message(connection.id, int(timestamp_ns), bytes(data), int(timestamp_ns))
        self._counts[connection.id] += 1
        self._t_min = timestamp_ns if self._t_min is None else min(self._t_min, timestamp_ns)
        self._t_max = max(self._t_max, timestamp_ns)
        position = self._file.tell()
        if position != self._written_to:  # mcap closed a chunk: hand it to the OS
            self._file.flush()
            self._written_to = position

    def flush(self) -> None:
        """Close the pending chunk (if it holds a message) and flush the file to the OS."""
        if self._writer is not None and self._file is not None:
            self._writer.flush()
            self._written_to = self._file.tell()

    def close(self) -> None:
        """Write the summary, footer and metadata.yaml.

        Raises:
            BagError: writing failed.
        """
        if self._writer is None or self._file is None:
            return
        writer, stream = self._writer, self._file
        self._writer = self._file = None
        text = self.metadata_yaml()
        try:
            writer.add_metadata("rosbag2", {"serialized_metadata": text})
            writer.finish()
            stream.close()
            (self.path / "metadata.yaml").write_text(
                yaml.safe_dump({"rosbag2_bagfile_information": yaml.safe_load(text)}, sort_keys=False),
                encoding="utf-8")
        except (OSError, ValueError) as error:
            raise BagError(f"{self.path}: closing the bag failed: {error}") from error

    def metadata_yaml(self) -> str:
        """The rosbag2 bag information (version 9), as ``ros2 bag info`` reads it."""
        start = self._t_min or 0
        duration = max(0, self._t_max - start) if self._t_min is not None else 0
        count = sum(self._counts.values())
        info = {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.mcap_path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(list(c.qos)),
                                    "type_description_hash": c.digest},
                 "message_count": self._counts[c.id]}
                for c in self._connections],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": self.mcap_path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": None,
            "ros_distro": "jazzy",
        }
        out = StringIO()
        yaml.safe_dump(info, out, sort_keys=False)
        return out.getvalue()


def _qos_text(qos: Sequence[Qos]) -> str:
    """Offered QoS as the YAML text rosbag2 stores in a channel's metadata."""
    dumped = dump_qos_v9(list(qos))
    return yaml.safe_dump(dumped, default_flow_style=None).strip() if dumped else "[]"
