"""Recovery of a truncated MCAP (pure: bags written with the recorder's writer, then cut)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mm_bringup.recorder import ChunkedBagWriter, qos_to_rosbags
from mm_bringup.recover import BagError, default_recovered_path, recover_bag, run

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
String = TYPESTORE.types["std_msgs/msg/String"]


def write_bag(path: Path, n: int, chunk_bytes: int, close: bool) -> list[int]:
    """Write n strings "0".."n-1" on /a and n/2 on /b; returns the file size after each flushed chunk."""
    writer = ChunkedBagWriter(path, chunk_bytes=chunk_bytes)
    writer.open()
    a = writer.add_connection("/a", "std_msgs/msg/String", [])
    b = None
    sizes = []
    mcap = path / f"{path.name}.mcap"
    for i in range(n):
        if i == n // 2:  # a late topic
            b = writer.add_connection("/b", "std_msgs/msg/String", [])
        data = TYPESTORE.serialize_cdr(String(data=str(i)), "std_msgs/msg/String")
        writer.write(a, 1_000_000 + i, data)
        if b is not None:
            writer.write(b, 1_000_000 + i, data)
        sizes.append(mcap.stat().st_size)
    if close:
        writer.close()
    return sizes


def read(bag: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for connection, _t, raw in reader.messages():
            out.setdefault(connection.topic, []).append(int(reader.deserialize(raw, connection.msgtype).data))
    return out


@pytest.mark.parametrize("cut", [0, 1, 7, 100, 1000])
def test_truncated_file_recovers_every_complete_chunk(tmp_path: Path, cut: int) -> None:
    bag = tmp_path / "killed"
    sizes = write_bag(bag, 2000, chunk_bytes=4096, close=False)  # never closed: like SIGKILL
    mcap = bag / "killed.mcap"
    on_disk = mcap.stat().st_size  # what a killed process leaves (flushed chunks only)
    assert on_disk == max(sizes) and on_disk > 20_000
    if cut:  # a torn last write
        with mcap.open("r+b") as stream:
            stream.truncate(on_disk - cut)
    report = recover_bag(bag)
    assert report.output == default_recovered_path(bag) == tmp_path / "killed.recovered"
    assert report.truncated
    got = read(report.output)
    assert got["/a"] == list(range(len(got["/a"])))
    assert got["/b"] == list(range(1000, 1000 + len(got["/b"])))
    # what is lost: the unflushed chunk (<= 4096 B of ~40 B records) plus at most the torn one
    lost = 2000 - len(got["/a"])
    assert 0 < lost <= 2 * 4096 // 40
    assert (bag / "killed.mcap").stat().st_size == on_disk - cut  # the original is left as it was


def test_complete_bag_recovers_whole(tmp_path: Path) -> None:
    bag = tmp_path / "ok"
    write_bag(bag, 300, chunk_bytes=2048, close=True)
    report = recover_bag(bag, tmp_path / "copy")
    assert not report.truncated
    assert read(tmp_path / "copy") == read(bag)
    assert report.messages == {"/a": 300, "/b": 150}


def test_recover_failure_paths(tmp_path: Path, capsys) -> None:
    with pytest.raises(BagError, match="nothing: no such bag directory"):
        recover_bag(tmp_path / "nothing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="empty: bag directory holds no .mcap file"):
        recover_bag(empty)
    bag = tmp_path / "b"
    write_bag(bag, 100, chunk_bytes=1024, close=True)
    taken = tmp_path / "taken"
    taken.mkdir()
    with pytest.raises(BagError, match="taken: output path exists already; not overwriting"):
        recover_bag(bag, taken)
    assert list(taken.iterdir()) == []
    unflushed = tmp_path / "unflushed"
    write_bag(unflushed, 5, chunk_bytes=1 << 20, close=False)  # killed before the first chunk
    with pytest.raises(BagError, match="no complete chunk found"):
        recover_bag(unflushed)

    class Args:
        bag = tmp_path / "nothing"
        out = None

    assert run(Args()) == 2
    assert "mm recover:" in capsys.readouterr().err


def test_writer_refuses_existing_path_and_converts_qos(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    with pytest.raises(BagError, match="x: output path exists already"):
        ChunkedBagWriter(tmp_path / "x")
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    qos = qos_to_rosbags(QoSProfile(depth=7, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert (qos.depth, qos.reliability.name, qos.durability.name) == (7, "RELIABLE", "TRANSIENT_LOCAL")
    shutil.rmtree(tmp_path / "x")
