"""Managed (lifecycle) nodes: the server-side guard and the client that ``ros2 lifecycle`` is.

:func:`refuse_invalid_transitions`: this rclpy's ``change_state`` service raises out of the
executor on a transition the current state does not offer (``activate`` while unconfigured),
which ends the node; rclcpp answers ``success: false``.  The guard answers as rclcpp does.
:class:`LifecycleClient`: ``change_state`` / ``get_state`` of one node through its services, on
a finite spin (the graph of ``run_experiment`` and the tests arm the controller with it).
The states and what the controller does in each: docs/protocol.md, "Lifecycle".
"""
from __future__ import annotations

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import Executor
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node

from .runtime import RCLError, spin_until

#: Seconds a lifecycle service call may take (discovery included) before it counts as failed.
SERVICE_TIMEOUT = 5.0


def refuse_invalid_transitions(node: LifecycleNode) -> None:
    """Make ``node``'s ``change_state`` service answer ``success: false`` (and log one line) for a
    transition its current state does not offer, instead of raising out of the executor."""
    service = node._service_change_state       # created by LifecycleNode(enable_communication_interface=True)
    handle = service.callback

    def guarded(request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
        try:
            return handle(request, response)
        except RCLError:
            state = node._state_machine.current_state[1]
            asked = request.transition.label or f"id {request.transition.id}"
            node.get_logger().warning(f"lifecycle transition {asked} refused: not available in state {state!r}")
            response.success = False
            return response

    service.callback = guarded


class LifecycleClient:
    """``change_state`` and ``get_state`` of the managed node ``target`` (fully qualified name),
    called from ``node`` and answered while ``executor`` spins (it must hold both nodes, or the
    target must run elsewhere)."""

    def __init__(self, node: Node, target: str, executor: Executor):
        self.target = target
        self._executor = executor
        self._change = node.create_client(ChangeState, f"{target}/change_state")
        self._get = node.create_client(GetState, f"{target}/get_state")

    def wait_for_services(self, timeout: float = SERVICE_TIMEOUT) -> bool:
        """Whether both services are matched within ``timeout`` s."""
        return spin_until(self._executor, lambda: self._change.service_is_ready() and self._get.service_is_ready(),
                          timeout)

    def _call(self, client, request, timeout: float):
        if not self.wait_for_services(timeout):
            raise TimeoutError(f"{self.target}: lifecycle services not available within {timeout:g} s")
        future = client.call_async(request)
        if not spin_until(self._executor, future.done, timeout):
            raise TimeoutError(f"{self.target}: no answer from {client.srv_name} within {timeout:g} s")
        return future.result()

    def change_state(self, transition: str, timeout: float = SERVICE_TIMEOUT) -> bool:
        """Request ``transition`` by label (``configure``, ``activate``, ``deactivate``, ``cleanup``,
        ``shutdown``), as ``ros2 lifecycle set`` does; whether the node made it."""
        request = ChangeState.Request(transition=Transition(label=transition))
        return bool(self._call(self._change, request, timeout).success)

    def get_state(self, timeout: float = SERVICE_TIMEOUT) -> str:
        """The node's current state label (``unconfigured``, ``inactive``, ``active``, ``finalized``)."""
        return self._call(self._get, GetState.Request(), timeout).current_state.label

    def require(self, *transitions: str, timeout: float = SERVICE_TIMEOUT) -> None:
        """Make each of ``transitions`` in turn; RuntimeError naming the first one refused."""
        for transition in transitions:
            if not self.change_state(transition, timeout):
                raise RuntimeError(f"{self.target}: lifecycle transition {transition!r} failed "
                                   f"(state {self.get_state(timeout)!r})")

    def destroy(self, node: Node) -> None:
        """Destroy the two clients (created on ``node``)."""
        node.destroy_client(self._change)
        node.destroy_client(self._get)
