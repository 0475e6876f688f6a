"""Declaring a node's parameters: one described, validated value per call.

Numbers are declared with dynamic typing, so that a params file may give an integer where the
default is a float (`yaw_deg: 90`); a value that is not a finite number is refused with a
ValueError naming the parameter (the node's startup error, one line).
"""

import math

from rcl_interfaces.msg import ParameterDescriptor


def declare(node, name: str, default, description: str):
    """Declare `name` on node with its default and description; return its value (a float for
    a float default)."""
    numeric = isinstance(default, float)
    descriptor = ParameterDescriptor(description=description, dynamic_typing=numeric)
    value = node.declare_parameter(name, default, descriptor).value
    if numeric:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"parameter {name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"parameter {name} must be finite, got {value!r}")
    return value
