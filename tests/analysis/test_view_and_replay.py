"""What a person sees of a recorded run: the view bag (the bag with /tf and the robot, for Foxglove)
checked with the readers Foxglove uses, and the `mm replay` page opened in a real headless browser
(Debian's chromium): its canvas is not blank and the robot moves between two times."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from analysis_bag import T0, write_bag

from mm_bringup.bagview import write_view_bag
from mm_bringup.jstools import check_bag_with_foxglove_readers
from mm_bringup.replay import write_replay
from mm_bringup.robot_geometry import RobotGeometry


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "bag"
    write_bag(path)
    return path


def test_view_bag_opens_with_the_whole_tf_tree(bag: Path, tmp_path: Path) -> None:
    report = write_view_bag(bag, tmp_path / "view")
    links = set(RobotGeometry().links)
    assert set(report.frames) == links and report.tf > 50
    checked = check_bag_with_foxglove_readers(next((tmp_path / "view").glob("*.mcap")))
    assert all(e["failures"] == 0 and e["encoding"] == "ros2msg" for e in checked["topics"].values()), checked
    for topic in ("/tf", "/robot_description", "/mm/plan_path", "/mm/view_markers"):
        assert checked["topics"][topic]["count"] > 0, topic
    assert checked["tf"]["roots"] == ["odom"] and set(checked["tf"]["children"]) == links
    with pytest.raises(Exception, match="exists already"):
        write_view_bag(bag, tmp_path / "view")  # nothing is overwritten


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)  # type: ignore[return-value]
    pytest.skip("no chromium: scripts/setup installs Debian's chromium (apt-get install chromium)")


def _screenshot(browser: str, page: Path, t: float, out: Path) -> np.ndarray:
    from PIL import Image

    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader", "--hide-scrollbars", "--window-size=800,600",
                    "--virtual-time-budget=4000", f"--screenshot={out}", f"{page.as_uri()}#t={t}"],
                   check=True, capture_output=True, timeout=120)
    return np.asarray(Image.open(out).convert("RGB"), dtype=float)


@pytest.mark.timeout(300)
def test_replay_page_draws_the_robot_moving_in_a_real_browser(bag: Path, tmp_path: Path) -> None:
    browser = _chromium()
    page = write_replay(bag, tmp_path)
    text = page.read_text(encoding="utf-8")
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text), "the page must load nothing"
    early = _screenshot(browser, page, T0 + 0.5, tmp_path / "early.png")
    late = _screenshot(browser, page, T0 + 4.5, tmp_path / "late.png")
    view = slice(40, 440)  # the 3D view, below the header and above the s* chart
    for image in (early, late):
        pixels = image[view].reshape(-1, 3)
        assert pixels.std(axis=0).max() > 10.0, "the 3D view is blank"
        assert len(np.unique(pixels.astype(int), axis=0)) > 50, "the 3D view is nearly one colour"
    changed = np.abs(early[view] - late[view]).max(axis=2) > 40.0
    print(f"pixels changed between t = 0.5 s and 4.5 s: {changed.mean():.1%}")
    assert changed.mean() > 0.005, "the robot does not move between the two times"
