"""The parameter groups each ROS node declares, as (prefix, group) pairs.

The groups themselves, the node-local ones (joint name, clock mode, output clamp) included, live
in :data:`circhyd_ros.core.params.NODE_PARAMETER_GROUPS`: one table for the nodes, the parameter
files and the pure-core engine.
"""
from __future__ import annotations

from ..core.params import (DEFAULT_JOINT_NAME, NODE_PARAMETER_GROUPS, ControllerNodeParameters,  # noqa: F401
                           FilterNodeParameters, ParameterGroup, PlantNodeParameters)

#: Per node, the (ROS prefix, group) pairs it declares.
ROS_NODE_PARAMETER_GROUPS: dict[str, tuple[tuple[str, type[ParameterGroup]], ...]] = {
    node: tuple(groups.items()) for node, groups in NODE_PARAMETER_GROUPS.items()
}
