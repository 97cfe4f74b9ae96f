"""A stand-in for the parts of the ROS 2 launch / launch_ros API that launch/hip.launch.py uses.

``ros2 launch`` cannot be installed here (no ros-jazzy-launch wheel on PyPI), so the tests load
the launch file against these classes: they record the actions and resolve the substitutions
and conditions as launch does (LaunchConfiguration from the declared arguments, yaml rules for a
substituted parameter value with '' kept as a string, ParameterValue(value_type=str) kept as
text, PythonExpression evaluated). :func:`installed` puts them in ``sys.modules`` for a test.
"""
from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


@dataclass
class Context:
    arguments: dict[str, str]
    share: dict[str, Path]           # package -> its share directory (FindPackageShare)


class Substitution:
    def perform(self, context: Context) -> str:
        raise NotImplementedError


def perform(value: Any, context: Context) -> str:
    """A text, a substitution or a list of either, as one string."""
    if isinstance(value, str):
        return value
    if isinstance(value, Substitution):
        return value.perform(context)
    if isinstance(value, (list, tuple)):
        return "".join(perform(v, context) for v in value)
    raise TypeError(f"not a substitution: {value!r}")


class LaunchConfiguration(Substitution):
    def __init__(self, variable_name: str):
        self.variable_name = variable_name

    def perform(self, context: Context) -> str:
        if self.variable_name not in context.arguments:
            raise KeyError(f"launch configuration {self.variable_name!r} was never declared")
        return context.arguments[self.variable_name]


class PathJoinSubstitution(Substitution):
    def __init__(self, substitutions: list):
        self.substitutions = substitutions

    def perform(self, context: Context) -> str:
        return os.path.join(*(perform(s, context) for s in self.substitutions))


class PythonExpression(Substitution):
    def __init__(self, expression: list):
        self.expression = expression

    def perform(self, context: Context) -> str:
        return str(eval(perform(self.expression, context), {}, {}))


class FindPackageShare(Substitution):
    def __init__(self, package: str):
        self.package = package

    def perform(self, context: Context) -> str:
        return str(context.share[self.package])


class DeclareLaunchArgument:
    def __init__(self, name: str, *, default_value: Any = None, description: str = "", choices=None):
        self.name, self.default_value, self.description, self.choices = name, default_value, description, choices


class IfCondition:
    def __init__(self, predicate_expression: Any):
        self.predicate_expression = predicate_expression

    def evaluate(self, context: Context) -> bool:
        text = perform(self.predicate_expression, context).strip().lower()
        if text not in ("true", "1", "false", "0"):
            raise ValueError(f"IfCondition: {text!r} is not a boolean")
        return text in ("true", "1")


class ParameterValue:
    def __init__(self, value: Any, *, value_type: type | None = None):
        self.value, self.value_type = value, value_type


class Node:
    def __init__(self, *, executable: str, package: str | None = None, name: str | None = None,
                 namespace: Any = None, parameters: list | None = None, condition: IfCondition | None = None,
                 output: str | None = None, remappings: list | None = None, arguments: list | None = None):
        self.executable, self.package, self.name, self.namespace = executable, package, name, namespace
        self.parameters, self.condition, self.output = list(parameters or []), condition, output
        self.remappings, self.arguments = remappings, arguments


class LifecycleNode(Node):
    """launch_ros's LifecycleNode of Jazzy: name and namespace required, no autostart argument."""

    def __init__(self, *, name: Any, namespace: Any, **kwargs):
        super().__init__(name=name, namespace=namespace, **kwargs)


class LaunchDescription:
    def __init__(self, initial_entities: list | None = None):
        self.entities = list(initial_entities or [])


def _parameter_value(value: Any, context: Context) -> Any:
    """One parameter value as launch_ros evaluates it (yaml rules for substitutions)."""
    if isinstance(value, ParameterValue):
        text = perform(value.value, context)
        return text if value.value_type is str else yaml.safe_load(text)
    if isinstance(value, (bool, int, float)) or (isinstance(value, str)):
        return value
    text = perform(value, context)
    return "" if text == "" else yaml.safe_load(text)


@dataclass
class ResolvedNode:
    """A Node action as it would start: its fully resolved arguments."""

    executable: str
    package: str
    name: str
    namespace: str
    parameter_files: list[Path] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)   # the dicts, later ones winning
    lifecycle: bool = False                                      # a LifecycleNode action


def resolve(description: LaunchDescription, overrides: dict[str, str], share: dict[str, Path]) -> list[ResolvedNode]:
    """The Node actions that would start with the launch arguments ``overrides``."""
    declared = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    unknown = set(overrides) - set(declared)
    if unknown:
        raise KeyError(f"not launch arguments: {sorted(unknown)}")
    context = Context({}, share)
    for name, arg in declared.items():
        value = overrides.get(name)
        if value is None:
            if arg.default_value is None:
                raise KeyError(f"launch argument {name!r} has no default and was not given")
            value = perform(arg.default_value, context)
        if arg.choices is not None and value not in arg.choices:
            raise ValueError(f"{name}:={value} is not one of {arg.choices}")
        context.arguments[name] = value
    nodes = []
    for entity in description.entities:
        if not isinstance(entity, Node) or (entity.condition is not None and not entity.condition.evaluate(context)):
            continue
        node = ResolvedNode(entity.executable, entity.package, entity.name or entity.executable,
                            perform(entity.namespace, context) if entity.namespace is not None else "",
                            lifecycle=isinstance(entity, LifecycleNode))
        for group in entity.parameters:
            if isinstance(group, dict):
                node.parameters.update({perform(k, context): _parameter_value(v, context) for k, v in group.items()})
            else:
                node.parameter_files.append(Path(perform(group, context)))
        nodes.append(node)
    return nodes


_MODULES = {
    "launch": {"LaunchDescription": LaunchDescription},
    "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument},
    "launch.conditions": {"IfCondition": IfCondition},
    "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration, "PathJoinSubstitution": PathJoinSubstitution,
                             "PythonExpression": PythonExpression},
    "launch_ros": {},
    "launch_ros.actions": {"Node": Node, "LifecycleNode": LifecycleNode},
    "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
    "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
}


@contextlib.contextmanager
def installed():
    """These classes as the ``launch`` and ``launch_ros`` modules while the block runs."""
    saved = {name: sys.modules.get(name) for name in _MODULES}
    try:
        for name, attributes in _MODULES.items():
            module = types.ModuleType(name)
            module.__dict__.update(attributes)
            sys.modules[name] = module
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def load_launch_description(path: Path) -> LaunchDescription:
    """Import the launch file ``path`` against the stub and call its generate_launch_description()."""
    with installed():
        spec = importlib.util.spec_from_file_location(f"launch_file_{path.stem.replace('.', '_')}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription), description
    return description
