"""ROS-style parameter YAML files (``node: ros__parameters: ...``) read without rclpy.

The same files load into the ROS nodes (``--ros-args --params-file``) and into the pure-core
engine of ``run_experiment``.  Keys may name a node (``/**/controller``, ``/left_hip/controller``)
or all nodes (``/**``); nested mappings are flattened with dots as rcl does.  rcl takes a bare
``controller`` for ``/controller``, the node in the root namespace only, so the files in
``config/`` write ``/**/controller``: they then hold in any namespace (``-r __ns:=/left_hip``).
This reader matches a key by the node name it ends with, whatever the namespace.  Which groups
a node declares is the ROS layer's table (:mod:`circhyd_ros.ros.node_params`).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

import yaml

from .params import ParameterError, ParameterGroup


class _Loader(yaml.SafeLoader):
    """YAML 1.1 safe loading, but ``1e-12`` is a float, as rcl's parameter parser reads it."""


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


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Flattened ``ros__parameters`` per node key of a parameter file.

    Raises ParameterError with the file name for unreadable YAML or a wrong layout.
    """
    path = Path(path)
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)
    except FileNotFoundError:
        raise ParameterError(f"parameter file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParameterError(f"parameter file {path} is not readable YAML: {exc}") from None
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
