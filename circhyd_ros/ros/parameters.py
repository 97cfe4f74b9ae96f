"""ROS parameters declared from the core's parameter specs; validated with reasons; applied between steps.

:class:`NodeParameters` declares every field of a node's parameter groups
(:data:`~circhyd_ros.ros.node_params.NODE_PARAMETER_GROUPS`) as a ROS parameter named
``prefix.field`` (``field`` when the prefix is empty), with a ParameterDescriptor built from its
:class:`~circhyd_ros.core.params.ParameterSpec`: description with the unit, FloatingPointRange /
IntegerRange from the bounds, ``read_only``, allowed choices in ``additional_constraints``.

Life of a change (``ros2 param set`` is a call of the node's ``set_parameters`` service):

1. pre-set callback: an integer given for a double parameter becomes a double (policy below);
2. rclpy checks type, range and read_only against the descriptor (its reason is returned);
3. on-set callback: the change is merged into the accepted group values and validated as a
   whole (``Group.updated``, including cross-field rules such as phi_min <= phi_max); a
   rejection returns ``successful=False`` with the reason and nothing changes;
4. post-set callback: the new groups become the accepted values, the change is logged, and the
   node picks them up with :meth:`NodeParameters.take_changes` at its next sample, so a change
   applies between two steps and all parameters of one ``set_parameters_atomically`` call apply
   together.  ``set_parameters`` applies one parameter per call (rclpy), so changes that are
   only valid together (moving both projection bounds past each other) need the atomic service.

Parameters the node does not own (``use_sim_time``, ``qos_overrides.*``,
``start_type_description_service``) pass through untouched.

Int-for-double policy: **coerce**.  A double parameter given an integer (a YAML ``1``, ``ros2 param
set ... 1``) is accepted as ``1.0``, at start-up and live, the same as the core's
``Group.updated`` does; integer lists for double lists likewise.  A double for an integer
parameter, a bool for a number, and any other type mismatch are rejected with the reason.

Start-up: a parameter override (``--params-file``, ``-p``, ``parameter_overrides=``) that names no
parameter of the node raises :class:`~circhyd_ros.core.params.ParameterError` naming it (with a
close match when there is one); invalid values raise it with the reason.
"""
from __future__ import annotations

import difflib
import sys
import threading
from typing import Any, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rcl_interfaces.srv import ListParameters
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.params import ParameterError, ParameterGroup, ParameterSpec

#: Names of parameters owned by rclpy itself; never validated here.
PASS_THROUGH_NAMES = frozenset({"use_sim_time", "start_type_description_service"})
PASS_THROUGH_PREFIXES = ("qos_overrides.",)

_INT64_MAX = 2 ** 63 - 1


def is_pass_through(name: str) -> bool:
    """Whether ``name`` belongs to rclpy rather than to a parameter group."""
    return name in PASS_THROUGH_NAMES or name.startswith(PASS_THROUGH_PREFIXES)


def ros_name(prefix: str, field: str) -> str:
    """``prefix.field``, or ``field`` for the empty prefix."""
    return f"{prefix}.{field}" if prefix else field


def to_ros_value(spec: ParameterSpec, value: Any) -> Any:
    """A group value as a ROS parameter value (tuples as lists of floats, ints as floats where double)."""
    kind = spec.kind
    if kind is list:
        return [float(v) for v in value]
    if kind is float:
        return float(value)
    return value


def _format(value: float) -> str:
    return f"{value:g}"


