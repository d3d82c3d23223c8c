"""Node parameters: declared with a ``ParameterDescriptor`` (text, range, read-only) and read in one place.

The nodes read their parameters once, when they start, and a trial depends on every one of them
(joints, limits, timing, timeouts), so they are declared read-only: ``ros2 param set`` on a
running node is refused instead of silently changing nothing or changing a trial midway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class Param:
    """One node parameter.

    Attributes
    ----------
    name : str
        Parameter name.
    default : object
        Default value; ``None`` for an array that may stay unset (then ``kind`` gives its type).
    description : str
        What it is, with its unit (shown by ``ros2 param describe``).
    low, high : float, optional
        Allowed range of a numeric parameter (a ``FloatingPointRange`` or ``IntegerRange``).
    kind : rclpy.parameter.Parameter.Type, optional
        Type of a parameter without a default.
    read_only : bool
        Declared read-only (set at start only, through ``--ros-args`` or a parameter file).
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    kind: Parameter.Type | None = None
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        """The descriptor declared with the parameter."""
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.low is not None or self.high is not None:
            low = -math.inf if self.low is None else self.low
            high = math.inf if self.high is None else self.high
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(max(low, -2**62)), to_value=int(min(high, 2**62)), step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor


def declare_parameters(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter of a node and return their values by name.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to declare them on.
    params : sequence of Param
        Its parameters.

    Returns
    -------
    dict of str to object
        Values; an unset array without a default is ``[]``.

    Raises
    ------
    ValueError
        If a value is outside its declared range.
    """
    values: dict[str, Any] = {}
    for param in params:
        try:
            node.declare_parameter(param.name, param.kind if param.default is None
                                   else param.default, param.descriptor())
        except InvalidParameterValueException as error:
            raise ValueError(f"parameter {param.name}: {error}") from None
        try:
            values[param.name] = node.get_parameter(param.name).value
        except ParameterUninitializedException:
            values[param.name] = []
    return values

