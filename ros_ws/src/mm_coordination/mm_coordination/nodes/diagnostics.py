"""A node's status on its own topic and on ``/diagnostics``, the aggregator's convention.

diagnostic_aggregator, ``rqt_robot_monitor`` and Foxglove's diagnostics panel read the absolute
``/diagnostics`` topic only; the node's own status topic (relative, e.g. ``mm/status``) stays for
the tools and tests that read one node. On ``/diagnostics`` each status is named
``<fully qualified node name>: <status name>``, so two robots in one domain do not collide.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

DIAGNOSTICS_TOPIC = "/diagnostics"


def aggregator_copy(msg: DiagnosticArray, node_name: str) -> DiagnosticArray:
    """``msg`` with every status name prefixed by ``node_name`` (for ``/diagnostics``)."""
    return DiagnosticArray(header=msg.header, status=[
        DiagnosticStatus(level=s.level, name=f"{node_name}: {s.name}", message=s.message,
                         hardware_id=s.hardware_id, values=list(s.values))
        for s in msg.status])


class StatusPublisher:
    """Publishes a DiagnosticArray on ``topic`` and a named copy on ``/diagnostics``."""

    def __init__(self, node: Node, topic: str, depth: int = 10) -> None:
        self._own = node.create_publisher(DiagnosticArray, topic, depth)
        self._all = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, depth)
        self._name = node.get_fully_qualified_name()

    @property
    def topic_name(self) -> str:
        """The node's own status topic, resolved (namespace and remappings applied)."""
        return self._own.topic_name

    def publish(self, msg: DiagnosticArray) -> None:
        self._own.publish(msg)
        self._all.publish(aggregator_copy(msg, self._name))
