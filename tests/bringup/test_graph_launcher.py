"""The launcher with real processes: ready, parameters/remaps, clean stop, required, respawn, escalation."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest
import yaml
from bringup_helpers import HERE, ros_child_env, wait_for

from mm_bringup.graph_config import load_graph_config
from mm_bringup.launcher import Graph, GraphError

pytestmark = pytest.mark.timeout(120)


def fake(name: str, **params) -> dict:
    return {"name": name, "package": "mm_bringup", "executable": "fake_node", "module": "fake_node",
            "env": {"PYTHONPATH": str(HERE)}, "parameters": params}


def config(tmp_path: Path, nodes: list[dict], **graph) -> Path:
    path = tmp_path / "graph.yaml"
    path.write_text(yaml.safe_dump({"graph": {"name": "test", "use_sim_time": False, "nodes": nodes, **graph}}))
    return path


def test_graph_starts_parameterised_remapped_nodes_and_stops_them_cleanly(tmp_path: Path, ros_node) -> None:
    from std_msgs.msg import String
    from sensor_msgs.msg import Joy

    nodes = [dict(fake("alpha", value="from alpha", marker=str(tmp_path / "alpha.clean")),
                  remappings={"chatter": "/test/alpha"}),
             dict(fake("beta", value="from beta", marker=str(tmp_path / "beta.clean")),
                  remappings={"chatter": "/test/beta"}),
             {"name": "player", "package": "mm_bringup", "executable": "joy_player", "module": "mm_bringup.joy_player",
              "parameters": {"profile": "hold_still", "profile_params": "{duration: 100.0}", "on_end": "zeros"}}]
    heard: dict[str, set] = {"/test/alpha": set(), "/test/beta": set(), "/spacenav/joy": set()}
    for topic in ("/test/alpha", "/test/beta"):
        ros_node.create_subscription(String, topic, lambda m, t=topic: heard[t].add(m.data), 10)
    ros_node.create_subscription(Joy, "/spacenav/joy", lambda m: heard["/spacenav/joy"].add(tuple(m.axes)), 10)
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env())
    with graph:
        graph.wait_ready(timeout=60.0)
        assert graph.visible_nodes() == {"alpha", "beta", "player"}
        assert wait_for(lambda: all(heard.values()), timeout=20.0, spin=ros_node.spin), heard
        assert heard["/test/alpha"] == {"from alpha"} and heard["/test/beta"] == {"from beta"}
        assert heard["/spacenav/joy"] == {(0.0,) * 6}
        assert graph.poll() == []
        pids = [e.pid for e in graph.nodes.values()]
    assert all(not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE for pid in pids)
    assert {n: e.exit_code for n, e in graph.nodes.items()} == {"alpha": 0, "beta": 0, "player": 0}
    assert (tmp_path / "alpha.clean").read_text() == "clean"  # stopped by SIGINT, not killed
    assert (tmp_path / "beta.clean").read_text() == "clean"
    assert (tmp_path / "logs" / "alpha.log").is_file() and (tmp_path / "logs" / "player.params.yaml").is_file()


def test_required_node_death_is_reported(tmp_path: Path) -> None:
    nodes = [fake("steady"), dict(fake("fragile", exit_after=1.0, exit_code=3), required=True)]
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env())
    with graph:  # no wait_ready: under load fragile may be gone before discovery sees it
        with pytest.raises(GraphError, match=r"required node fragile exited with code 3"):
            wait_for(lambda: bool(graph.poll()) and False, timeout=30.0)
        assert graph.nodes["steady"].alive()
    assert not graph.nodes["steady"].alive()


def test_respawn_restarts_a_dead_node(tmp_path: Path) -> None:
    nodes = [dict(fake("phoenix", exit_after=0.5, exit_code=1), respawn=True, respawn_delay=0.1)]
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env())
    with graph:
        events: list[str] = []
        assert wait_for(lambda: events.extend(graph.poll()) or graph.nodes["phoenix"].starts >= 2, timeout=60.0)
        assert any("phoenix respawned" in e for e in events)
    assert "start 2:" in (tmp_path / "logs" / "phoenix.log").read_text()


def test_hung_node_is_escalated_to_sigkill(tmp_path: Path, capsys) -> None:
    nodes = [fake("stubborn", ignore_sigint=True)]
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env(),
                  verbose=True)
    graph.start()
    try:
        graph.wait_ready(timeout=60.0)
    finally:
        codes = graph.stop(timeout=1.0)
    assert codes == {"stubborn": -signal.SIGKILL}
    out = capsys.readouterr().out
    assert "sent SIGTERM to stubborn" in out and "sent SIGKILL to stubborn" in out


def test_node_that_never_appears_times_out(tmp_path: Path) -> None:
    nodes = [{"name": "ghost", "package": "mm_bringup", "executable": "sleeper", "module": "sleeper",
              "env": {"PYTHONPATH": str(HERE)}}]
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env())
    with graph, pytest.raises(GraphError, match=r"node\(s\) ghost not visible in the ROS graph after 2.0 s"):
        graph.wait_ready(timeout=2.0)
    assert not graph.nodes["ghost"].alive()


def test_node_that_crashes_at_start_is_reported_with_its_log(tmp_path: Path) -> None:
    nodes = [{"name": "broken", "package": "mm_bringup", "executable": "x", "module": "no_such_module_mm"}]
    graph = Graph(load_graph_config(config(tmp_path, nodes)), log_dir=tmp_path / "logs", env=ros_child_env())
    with graph, pytest.raises(GraphError, match=r"(?s)node broken exited with code 1.*No module named"):
        graph.wait_ready(timeout=30.0)


def _launcher_pids(output_lines: list[str]) -> list[int]:
    pids = []
    for line in output_lines:
        pids += [int(p) for p in re.findall(r"\(pid (\d+)\)", line)]
    return pids


@pytest.mark.parametrize("how", ["sigint", "sigkill"])
def test_cli_leaves_no_orphans(tmp_path: Path, python: str, ros_node, how: str) -> None:
    from std_msgs.msg import String

    heard: set[str] = set()
    ros_node.create_subscription(String, "/test/cli", lambda m: heard.add(m.data), 10)
    path = config(tmp_path, [dict(fake("one", value="one"), remappings={"chatter": "/test/cli"}),
                             dict(fake("two", value="two"), remappings={"chatter": "/test/cli"})])
    launcher = subprocess.Popen([python, "-m", "mm_bringup.cli", "graph", "--config", str(path),
                                 "--log-dir", str(tmp_path / "logs")],
                                env=ros_child_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        for line in launcher.stdout:
            lines.append(line)
            if "running; Ctrl-C" in line or "mm graph:" in line:
                break
        assert "running" in lines[-1], "".join(lines)
        pids = _launcher_pids(lines)
        assert len(pids) == 2 and all(psutil.pid_exists(p) for p in pids)
        # "visible in the graph" means the rcl node exists, not that its constructor is done: wait
        # until both publish, so that SIGINT meets running nodes (a node interrupted while still
        # importing exits with -2, which the launcher reports as such)
        assert wait_for(lambda: heard == {"one", "two"}, timeout=30.0, spin=ros_node.spin), heard
        launcher.send_signal(signal.SIGINT if how == "sigint" else signal.SIGKILL)
        rest, _ = launcher.communicate(timeout=60.0)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    if how == "sigint":
        assert launcher.returncode == 0, rest
        assert "stopped: two (0), one (0)" in rest, rest + "".join(open(p).read() for p in (tmp_path / "logs").glob("*.log"))
    assert wait_for(lambda: not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
                                    for p in pids), timeout=15.0), f"orphans left: {pids}"


def test_cli_bad_config_exit_code(tmp_path: Path, python: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("graph: {nodes: []}\n")
    result = subprocess.run([python, "-m", "mm_bringup.cli", "graph", "--config", str(bad)],
                            env=ros_child_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "bad.yaml: graph.nodes must be a non-empty list" in result.stderr
