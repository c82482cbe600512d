"""The graph configuration: one YAML file describing every node of a graph (no rclpy).

Read by the project launcher (:mod:`mm_bringup.launcher`, ``scripts/mm graph``) and by the
``ros2 launch`` file ``launch/graph.launch.py``, so both start the same graph. Format::

    graph:
      name: sim                    # shown in status lines
      namespace: /robot1           # every node's namespace (default: the root, /)
      use_sim_time: true           # default of every node
      ready_timeout: 30.0          # s, to see every node in the ROS graph
      stop_timeout: 5.0            # s, SIGINT → SIGTERM → SIGKILL escalation step
      nodes:
        - name: coordination_controller          # node name (-r __node:=NAME), unique
          package: mm_coordination               # ROS package (share dir of params files)
          executable: coordination_controller    # ros2 run name (launch file)
          module: mm_coordination.nodes.coordination_controller   # python -m (launcher)
          parameters: {method: perceptive, rate_hz: 100.0}        # inline, nested dicts → a.b
          params_files: [config/controller.yaml] # relative to the package share dir, or absolute
          remappings: {/cmd_vel: /segway/cmd_vel}
          arguments: []                          # extra argv before --ros-args
          env: {KEY: value}                      # added to the environment
          use_sim_time: true                     # overrides the graph default
          required: true                         # its death stops the graph (default false)
          respawn: false                         # restart it when it dies (default false)
          respawn_delay: 1.0                     # s
          enabled: true                          # false: listed but not started

Every node uses relative topic names, so ``namespace`` moves the whole graph (``-r __ns:=NS`` on each
node): two robots share a domain under two namespaces. A namespaced node on sim time also gets
``-r /clock:=NS/clock``: a namespaced stand-in publishes its own robot's ``NS/clock``.

Relative ``params_files`` are looked up in the package's share directory (colcon install, pip
install, or the source tree for editable installs).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "GraphConfig",
    "GraphConfigError",
    "NodeSpec",
    "flatten_parameters",
    "launch_node_kwargs",
    "load_graph_config",
    "node_command",
    "parse_graph_config",
    "resolve_share_dir",
    "ros_arguments",
]

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_NAMESPACE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)*$")
_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_TOPIC = re.compile(r"^[~/A-Za-z_][A-Za-z0-9_/~{}]*$")
_NODE_KEYS = {"name", "package", "executable", "module", "parameters", "params_files", "remappings",
              "arguments", "env", "use_sim_time", "required", "respawn", "respawn_delay", "enabled"}
_GRAPH_KEYS = {"name", "namespace", "use_sim_time", "ready_timeout", "stop_timeout", "nodes"}


class GraphConfigError(ValueError):
    """The graph configuration is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Attributes:
        name: Node name, unique in the graph.
        package: ROS package.
        executable: ``ros2 run`` executable name.
        module: Python module run with ``python -m``.
        parameters: Inline parameters (flattened: ``a.b`` names).
        params_files: Parameter files, absolute after loading.
        remappings: (from, to) topic remappings.
        arguments: Extra program arguments before ``--ros-args``.
        env: Extra environment variables.
        use_sim_time: Whether the node runs on ``/clock``.
        required: The graph stops when this node dies.
        respawn: The node is restarted when it dies.
        respawn_delay_s: Wait before a restart [s].
        enabled: False: the node is not started.
        namespace: The node's namespace, absolute ("" = the root).
    """

    name: str
    package: str
    executable: str
    module: str
    parameters: tuple[tuple[str, Any], ...] = ()
    params_files: tuple[Path, ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    arguments: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()
    use_sim_time: bool = False
    required: bool = False
    respawn: bool = False
    respawn_delay_s: float = 1.0
    enabled: bool = True
    namespace: str = ""

    def __post_init__(self) -> None:
        if not _NAMESPACE.match(self.namespace):
            raise GraphConfigError(f"node {self.name}: namespace {self.namespace!r} is not an absolute ROS "
                                   "namespace (/a/b)")
        if not _NAME.match(self.name):
            raise GraphConfigError(f"node name {self.name!r} is not a valid ROS node name")
        if not _NAME.match(self.package):
            raise GraphConfigError(f"node {self.name}: package {self.package!r} is not a valid package name")
        if not _NAME.match(self.executable):
            raise GraphConfigError(f"node {self.name}: executable {self.executable!r} is not a valid name")
        if not _MODULE.match(self.module):
            raise GraphConfigError(f"node {self.name}: module {self.module!r} is not a Python module path")
        if not (math.isfinite(self.respawn_delay_s) and self.respawn_delay_s >= 0.0):
            raise GraphConfigError(f"node {self.name}: respawn_delay {self.respawn_delay_s} must be >= 0 s")
        if self.required and self.respawn:
            raise GraphConfigError(f"node {self.name}: required and respawn exclude each other")


@dataclass(frozen=True)
class GraphConfig:
    """A whole graph.

    Attributes:
        nodes: The nodes, in start order.
        name: Graph name.
        source: The file it was read from.
        ready_timeout_s: Time allowed for every node to appear [s].
        stop_timeout_s: Time allowed per escalation step when stopping [s].
    """

    nodes: tuple[NodeSpec, ...]
    name: str = "graph"
    source: Path | None = None
    ready_timeout_s: float = 30.0
    stop_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        where = self.source or "<graph>"
        names = [n.name for n in self.nodes]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise GraphConfigError(f"{where}: graph.nodes: duplicate node names {duplicates}")
        if not self.nodes:
            raise GraphConfigError(f"{where}: graph.nodes: no node")
        for key in ("ready_timeout_s", "stop_timeout_s"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise GraphConfigError(f"{where}: graph.{key[:-2]}: {value} must be > 0 s")

    def with_namespace(self, namespace: str) -> GraphConfig:
        """The same graph with every node in ``namespace`` (absolute, e.g. ``/robot1``; "" = root).

        Raises:
            GraphConfigError: not an absolute namespace.
        """
        namespace = namespace.rstrip("/")
        if not _NAMESPACE.match(namespace):
            raise GraphConfigError(f"namespace {namespace!r} is not an absolute ROS namespace (/a/b)")
        return replace(self, nodes=tuple(replace(n, namespace=namespace) for n in self.nodes))

    def with_enabled(self, name: str, enabled: bool) -> GraphConfig:
        """The same graph with node ``name`` enabled or not.

        Raises:
            KeyError: no such node.
        """
        self.node(name)
        return replace(self, nodes=tuple(replace(n, enabled=enabled) if n.name == name else n
                                         for n in self.nodes))

    @property
    def enabled_nodes(self) -> tuple[NodeSpec, ...]:
        """The nodes that are started."""
        return tuple(n for n in self.nodes if n.enabled)

    def node(self, name: str) -> NodeSpec:
        """The node called ``name``."""
        for spec in self.nodes:
            if spec.name == name:
                return spec
        raise KeyError(name)


def resolve_share_dir(package: str) -> Path:
    """Share directory of ``package``: ament index, ``<prefix>/share`` or the source tree.

    Raises:
        GraphConfigError: the package is nowhere.
    """
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        try:
            candidates.append(Path(get_package_share_directory(package)))
        except Exception:  # noqa: BLE001 - PackageNotFoundError and friends
            pass
    except ImportError:
        pass
    candidates.append(Path(sys.prefix) / "share" / package)
    spec = importlib.util.find_spec(package) if _NAME.match(package) else None
    if spec is not None and spec.origin:
        candidates.append(Path(spec.origin).resolve().parents[1])
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    raise GraphConfigError(f"package {package!r} has no share directory; looked in "
                           + ", ".join(str(c) for c in candidates))


def flatten_parameters(params: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{a: {b: 1}}`` → ``[("a.b", 1)]`` (ROS parameter namespaces)."""
    out: list[tuple[str, Any]] = []
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.extend(flatten_parameters(value, name + "."))
        else:
            out.append((name, value))
    return out


