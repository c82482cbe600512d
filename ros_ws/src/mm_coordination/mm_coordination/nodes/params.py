"""Declare a node's parameters from one table: descriptors, ranges, choices, validation on set.

Replaces the usual pile of ``declare_parameter`` / ``get_parameter().value`` pairs: each node lists
its parameters once, as ``ParamSpec`` rows, and gets their values back as a dict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: Parameter name (dots allowed).
        default: Default value; its Python type fixes the parameter type.
        description: What it does, with its unit.
        low: Inclusive lower bound for numbers, or None.
        high: Inclusive upper bound for numbers, or None.
        choices: Allowed values for strings, or None.
        read_only: Only settable at start-up.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.choices:
            descriptor.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.low is not None and self.high is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)
                ]
            elif isinstance(self.default, float):
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)
                ]
        return descriptor

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable, or None."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                return f"{self.name} must be >= {self.low}, got {value}"
            if self.high is not None and value > self.high:
                return f"{self.name} must be <= {self.high}, got {value}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name} must be one of {', '.join(self.choices)}, got {value!r}"
        return None


def declare_parameters(
    node: Node,
    specs: list[ParamSpec],
    on_change: Callable[[dict[str, Any]], str | None] | None = None,
) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, validate start-up values, install a validating on-set callback.

    Args:
        node: The node.
        specs: The parameter table.
        on_change: Called with the new values of a valid set request (all parameters, updated);
            returns a reason string to reject it, or None to accept.

    Returns:
        The current values by name; the same dict is updated when parameters change.

    Raises:
        ValueError: a start-up value (from a YAML file or --ros-args) is invalid.
    """
    by_name = {spec.name: spec for spec in specs}
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
    for spec in specs:
        reason = spec.check(values[spec.name])
        if reason:
            raise ValueError(f"{node.get_name()}: invalid parameter: {reason}")

    def callback(parameters: list[Parameter]) -> SetParametersResult:
        updated = dict(values)
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            reason = spec.check(parameter.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            updated[parameter.name] = parameter.value
        if on_change is not None:
            reason = on_change(updated)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        values.update(updated)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
    return values
