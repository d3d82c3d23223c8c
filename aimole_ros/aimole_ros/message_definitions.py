"""Complete ``ros2msg`` message definitions, read from the installed ``.msg`` files.

A bag's schema must let a reader that has never seen the type decode it, so it carries the
*complete* definition: the type's own ``.msg`` text first, then every nested type it uses
(recursively), each preceded by a line of 80 ``=`` and a line ``MSG: pkg/msg/Name``. That is the
``ros2msg`` encoding rosbag2 documents (``docs/message_definition_encoding.md``) and that
``rosbags`` and ``mcap-ros2-support`` parse. The text comes from the ``.msg`` files installed in
the packages' share directories (found through the ament index), never from a hand-written copy,
so a changed message definition can never disagree with its bag schema.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80

#: Primitive field types of the ROS 2 interface definition language (no definition to embed).
PRIMITIVE_TYPES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)

_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Name`` for ``pkg/msg/Name`` or ``pkg/Name``.

    Raises
    ------
    ValueError
        If the name is not a message type name.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f"not a ROS 2 message type name (pkg/msg/Name): {type_name!r}")
    return f"{match.group(1)}/msg/{match.group(2)}"


def _share_directories(package: str) -> list[Path]:
    """Candidate share directories of ``package``: the ament index first, then the prefixes."""
    candidates: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import (  # only usable when the index is on the path
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            candidates.append(Path(get_package_share_directory(package)))
        except PackageNotFoundError:
            pass
    # Without a sourced environment (plain venv), the generated Python package still sits in
    # <prefix>/lib/pythonX.Y/site-packages/<pkg>; its share directory is <prefix>/share/<pkg>.
    try:
        module = importlib.import_module(package)
    except ImportError:
        module = None
    module_file = getattr(module, "__file__", None)
    if module_file:
        for parent in Path(module_file).resolve().parents:
            candidates.append(parent / "share" / package)
    candidates.append(Path(sys.prefix) / "share" / package)
    return candidates


@lru_cache(maxsize=None)
def interface_file(type_name: str, suffix: str = ".msg") -> Path:
    """Path of the installed interface file (``.msg`` or ``.json``) of a message type.

    Raises
    ------
    LookupError
        If no installed package provides it.
    """
    package, _, name = normalize_type_name(type_name).split("/")
    searched = []
    for share in _share_directories(package):
        path = share / "msg" / f"{name}{suffix}"
        searched.append(str(path))
        if path.is_file():
            return path
    raise LookupError(
        f"no installed definition for {type_name} (looked for {', '.join(searched[:4])}); "
        "source the ROS environment (scripts/ros_env.sh) or install the package"
    )


def field_types(msg_text: str, package: str) -> list[str]:
    """Nested (non-primitive) message types used by a ``.msg`` text, as ``pkg/msg/Name``.

    Constants (``uint8 X = 1``) are primitive and therefore never returned; array suffixes and
    string bounds are ignored; a type without a package is relative to ``package``.
    """
    found: set[str] = set()
    for raw_line in msg_text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        type_token = re.split(r"[\[<]", line.split()[0], maxsplit=1)[0]
        if type_token in PRIMITIVE_TYPES:
            continue
        if "/" not in type_token:
            type_token = f"{package}/{type_token}"
        found.add(normalize_type_name(type_token))
    return sorted(found)


@lru_cache(maxsize=None)
def full_message_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition text of a message type (see the module docstring).

    Dependencies are appended depth first, in sorted order, each once, like rosbag2's MCAP
    storage plugin does.
    """
    root = normalize_type_name(type_name)
    seen = {root}

    def text_with_dependencies(current: str) -> str:
        text = interface_file(current).read_text(encoding="utf-8")
        result = text
        for dependency in field_types(text, current.split("/")[0]):
            if dependency in seen:
                continue
            seen.add(dependency)
            result += f"\n{SEPARATOR}\nMSG: {dependency}\n" + text_with_dependencies(dependency)
        return result

    return text_with_dependencies(root)


@lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash that rosidl generated for the type, or ``""`` if absent."""
    root = normalize_type_name(type_name)
    try:
        description = json.loads(interface_file(root, ".json").read_text(encoding="utf-8"))
    except (LookupError, ValueError):
        return ""
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == root:
            return str(entry.get("hash_string", ""))
    return ""


def message_class(type_name: str) -> type:
    """Import the generated Python class of a message type (``pkg/msg/Name``).

    Raises
    ------
    LookupError
        If the package's Python bindings are not importable.
    """
    package, _, name = normalize_type_name(type_name).split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError) as error:
        raise LookupError(
            f"cannot import the Python class of {type_name}: {error}; source scripts/ros_env.sh"
        ) from None


def type_name_of(message_class_or_instance: object) -> str:
    """``pkg/msg/Name`` of a generated message class or instance."""
    cls = message_class_or_instance if isinstance(message_class_or_instance, type) else type(
        message_class_or_instance
    )
    module = cls.__module__.split(".")
    if len(module) < 2 or module[1] != "msg":
        raise ValueError(f"{cls!r} is not a generated ROS 2 message class")
    return f"{module[0]}/msg/{cls.__name__}"