def descriptor_for(spec: ParameterSpec, name: str) -> ParameterDescriptor:
    """ParameterDescriptor of one spec: description [unit], range, read_only, choices.

    rclpy takes the parameter's type from its value (:func:`to_ros_value` of the default)."""
    description = spec.description + (f" [{spec.unit}]" if spec.unit else "")
    constraints = []
    descriptor = ParameterDescriptor(name=name, read_only=spec.read_only)
    kind = spec.kind
    if kind in (int, float) and (spec.low is not None or spec.high is not None):
        if kind is float:
            low = -sys.float_info.max if spec.low is None else float(spec.low)
            high = sys.float_info.max if spec.high is None else float(spec.high)
            descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
        else:
            low = -_INT64_MAX if spec.low is None else int(spec.low)
            high = _INT64_MAX if spec.high is None else int(spec.high)
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        constraints.append(f"{_format(low)} <= value <= {_format(high)}" + (f" {spec.unit}" if spec.unit else ""))
    if spec.choices:
        constraints.append("one of: " + ", ".join(spec.choices))
        description += " (one of: " + ", ".join(spec.choices) + ")"
    if kind is float:
        constraints.append("finite; an integer is accepted as a double")
    elif kind is list:
        constraints.append("list of finite numbers")
    if spec.read_only:
        constraints.append("read-only: set it at start-up")
    descriptor.description = description
    descriptor.additional_constraints = "; ".join(constraints)
    return descriptor


