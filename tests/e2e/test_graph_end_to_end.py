"""End to end through the real node graph on the stand-in: a straight-line Joy profile moves the EE
along the commanded line with both method families, and the recorded bag holds every graph topic
and opens with both rosbags and the independent mcap reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from mm_bringup.bagread import read_bag
from mm_bringup.experiment import run_experiment
from mm_bringup.metrics import compute_metrics

GRAPH_TOPICS = {"/spacenav/joy", "/mm/ee_twist_desired", "/cmd_vel", "/arm/joint_velocity_command",
                "/joint_states", "/odom", "/ground_truth/odom", "/clock", "/mm/plan",
                "/mm/perceptive_reference", "/mm/ee_pose_desired", "/mm/ee_pose_measured", "/mm/status",
                "/mm/teleop/active", "/rosout", "/diagnostics", "/robot_description", "/mm/markers",
                "/mm/controller/last_s_star"}


@pytest.fixture(scope="module", params=["perceptive", "traditional"])
def run(request, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, dict]:
    out = tmp_path_factory.mktemp(request.param)
    run_experiment("tiny_straight_line", request.param, out, runner="graph", progress=lambda _: None)
    return request.param, out, compute_metrics(read_bag(out / "bag"))


def test_ee_moves_along_the_commanded_line(run: tuple[str, Path, dict]) -> None:
    method, out, metrics = run
    # the operator's line (~0.25 m) was planned; measured 0.09-0.26 m of it in the bag, depending on
    # how early the recorder matched the latched plan topic on a loaded box
    assert metrics["path_length_s"] > 0.05, metrics
    # The perceptive run waits for the slow-starting base (0.6 s dead start + 0.6 s lag) within 4 s
    # of sim time: measured 0.57-1.0 of the short line depending on the load of the box.
    assert metrics["final_path_progress"] > 0.4, metrics
    assert metrics["max_contour_error_m"] < 0.02, metrics  # within 2 cm of the line all along
    log = read_bag(out / "bag")
    travel = log.ee_pose_measured[-1, :3] - log.ee_pose_measured[0, :3]
    assert travel[1] > 0.05 and abs(travel[0]) < 0.03 and abs(travel[2]) < 0.03, travel  # along +y


def test_bag_holds_every_graph_topic_and_reads_with_mcap(run: tuple[str, Path, dict]) -> None:
    _, out, _ = run
    files = sorted((out / "bag").glob("*.mcap"))
    assert files and (out / "bag" / "metadata.yaml").is_file()
    counts: dict[str, int] = {}
    with open(files[0], "rb") as stream:
        for _schema, channel, _message in make_reader(stream).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    missing = GRAPH_TOPICS - set(counts)
    assert not missing, f"topics missing from the bag: {sorted(missing)}"
    assert counts["/joint_states"] > 100 and np.isfinite(counts["/cmd_vel"])
    with open(files[0], "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    # Recorded on sim time: a message's log time is its header stamp give or take delivery.
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    lags = []
    with open(files[0], "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(topics=["/joint_states"]):
            stamp = store.deserialize_cdr(message.data, schema.name).header.stamp
            lags.append(message.log_time * 1e-9 - (stamp.sec + 1e-9 * stamp.nanosec))
    assert abs(float(np.median(lags))) < 0.1, f"log time - stamp: median {np.median(lags):.3f} s"


def test_bags_decode_with_foxglove_readers_and_the_view_bag_holds_the_whole_tf_tree(
        run: tuple[str, Path, dict]) -> None:
    """The recorded bag and its view copy: schemas present, every message decodes with the readers
    Foxglove uses (@mcap/core, @foxglove/rosmsg2-serialization) and with the mcap + rosbags
    readers; /tf holds odom -> base_link -> every URDF link, so the robot shows in 3D."""
    from rosbags.typesys import Stores, get_typestore

    from mm_bringup.jstools import check_bag_with_foxglove_readers
    from mm_bringup.robot_geometry import RobotGeometry

    _, out, _ = run
    links = set(RobotGeometry().links)
    for bag in (out / "bag", out / "view"):
        report = check_bag_with_foxglove_readers(next(bag.glob("*.mcap")))
        bad = {t: e for t, e in report["topics"].items()
               if e["failures"] or e["encoding"] != "ros2msg" or e["messageEncoding"] != "cdr"}
        assert not bad, f"{bag}: topics that Foxglove cannot decode: {bad}"
    topics = report["topics"]  # the view bag
    for topic in ("/tf", "/robot_description", "/mm/plan_path", "/mm/view_markers", "/mm/markers"):
        assert topics.get(topic, {}).get("count", 0) > 0, topic
    tf = report["tf"]
    assert tf["roots"] == ["odom"] and set(tf["children"]) == links, tf
    # every link reaches odom
    for link in links:
        frame, hops = link, 0
        while frame != "odom":
            frame, hops = tf["parents"][frame], hops + 1
            assert hops < 20
    # and the Python readers agree: every message of the view bag decodes
    store = get_typestore(Stores.ROS2_JAZZY)
    decoded = 0
    with open(next((out / "view").glob("*.mcap")), "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            store.deserialize_cdr(message.data, schema.name)
            decoded += 1
    assert decoded == sum(e["count"] for e in topics.values())
