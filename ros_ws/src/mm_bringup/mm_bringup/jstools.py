"""Where the project's pinned JavaScript lives (``tools/js``, installed by ``scripts/setup``) and the
bag check through the readers Foxglove uses (no rclpy).

``tools/js`` holds ``package.json`` + ``package-lock.json`` (exact versions), the sources under
``src/`` and, after ``npm ci`` and ``node build.mjs``, ``node_modules/`` and ``dist/replay.js``
(three.js and the replay viewer bundled into one script that :mod:`mm_bringup.replay` inlines).
``MM_JS_DIR`` overrides the location.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["JsToolsError", "check_bag_with_foxglove_readers", "js_dir", "replay_bundle"]


class JsToolsError(RuntimeError):
    """The JavaScript tools are missing or failed; the message says what to run."""


def js_dir() -> Path:
    """``tools/js`` of the source tree (or ``MM_JS_DIR``)."""
    if os.environ.get("MM_JS_DIR"):
        return Path(os.environ["MM_JS_DIR"])
    return Path(__file__).resolve().parents[4] / "tools" / "js"


def _require(path: Path) -> Path:
    if not path.exists():
        raise JsToolsError(f"{path} is missing: run scripts/setup (npm ci and node build.mjs in tools/js)")
    return path


def replay_bundle() -> str:
    """The bundled replay viewer (three.js included) as JavaScript text."""
    return _require(js_dir() / "dist" / "replay.js").read_text(encoding="utf-8")


def check_bag_with_foxglove_readers(mcap_file: Path | str, timeout_s: float = 300.0) -> dict[str, Any]:
    """Read every message of ``mcap_file`` with @mcap/core and @foxglove/rosmsg2-serialization.

    Returns:
        ``{"topics": {topic: {schema, encoding, count, failures, firstError}}, "tf": {"parents":
        {child: parent}, "children": [...], "roots": [...]}}``.

    Raises:
        JsToolsError: node or the tools are missing, or the reader failed on the file.
    """
    node = shutil.which("node")
    if node is None:
        raise JsToolsError("node is not installed (Debian: apt-get install nodejs)")
    script = _require(js_dir() / "src" / "check_bag.mjs")
    _require(js_dir() / "node_modules" / "@mcap" / "core")
    result = subprocess.run([node, str(script), str(mcap_file)], capture_output=True, text=True,
                            timeout=timeout_s, check=False)
    if result.returncode != 0:
        raise JsToolsError(f"check_bag.mjs failed on {mcap_file}: {result.stderr.strip()}")
    return json.loads(result.stdout)