def _check_param_value(where: str, name: str, value: Any) -> Any:
    scalar = (bool, int, float, str)
    if isinstance(value, scalar):
        if isinstance(value, float) and not math.isfinite(value):
            raise GraphConfigError(f"{where}: parameter {name}: {value} is not finite")
        return value
    if isinstance(value, list):
        if not value:
            raise GraphConfigError(f"{where}: parameter {name}: an empty list has no ROS type")
        kinds = {bool if isinstance(v, bool) else (float if isinstance(v, (int, float)) and not isinstance(v, bool)
                 else type(v)) for v in value}
        if len(kinds) != 1 or not kinds <= {bool, float, str}:
            raise GraphConfigError(f"{where}: parameter {name}: list must hold one type (bools, numbers or strings)")
        if kinds == {float} and any(isinstance(v, float) for v in value):
            return [float(v) for v in value]
        return list(value)
    raise GraphConfigError(f"{where}: parameter {name}: unsupported value {value!r}")


def _parse_node(entry: Any, index: int, defaults: Mapping[str, Any], source: Path) -> NodeSpec:
    where = f"{source}: graph.nodes[{index}]"
    if not isinstance(entry, Mapping):
        raise GraphConfigError(f"{where}: must be a mapping")
    if "name" in entry:
        where = f"{source}: graph.nodes[{index}] ({entry['name']})"
    unknown = sorted(set(entry) - _NODE_KEYS)
    if unknown:
        raise GraphConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(_NODE_KEYS)}")
    for key in ("name", "package", "module"):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise GraphConfigError(f"{where}: key '{key}' is required (a string)")
    package = entry["package"]
    params = entry.get("parameters") or {}
    if not isinstance(params, Mapping):
        raise GraphConfigError(f"{where}: 'parameters' must be a mapping")
    flat = [(k, _check_param_value(where, k, v)) for k, v in flatten_parameters(params)]
    if any(k == "use_sim_time" for k, _ in flat):
        raise GraphConfigError(f"{where}: set use_sim_time with the 'use_sim_time' key, not in 'parameters'")
    files_raw = entry.get("params_files") or []
    if isinstance(files_raw, str) or not isinstance(files_raw, list):
        raise GraphConfigError(f"{where}: 'params_files' must be a list of paths")
    files: list[Path] = []
    for rel in files_raw:
        path = Path(str(rel))
        if not path.is_absolute():
            try:
                path = resolve_share_dir(package) / path
            except GraphConfigError as error:
                raise GraphConfigError(f"{where}: params_files: {error}") from error
        if not path.is_file():
            raise GraphConfigError(f"{where}: params_files: {path} does not exist")
        files.append(path)
    remaps_raw = entry.get("remappings") or {}
    if not isinstance(remaps_raw, Mapping):
        raise GraphConfigError(f"{where}: 'remappings' must be a mapping from: to")
    remaps = []
    for src, dst in remaps_raw.items():
        if not (isinstance(src, str) and isinstance(dst, str) and _TOPIC.match(src) and _TOPIC.match(dst)):
            raise GraphConfigError(f"{where}: remapping {src!r}: {dst!r} is not a pair of ROS names")
        remaps.append((src, dst))
    env_raw = entry.get("env") or {}
    if not isinstance(env_raw, Mapping):
        raise GraphConfigError(f"{where}: 'env' must be a mapping")
    args_raw = entry.get("arguments") or []
    if not isinstance(args_raw, list):
        raise GraphConfigError(f"{where}: 'arguments' must be a list")
    flags: dict[str, bool] = {}
    for key, default in (("use_sim_time", defaults["use_sim_time"]), ("required", False),
                         ("respawn", False), ("enabled", True)):
        value = entry.get(key, default)
        if not isinstance(value, bool):
            raise GraphConfigError(f"{where}: '{key}' must be true or false, got {value!r}")
        flags[key] = value
    delay = entry.get("respawn_delay", 1.0)
    if not isinstance(delay, (int, float)) or isinstance(delay, bool):
        raise GraphConfigError(f"{where}: 'respawn_delay' must be a number of seconds")
    try:
        return NodeSpec(
            name=entry["name"], package=package, executable=str(entry.get("executable", entry["name"])),
            module=entry["module"], parameters=tuple(flat), params_files=tuple(files),
            remappings=tuple(remaps), arguments=tuple(str(a) for a in args_raw),
            env=tuple((str(k), str(v)) for k, v in env_raw.items()), respawn_delay_s=float(delay), **flags)
    except GraphConfigError as error:
        raise GraphConfigError(f"{where}: {error}") from error


