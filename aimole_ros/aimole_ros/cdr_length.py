"""Exact length of a message's CDR encoding, to trim what ``serialize_message`` over-reports.

With the Jazzy Fast DDS type support, :func:`rclpy.serialization.serialize_message` returns a
buffer as long as the type support's size *estimate*, which counts alignment padding for empty
``float64`` sequences that the encoder never writes: ``sensor_msgs/JointState()`` comes back as
44 bytes although its encoding, and what DDS puts on the wire, is 36 bytes, the rest being
uninitialised memory. Strict CDR readers (``rosbags``) reject such a payload, and its trailing
bytes are not even deterministic. The encoding itself is a prefix of the buffer, so the bag
writer keeps exactly :func:`cdr_length` bytes of it.

The length follows plain CDR (XCDR1, little endian, 4-byte encapsulation header; alignment is
counted from the end of that header), walking the message through the rosidl introspection
(``SLOT_TYPES``) that every generated Python message class carries.
"""

from __future__ import annotations

from typing import Any

from rosidl_parser.definition import (
    AbstractNestedType,
    AbstractSequence,
    AbstractString,
    AbstractWString,
    Array,
    BasicType,
    NamespacedType,
)

ENCAPSULATION_HEADER = 4

_PRIMITIVE_SIZES = {
    "boolean": 1, "octet": 1, "char": 1, "wchar": 2, "uint8": 1, "int8": 1,
    "uint16": 2, "int16": 2, "uint32": 4, "int32": 4, "uint64": 8, "int64": 8,
    "float": 4, "double": 8, "long double": 16,
}


def _align(offset: int, size: int) -> int:
    alignment = min(size, 8)
    return offset + (-offset) % alignment


def _add_value(offset: int, slot_type: Any, value: Any) -> int:
    if isinstance(slot_type, BasicType):
        size = _PRIMITIVE_SIZES[slot_type.typename]
        return _align(offset, size) + size
    if isinstance(slot_type, AbstractWString):
        # Fast CDR writes a wide string as a uint32 count and 4 bytes per character.
        return _align(offset, 4) + 4 + 4 * len(value)
    if isinstance(slot_type, AbstractString):
        return _align(offset, 4) + 4 + len(value.encode("utf-8")) + 1
    if isinstance(slot_type, NamespacedType):
        return _add_struct(offset, value)
    if isinstance(slot_type, AbstractNestedType):
        items = value
        if isinstance(slot_type, AbstractSequence):
            offset = _align(offset, 4) + 4
        elif not isinstance(slot_type, Array):
            raise TypeError(f"unsupported nested type {slot_type!r}")
        element_type = slot_type.value_type
        if isinstance(element_type, BasicType):
            # Contiguous primitives: one alignment, then the packed elements (none if empty).
            size = _PRIMITIVE_SIZES[element_type.typename]
            return _align(offset, size) + size * len(items) if len(items) else offset
        for item in items:
            offset = _add_value(offset, element_type, item)
        return offset
    raise TypeError(f"unsupported field type {slot_type!r}")


def _add_struct(offset: int, message: Any) -> int:
    fields = message.get_fields_and_field_types()
    for name, slot_type in zip(fields, type(message).SLOT_TYPES):
        offset = _add_value(offset, slot_type, getattr(message, name))
    return offset


def cdr_length(message: Any) -> int:
    """Bytes of the CDR encoding of ``message``, encapsulation header included.

    Parameters
    ----------
    message
        An instance of a generated ROS 2 message class.
    """
    if not hasattr(type(message), "SLOT_TYPES"):
        raise TypeError(f"{type(message).__name__} is not a generated ROS 2 message")
    return ENCAPSULATION_HEADER + _add_struct(0, message)


def serialize_exact(message: Any) -> bytes:
    """``serialize_message(message)`` trimmed to the encoding's exact length."""
    from rclpy.serialization import serialize_message

    data = serialize_message(message)
    length = cdr_length(message)
    if length > len(data):
        raise ValueError(
            f"computed CDR length {length} exceeds the serializer's {len(data)} bytes for "
            f"{type(message).__name__}; the encoding rules here do not match the type support"
        )
    return data[:length]
