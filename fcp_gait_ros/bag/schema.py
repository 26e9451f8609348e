"""Message definitions and type hashes of installed ROS 2 interfaces, as rosbag2 Jazzy writes them.

:func:`full_text` ports rosbag2_cpp's ``LocalMessageDefinitionSource::get_full_text``: the
root type's ``.msg`` file byte for byte, then each dependency once, depth-first in sorted
order, after ``"\n"``, 80 ``=`` and ``MSG: pkg/Type``; ``.idl`` files when a ``.msg`` is
missing (docs/bags.md, "Schema text", also says why not ``rosbags``' ``generate_msgdef``).
Files are found in ``<prefix>/share/<pkg>/`` for the ``AMENT_PREFIX_PATH`` prefixes (the pip
wheels set none), the interpreter's prefix and the package module's prefix.
:func:`topic_type_hash` reads the RIHS01 hash from rosidl's ``<Type>.json``.  No rclpy.
"""
from __future__ import annotations

import functools
import importlib
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

from fcp_gait_ros.bag.errors import UnknownTypeError

__all__ = [
    "DELIMITER_LINE", "split_type_name", "canonical_type_name", "share_directories",
    "find_interface_file", "message_definition", "full_text", "topic_type_hash", "get_message_class", "has_header",
]

#: exactly 80 '=' (rosbag2: LocalMessageDefinitionSource::delimiter)
DELIMITER_LINE = "=" * 80

# rosbag2: PACKAGE_TYPENAME_REGEX, MSG_FIELD_TYPE_REGEX, IDL_FIELD_TYPE_REGEX, PRIMITIVE_TYPES
_PACKAGE_TYPENAME_RE = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_FIELD_TYPE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8",
    "int16", "uint16", "int32", "uint32", "int64", "uint64", "string"})
_MAX_RECURSION_DEPTH = 50  # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH

_MSG, _IDL = "msg", "idl"


class _DefinitionNotFound(Exception):
    pass


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'msg', 'Type')``."""
    parts = type_name.strip().split("/")
    if len(parts) == 3 and all(parts) and parts[1] in ("msg", "srv", "action"):
        return parts[0], parts[1], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    raise UnknownTypeError(f"not a ROS 2 type name: {type_name!r} (expected pkg/msg/Type)")


def canonical_type_name(type_name: str) -> str:
    """``'std_msgs/Header'`` -> ``'std_msgs/msg/Header'`` (the schema name rosbag2 uses)."""
    pkg, kind, name = split_type_name(type_name)
    return f"{pkg}/{kind}/{name}"


@functools.cache
def share_directories(package: str) -> tuple[Path, ...]:
    """The ``share/<package>`` directories that may hold the package's interfaces, in the
    order they are searched: prefixes whose ament index registers the package first (what
    ``ament_index_cpp::get_package_share_directory`` returns), then any other."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    for location in getattr(spec, "submodule_search_locations", None) or ():
        parents = Path(location).resolve().parents   # <prefix>/lib/pythonX.Y/site-packages/<package>
        if len(parents) > 3:
            prefixes.append(parents[3])
    prefixes = list(dict.fromkeys(prefixes))
    marked = [p / "share" / package for p in prefixes
              if (p / "share/ament_index/resource_index/packages" / package).is_file()]
    return tuple(marked + [p / "share" / package for p in prefixes
                           if (p / "share" / package).is_dir() and p / "share" / package not in marked])


def find_interface_file(package: str, subfolder: str, name: str, extension: str) -> Path | None:
    """``find_interface_file('std_msgs', 'msg', 'Header', '.msg')`` -> the installed file."""
    for share in share_directories(package):
        candidate = share / subfolder / f"{name}{extension}"
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def _load_spec(topic_type: str, fmt: str) -> tuple[str, tuple[str, ...]]:
    """(text, sorted dependencies) of one definition, as rosbag2's load_message_spec."""
    match = _PACKAGE_TYPENAME_RE.match(topic_type)
    if not match:
        raise _DefinitionNotFound(topic_type)  # rosbag2: TypenameNotUnderstoodError
    package, name = match.group(1), match.group(2)
    subfolder = "srv" if "/srv/" in topic_type else "msg"
    path = find_interface_file(package, subfolder, name, ".msg" if fmt == _MSG else ".idl")
    if path is None:
        raise _DefinitionNotFound(topic_type)
    text = path.read_bytes().decode("utf-8")   # (rosbag2: bytes into a std::string, no newline translation)
    if fmt == _MSG:
        deps = {t if "/" in t else f"{package}/{t}" for t in _MSG_FIELD_TYPE_RE.findall(text)
                if t not in _PRIMITIVE_TYPES}
    else:
        deps = set(_IDL_FIELD_TYPE_RE.findall(text))
    return text, tuple(sorted(deps))


