"""ROS-style parameter YAML files (``node: ros__parameters: ...``) read without rclpy.

The same files load into the ROS nodes (``--ros-args --params-file``) and into the pure-core
engine of ``run_experiment``.  Keys may name a node (``/**/controller``, ``/left_hip/controller``)
or all nodes (``/**``); nested mappings are flattened with dots as rcl does.  rcl takes a bare
``controller`` for ``/controller``, the node in the root namespace only, so the files in
``config/`` write ``/**/controller``: they then hold in any namespace (``-r __ns:=/left_hip``).
This reader matches a key by the node name it ends with, whatever the namespace.  Which groups
a node declares is the ROS layer's table (:mod:`circhyd_ros.ros.node_params`).
A file over :data:`MAX_PARAMETER_FILE_BYTES` is refused before it is parsed.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Mapping

import yaml

from .params import ParameterError, ParameterGroup

#: Largest parameter file read, in bytes: 14 times ``config/defaults.yaml`` with every comment.
#: Parsing one this size takes well under a second; a larger file is refused unread.
MAX_PARAMETER_FILE_BYTES = 256 * 1024


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """YAML 1.1 safe loading (libyaml, as rcl parses, where PyYAML has it), but ``1e-12`` is a
    float, as rcl's parameter parser reads it, and anchors/aliases are refused, as rcl refuses
    them (an alias re-used at every level would expand exponentially)."""

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        if node in self.constructed_objects or node in self.recursive_objects:
            raise yaml.constructor.ConstructorError(
                None, None, "anchors and aliases (&name, *name) are not supported in a parameter file", node.start_mark)
        return super().construct_object(node, deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def check_parameter_file_size(path: str | Path) -> None:
    """ParameterError if the file at ``path`` holds more than :data:`MAX_PARAMETER_FILE_BYTES`
    (a file that cannot be examined passes: whoever reads it says why)."""
    try:
        size = os.stat(path).st_size
    except (OSError, ValueError):
        return
    if size > MAX_PARAMETER_FILE_BYTES:
        raise ParameterError(f"parameter file {path} holds {size} bytes, more than the "
                             f"{MAX_PARAMETER_FILE_BYTES} a parameter file may hold")


def _yaml_reason(exc: yaml.YAMLError) -> str:
    """A PyYAML error on one line: what is wrong and where."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = " ".join(part for part in (exc.context, exc.problem) if part)
        return f"{what}{where}"
    return " ".join(str(exc).split())


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Flattened ``ros__parameters`` per node key of a parameter file.

    Raises ParameterError, on one line and naming the file, for a missing, oversized or
    unreadable file, YAML that does not parse, or a wrong layout.
    """
    path = Path(path)
    check_parameter_file_size(path)
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_PARAMETER_FILE_BYTES + 1)    # bounded even for a pipe or device
        if len(raw) > MAX_PARAMETER_FILE_BYTES:                  # grew since, or not a regular file
            raise ParameterError(f"parameter file {path} holds more than the {MAX_PARAMETER_FILE_BYTES} "
                                 "bytes a parameter file may hold")
        data = yaml.load(raw.decode("utf-8"), Loader=_Loader)
    except FileNotFoundError:
        raise ParameterError(f"parameter file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, RecursionError) as exc:
        reason = "nested too deeply" if isinstance(exc, RecursionError) else " ".join(str(exc).split())
        raise ParameterError(f"parameter file {path} is not readable YAML: {reason}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"parameter file {path} is not readable YAML: {_yaml_reason(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ParameterError(f"parameter file {path}: top level must map node names to ros__parameters")
    out = {}
    for node, body in data.items():
        if not isinstance(body, Mapping) or "ros__parameters" not in body:
            raise ParameterError(f"parameter file {path}: entry {node!r} needs a 'ros__parameters' mapping")
        params = body["ros__parameters"]
        out[str(node)] = flatten(params) if isinstance(params, Mapping) else {}
    return out


def node_values(files: Mapping[str, Mapping[str, Any]], node: str) -> dict[str, Any]:
    """The values a node named ``node`` gets: wildcard entries first, then its own."""
    merged: dict[str, Any] = {}
    for key in ("/**", "**"):
        merged.update(files.get(key, {}))
    for key, values in files.items():
        if key.lstrip("/").split("/")[-1] == node and key not in ("/**", "**"):
            merged.update(values)
    return merged


def split_groups(node: str, values: Mapping[str, Any], groups: Mapping[str, type[ParameterGroup]], *,
                 strict: bool = True) -> dict[str, dict[str, Any]]:
    """Sort flat ``prefix.name`` values into the parameter groups ``node`` declares (by prefix).

    With ``strict``, a name that belongs to no group is an error (a typo must not pass silently);
    names ROS itself owns (use_sim_time, qos_overrides.*) are always allowed.
    """
    out: dict[str, dict[str, Any]] = {prefix: {} for prefix in groups}
    unknown = []
    for name, value in values.items():
        prefix, _, field = name.rpartition(".")
        if prefix in groups and field in {s.name for s in groups[prefix].specs()}:
            out[prefix][field] = value
        elif name == "use_sim_time" or name.startswith("qos_overrides."):
            continue
        else:
            unknown.append(name)
    if unknown and strict:
        raise ParameterError(f"unknown parameter(s) for node {node}: {', '.join(sorted(unknown))}")
    return out


def read_parameter_files(paths: list[str | Path]) -> dict[str, dict[str, Any]]:
    """:func:`read_parameter_file` of each path, later files winning per node key and name."""
    files: dict[str, dict[str, Any]] = {}
    for path in paths:
        for key, values in read_parameter_file(path).items():
            files.setdefault(key, {}).update(values)
    return files


def load_groups(paths: list[str | Path], node: str,
                groups: Mapping[str, type[ParameterGroup]]) -> dict[str, ParameterGroup]:
    """Validated parameter groups (by prefix) of ``node`` from parameter files, defaults where unset."""
    result = {}
    for prefix, changes in split_groups(node, node_values(read_parameter_files(paths), node), groups).items():
        try:
            result[prefix] = groups[prefix]().updated(changes)
        except ParameterError as exc:
            where = f"{prefix}." if prefix else ""
            raise ParameterError(f"node {node}, {where}*: {exc}") from None
    return result
