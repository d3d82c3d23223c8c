"""Reading ROS parameters whose value may be left unset (typed arrays with no default)."""

from __future__ import annotations

from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter


def declare_optional_floats(node: Node, name: str) -> list[float]:
    """Declare a ``double[]`` parameter without a default and return its value (``[]`` if unset).

    An unset array means "use the built-in choice" (e.g. no torque limit, the default arm):
    rclpy cannot infer the type of an empty default, so the parameter is declared by type.
    """
    node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY)
    try:
        return [float(v) for v in node.get_parameter(name).value]
    except ParameterUninitializedException:
        return []