def _delimiter(topic_type: str, fmt: str) -> str:
    return f"{DELIMITER_LINE}\n{'MSG' if fmt == _MSG else 'IDL'}: {topic_type}\n"


def _root_name(type_name: str) -> str:
    # rosbag2 is given the topic type as the graph reports it: pkg/msg/Type
    return canonical_type_name(type_name) if type_name.count("/") == 1 else type_name


@functools.cache
def full_text(type_name: str) -> tuple[str, str]:
    """(encoding, text) of a type, exactly ``LocalMessageDefinitionSource::get_full_text``:
    encoding ``ros2msg`` (or ``ros2idl`` when some .msg file is missing but .idl files exist).

    Raises :class:`UnknownTypeError` when the type's definition is not installed (where
    rosbag2 raises DefinitionNotFoundError and writes an empty schema)."""
    root = _root_name(type_name)
    if "/srv/" in root:
        raise UnknownTypeError(f"service types are not recorded: {type_name}")
    seen: set[tuple[str, str]] = set()

    def append_recursive(topic_type: str, fmt: str, depth: int) -> str:
        if depth <= 0:
            raise UnknownTypeError(f"reached max recursion depth resolving definition of {root}")
        text, deps = _load_spec(topic_type, fmt)
        parts = [text]
        for dep in deps:
            if (dep, fmt) not in seen:
                seen.add((dep, fmt))
                parts += ["\n", _delimiter(dep, fmt), append_recursive(dep, fmt, depth - 1)]
        return "".join(parts)

    try:
        return "ros2msg", append_recursive(root, _MSG, _MAX_RECURSION_DEPTH)
    except _DefinitionNotFound:
        pass
    try:
        return "ros2idl", _delimiter(root, _IDL) + append_recursive(root, _IDL, _MAX_RECURSION_DEPTH)
    except _DefinitionNotFound as err:
        raise UnknownTypeError(f"message type {type_name} is not installed (no definition of {err} found)") from None


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of an installed type (see module docstring)."""
    encoding, text = full_text(type_name)
    if encoding != "ros2msg":
        raise UnknownTypeError(f"{type_name}: only an .idl definition is installed")
    return text


@functools.cache
def topic_type_hash(type_name: str) -> str:
    """RIHS01 hash string of an installed type (``RIHS01_<64 hex>``), '' if unavailable."""
    try:
        pkg, kind, name = split_type_name(type_name)
    except UnknownTypeError:
        return ""
    path = find_interface_file(pkg, kind, name, ".json")
    try:
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"] if path else []
        return next((str(e.get("hash_string", "")) for e in hashes if e.get("type_name") == f"{pkg}/{kind}/{name}"), "")
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        return ""


@functools.cache
def get_message_class(type_name: str):
    """The generated Python class of a type; :class:`UnknownTypeError` if not installed."""
    pkg, kind, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise UnknownTypeError(f"message type {pkg}/{kind}/{name} is not installed "
                               f"(no Python module {pkg}.{kind}.{name})") from None


@functools.cache
def has_header(type_name: str) -> bool:
    """True if the type's first field is a ``std_msgs/Header``: its CDR bytes then start,
    after the 4-byte encapsulation header, with the stamp (int32 sec, uint32 nanosec)."""
    try:
        fields = getattr(get_message_class(type_name), "_fields_and_field_types", {})
    except UnknownTypeError:
        return False
    return next(iter(fields.values()), None) == "std_msgs/Header"