def parse_graph_config(data: Any, source: Path | str = "<graph>") -> GraphConfig:
    """Validate a loaded YAML document.

    Raises:
        GraphConfigError: naming ``source`` and the offending key.
    """
    source = Path(source)
    if not isinstance(data, Mapping) or "graph" not in data:
        raise GraphConfigError(f"{source}: top-level key 'graph' is missing")
    graph = data["graph"]
    if not isinstance(graph, Mapping):
        raise GraphConfigError(f"{source}: 'graph' must be a mapping")
    unknown = sorted(set(graph) - _GRAPH_KEYS)
    if unknown:
        raise GraphConfigError(f"{source}: graph: unknown key(s) {unknown}; known: {sorted(_GRAPH_KEYS)}")
    use_sim_time = graph.get("use_sim_time", False)
    if not isinstance(use_sim_time, bool):
        raise GraphConfigError(f"{source}: graph.use_sim_time must be true or false")
    nodes_raw = graph.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        raise GraphConfigError(f"{source}: graph.nodes must be a non-empty list")
    timeouts = {}
    for key in ("ready_timeout", "stop_timeout"):
        value = graph.get(key, 30.0 if key == "ready_timeout" else 5.0)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise GraphConfigError(f"{source}: graph.{key} must be a number of seconds")
        timeouts[key + "_s"] = float(value)
    namespace = graph.get("namespace", "")
    if not isinstance(namespace, str) or not _NAMESPACE.match(namespace.rstrip("/")):
        raise GraphConfigError(f"{source}: graph.namespace {namespace!r} is not an absolute ROS namespace (/a/b)")
    nodes = tuple(_parse_node(e, i, {"use_sim_time": use_sim_time}, source) for i, e in enumerate(nodes_raw))
    nodes = tuple(replace(n, namespace=namespace.rstrip("/")) for n in nodes)
    try:
        return GraphConfig(nodes=nodes, name=str(graph.get("name", source.stem)), source=source, **timeouts)
    except GraphConfigError:
        raise


