"""Message definitions as rosbag2 stores them: the ``ros2msg`` schema text and the RIHS01 type hash.

:func:`message_definition` reproduces rosbag2's ``LocalMessageDefinitionSource::get_full_text``
(Jazzy): the type's ``.msg`` file from its package's share/ directory, byte for byte (comments,
blank lines and trailing newline kept), then every dependency once, depth-first, in the sorted
order of rosbag2's ``std::set``, each preceded by ``"\\n"``, a line of 80 ``=`` and
``MSG: pkg/Type``.  Field types are found with the same regular expression rosbag2 uses.  A type
without a ``.msg`` file falls back to its ``.idl`` files (encoding ``ros2idl``, ``IDL:``
delimiters, the root one included), as rosbag2 does.

:func:`type_hash` reads the ``RIHS01_...`` hash from the type description JSON the message
package installs next to the ``.msg`` file.  Neither function needs rclpy.
"""
from __future__ import annotations

import functools
import importlib
import json
import re
from pathlib import Path

SEPARATOR = "=" * 80 + "\n"
#: rosbag2's MSG_FIELD_TYPE_REGEX; in ECMAScript and in Python ``^`` (without MULTILINE) is the
#: start of the text only, and matches do not overlap in either.
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                         "int32", "uint32", "int64", "uint64", "string"})
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_2 = re.compile(rf"^({_NAME})/({_NAME})$")
_TYPE_3 = re.compile(rf"^({_NAME})/({_NAME})/({_NAME})$")
MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """No installed definition file for a message type."""


def split_type(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (package, namespace, Type); ValueError if malformed."""
    m = _TYPE_2.match(type_name)
    if m:
        return m.group(1), "msg", m.group(2)
    m = _TYPE_3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    raise ValueError(f"not a ROS message type name: {type_name!r} (expected pkg/msg/Type)")


@functools.lru_cache(maxsize=None)
def share_directory(package: str) -> Path:
    """The package's share/ directory from the ament index; DefinitionNotFoundError if absent."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError as exc:  # pragma: no cover - ament_index_python is an exec_depend
        raise DefinitionNotFoundError(f"ament_index_python unavailable: {exc}") from None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, ValueError):
        raise DefinitionNotFoundError(f"package {package!r} is not installed (AMENT_PREFIX_PATH)") from None


def _read_definition(type_name: str, extension: str) -> tuple[str, str]:
    package, namespace, name = split_type(type_name)
    path = share_directory(package) / namespace / f"{name}{extension}"
    try:
        # newline="" keeps the file's line endings as rosbag2's binary ifstream does.
        with open(path, encoding="utf-8", newline="") as f:
            return f.read(), package
    except FileNotFoundError:
        raise DefinitionNotFoundError(f"no {extension} definition for {type_name} ({path})") from None


def msg_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text as ``pkg/Type``, sorted (rosbag2's std::set)."""
    deps = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def _idl_dependencies(text: str) -> list[str]:
    return sorted({m.group(1) for m in _IDL_INCLUDE.finditer(text)})


@functools.lru_cache(maxsize=256)
def message_definition(type_name: str) -> tuple[str, str]:
    """(encoding, text) of the schema rosbag2 writes for ``type_name`` (``pkg/msg/Type``).

    Raises DefinitionNotFoundError when the type (or a dependency) is not installed and
    ValueError for a malformed name.
    """
    split_type(type_name)
    for extension, encoding, tag in ((".msg", "ros2msg", "MSG"), (".idl", "ros2idl", "IDL")):
        seen: set[str] = set()

        def full_text(name: str, depth: int) -> str:
            if depth <= 0:
                raise RecursionError(f"reached max recursion depth resolving definition of {type_name}")
            text, package = _read_definition(name, extension)
            deps = msg_dependencies(text, package) if extension == ".msg" else _idl_dependencies(text)
            out = text
            for dep in deps:
                if dep not in seen:
                    seen.add(dep)
                    out += "\n" + SEPARATOR + f"{tag}: {dep}\n" + full_text(dep, depth - 1)
            return out

        try:
            body = full_text(type_name, MAX_DEPTH)
        except DefinitionNotFoundError:
            if extension == ".msg":
                continue
            raise
        if extension == ".idl":
            body = SEPARATOR + f"IDL: {type_name}\n" + body
        return encoding, body
    raise DefinitionNotFoundError(type_name)  # pragma: no cover - loop returns or raises


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` hash of ``type_name`` from its installed type description JSON, or ""."""
    try:
        package, namespace, name = split_type(type_name)
        path = share_directory(package) / namespace / f"{name}.json"
        data = json.loads(path.read_text())
    except (DefinitionNotFoundError, ValueError, OSError):
        return ""
    full = f"{package}/{namespace}/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type`` (importlib; no rosidl_runtime_py).

    Raises ImportError (package not installed / no such type) or ValueError (malformed name).
    """
    package, namespace, name = split_type(type_name)
    module = importlib.import_module(f"{package}.{namespace}")
    try:
        cls = getattr(module, name)
    except AttributeError:
        raise ImportError(f"{package}.{namespace} has no type {name}") from None
    if not hasattr(cls, "_TYPE_SUPPORT") and not hasattr(type(cls), "__import_type_support__"):
        raise ImportError(f"{type_name} is not a ROS message class")
    return cls
