"""Reading ROS parameters whose value may be left unset (typed arrays with no default)."""

from __future__ import annotations

from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter


def declare_optional_array(node: Node, name: str, kind: Parameter.Type) -> list:
    """Declare an array parameter without a default and return its value (``[]`` if unset).

    An unset array means "use the built-in choice" (e.g. no torque limit, every reference):
    rclpy cannot infer the type of an empty default, so the parameter is declared by type.

    Parameters
    ----------
    node : rclpy.node.Node
    name : str
        Parameter name.
    kind : rclpy.parameter.Parameter.Type
        E.g. ``Parameter.Type.DOUBLE_ARRAY`` or ``Parameter.Type.STRING_ARRAY``.
    """
    node.declare_parameter(name, kind)
    try:
        return list(node.get_parameter(name).value)
    except ParameterUninitializedException:
        return []


def declare_optional_floats(node: Node, name: str) -> list[float]:
    """:func:`declare_optional_array` for a ``double[]`` parameter."""
    return [float(v) for v in declare_optional_array(node, name, Parameter.Type.DOUBLE_ARRAY)]