def load_graph_config(path: Path | str) -> GraphConfig:
    """Read and validate a graph YAML file.

    Raises:
        GraphConfigError: missing file, bad YAML or an invalid key (the message names both).
    """
    path = Path(path)
    if not path.is_file():
        raise GraphConfigError(f"{path}: no such graph configuration")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise GraphConfigError(f"{path}: invalid YAML: {error}") from error
    return parse_graph_config(data, path)


def _param_value_text(value: Any) -> str:
    """A parameter value as rcl parses it on the command line (YAML; JSON is YAML)."""
    return json.dumps(value)


def ros_arguments(node: NodeSpec, inline_params_file: Path | None = None) -> list[str]:
    """The ``--ros-args ...`` part of a node's command line.

    Args:
        node: The node.
        inline_params_file: A file holding the inline parameters (see
            :func:`write_inline_params`); when None they are passed as ``-p name:=value``.
    """
    args = ["--ros-args", "-r", f"__node:={node.name}",
            "-p", f"use_sim_time:={'true' if node.use_sim_time else 'false'}"]
    if node.namespace:
        args += ["-r", f"__ns:={node.namespace}"]
        if node.use_sim_time:  # this robot's stand-in publishes <ns>/clock
            args += ["-r", f"/clock:={node.namespace}/clock"]
    for path in node.params_files:
        args += ["--params-file", str(path)]
    if inline_params_file is not None:
        args += ["--params-file", str(inline_params_file)]
    else:
        for name, value in node.parameters:
            args += ["-p", f"{name}:={_param_value_text(value)}"]
    for src, dst in node.remappings:
        args += ["-r", f"{src}:={dst}"]
    return args


def inline_params_yaml(node: NodeSpec) -> str:
    """The inline parameters in ``/NAME: ros__parameters:`` form."""
    nested: dict[str, Any] = {}
    for name, value in node.parameters:
        level = nested
        parts = name.split(".")
        for part in parts[:-1]:
            level = level.setdefault(part, {})
        level[parts[-1]] = value
    return yaml.safe_dump({f"{node.namespace}/{node.name}": {"ros__parameters": nested}}, sort_keys=False)


def write_inline_params(node: NodeSpec, directory: Path) -> Path | None:
    """Write the node's inline parameters to ``directory/NAME.params.yaml`` (None if it has none)."""
    if not node.parameters:
        return None
    path = Path(directory) / f"{node.name}.params.yaml"
    path.write_text(inline_params_yaml(node), encoding="utf-8")
    return path


def node_command(node: NodeSpec, python: str | None = None, inline_params_file: Path | None = None) -> list[str]:
    """The full command line that starts ``node`` with ``python -m``.

    Args:
        node: The node.
        python: Interpreter (default: the running one).
        inline_params_file: See :func:`ros_arguments`.
    """
    return [python or sys.executable, "-m", node.module, *node.arguments,
            *ros_arguments(node, inline_params_file)]


def launch_node_kwargs(node: NodeSpec) -> dict[str, Any]:
    """Keyword arguments of ``launch_ros.actions.Node`` for ``node`` (used by graph.launch.py).

    ``required`` is returned as its own key: the launch file turns it into ``on_exit=Shutdown()``.
    """
    params: list[Any] = [str(p) for p in node.params_files]
    inline = {name: value for name, value in node.parameters}
    inline["use_sim_time"] = node.use_sim_time
    params.append(inline)
    kwargs: dict[str, Any] = {
        "package": node.package,
        "executable": node.executable,
        "name": node.name,
        "namespace": node.namespace,
        "parameters": params,
        "remappings": list(node.remappings) + (
            [("/clock", f"{node.namespace}/clock")] if node.namespace and node.use_sim_time else []),
        "arguments": list(node.arguments),
        "output": "screen",
        "respawn": node.respawn,
        "respawn_delay": node.respawn_delay_s,
        "required": node.required,
    }
    if node.env:
        kwargs["additional_env"] = dict(node.env)
    return kwargs