class NodeParameters:
    """The parameter groups of one node as ROS parameters (see the module docstring).

    Parameters
    ----------
    node:
        The node, built with ``automatically_declare_parameters_from_overrides=True``: its
        overrides are then declared parameters, read through the public API.
    groups:
        Group class by ROS prefix (``""``: none); each class at most once.
    """

    #: Keyword arguments of ``Node.__init__`` a node using this class passes: every override is
    #: declared at construction, so that :meth:`__init__` can read it through the public API.
    NODE_OPTIONS = {"automatically_declare_parameters_from_overrides": True}

    @classmethod
    def of_node(cls, node: Node, groups: Mapping[str, type[ParameterGroup]]) -> NodeParameters:
        """``cls(node, groups)`` called from a node's ``__init__``: on a bad override the node is
        destroyed before the error propagates, so no half-built node is left behind."""
        try:
            return cls(node, groups)
        except Exception:
            node.destroy_node()
            raise

    def __init__(self, node: Node, groups: Mapping[str, type[ParameterGroup]]):
        self._node = node
        self._logger = node.get_logger()
        self._lock = threading.Lock()
        self._prefix: dict[type[ParameterGroup], str] = {}
        self._index: dict[str, tuple[type[ParameterGroup], ParameterSpec]] = {}
        for prefix, cls in groups.items():
            if cls in self._prefix:
                raise ValueError(f"parameter group {cls.__name__} listed twice")
            self._prefix[cls] = prefix
            for spec in cls.specs():
                name = ros_name(prefix, spec.name)
                if name in self._index:
                    raise ValueError(f"parameter {name} declared by two groups")
                self._index[name] = (cls, spec)
        self._groups = self._initial_groups()
        self._pending: dict[type[ParameterGroup], ParameterGroup] = {}
        self._declaring = True
        # Register validation before declaring: declaring runs the callbacks.
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        try:
            for cls, prefix in self._prefix.items():
                group = self._groups[cls]
                node.declare_parameters("", [
                    (ros_name(prefix, spec.name), to_ros_value(spec, getattr(group, spec.name)),
                     descriptor_for(spec, ros_name(prefix, spec.name)))
                    for spec in cls.specs()], ignore_override=True)
        finally:
            self._declaring = False

    # -- start-up ------------------------------------------------------------------------
    def _overrides(self) -> dict[str, Any]:
        """The overrides (params files, ``-p``, ``parameter_overrides=``) of this object's names,
        taken back out of rclpy's parameters: the node declared every override at construction
        (``automatically_declare_parameters_from_overrides``), untyped by any descriptor yet.
        Raises ParameterError naming an override that is no parameter of the node."""
        node = self._node
        declared = node.list_parameters([], ListParameters.Request.DEPTH_RECURSIVE).names
        unknown = sorted(n for n in declared if n not in self._index and not is_pass_through(n))
        if unknown:
            hints = []
            for n in unknown:
                close = difflib.get_close_matches(n, self._index, n=1)
                hints.append(f"{n} (did you mean {close[0]}?)" if close else n)
            raise ParameterError(f"node {node.get_name()}: unknown parameter(s) {', '.join(hints)}; "
                                 "check the parameter file or -p arguments")
        ours = [n for n in declared if n in self._index]
        values = {p.name: p.value for p in node.get_parameters(ours)}
        for name in ours:
            node.undeclare_parameter(name)       # declared again below, typed and described by its spec
        return values

    def _initial_groups(self) -> dict[type[ParameterGroup], ParameterGroup]:
        changes: dict[type[ParameterGroup], dict[str, Any]] = {cls: {} for cls in self._prefix}
        for name, value in self._overrides().items():
            cls, spec = self._index[name]
            changes[cls][spec.name] = value
        groups = {}
        for cls, prefix in self._prefix.items():
            try:
                groups[cls] = cls().updated(changes[cls])
            except ParameterError as exc:
                where = f" ({prefix}.*)" if prefix else ""
                raise ParameterError(f"node {self._node.get_name()}{where}: {exc}") from None
        return groups

    # -- rclpy callbacks -----------------------------------------------------------------
    def _pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            entry = self._index.get(p.name)
            if entry is not None:
                spec = entry[1]
                if ((spec.kind is float and p.type_ == Parameter.Type.INTEGER)
                        or (spec.kind is list and p.type_ == Parameter.Type.INTEGER_ARRAY)):
                    p = Parameter(p.name, value=to_ros_value(spec, spec.coerce(p.value)))
            out.append(p)
        return out

    def _changes(self, parameters: list[Parameter]) -> dict[type[ParameterGroup], dict[str, Any]]:
        changes: dict[type[ParameterGroup], dict[str, Any]] = {}
        for p in parameters:
            entry = self._index.get(p.name)
            if entry is None:
                continue                      # not ours: use_sim_time, qos_overrides, ...
            cls, spec = entry
            changes.setdefault(cls, {})[spec.name] = p.value      # coerced by Group.updated
        return changes

    def _candidates(self, parameters: list[Parameter]) -> dict[type[ParameterGroup], ParameterGroup]:
        """Merged, validated groups for ``parameters``; ParameterError naming the parameters."""
        out = {}
        for cls, changes in self._changes(parameters).items():
            try:
                out[cls] = self._groups[cls].updated(changes)
            except ParameterError as exc:
                names = ", ".join(ros_name(self._prefix[cls], n) for n in changes)
                raise ParameterError(f"{names} rejected: {exc}; nothing was changed") from None
        return out

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        if self._declaring:
            return SetParametersResult(successful=True)   # already validated as a whole
        for p in parameters:
            if p.name in self._index and p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f"{p.name} cannot be undeclared")
        try:
            with self._lock:
                self._candidates(parameters)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        if self._declaring:
            return
        with self._lock:
            candidates = self._candidates(parameters)
            for cls, group in candidates.items():
                old = self._groups[cls]
                self._groups[cls] = group
                self._pending[cls] = group
                for spec in cls.specs():
                    before, after = getattr(old, spec.name), getattr(group, spec.name)
                    if before != after:
                        unit = f" {spec.unit}" if spec.unit else ""
                        self._logger.info(f"parameter {ros_name(self._prefix[cls], spec.name)}: "
                                          f"{before!r} -> {after!r}{unit} (applies from the next sample)")

    # -- access --------------------------------------------------------------------------
    def value(self, cls: type[ParameterGroup]) -> ParameterGroup:
        """The accepted values of group ``cls``."""
        return self._groups[cls]

    def take_changes(self) -> dict[type[ParameterGroup], ParameterGroup]:
        """Groups changed since the last call (empty dict when none); call between two steps."""
        if not self._pending:
            return {}
        with self._lock:
            pending, self._pending = self._pending, {}
        return pending

    @property
    def names(self) -> list[str]:
        """Every ROS parameter name this object owns."""
        return list(self._index)


def parameter_overrides(groups: Mapping[str, ParameterGroup]) -> list[Parameter]:
    """ROS parameters (for ``parameter_overrides=``) that set every field of ``groups`` by prefix."""
    out = []
    for prefix, group in groups.items():
        for spec in type(group).specs():
            value = to_ros_value(spec, getattr(group, spec.name))
            out.append(Parameter(ros_name(prefix, spec.name), value=value))
    return out

