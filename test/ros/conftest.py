"""Launch-free ROS test harness: a private rclpy Context per test, deadline spin loops, strict teardown.

test/conftest.py sets ROS_AUTOMATIC_DISCOVERY_RANGE and a per-run ROS_DOMAIN_ID at import
time; the defaults below only matter if this directory is collected on its own.  Every test
also gets a unique namespace, so leftovers of an earlier test never meet its nodes.
"""
from __future__ import annotations

import os
import random
import time
import uuid

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from circhyd_ros.ros.runtime import make_executor  # noqa: E402


class RosHarness:
    """Nodes on one private context and one executor; everything is torn down by :meth:`close`."""

    def __init__(self, executor: str = "events"):
        self.context = Context()
        rclpy.init(context=self.context, args=[])
        self.namespace = f"/t_{uuid.uuid4().hex[:10]}"
        self.executor = make_executor(executor, self.context)
        self.nodes: list[Node] = []
        self._clients: dict[str, AsyncParameterClient] = {}
        self._probe: Node | None = None

    def add(self, factory, **kwargs):
        """``factory(context=..., namespace=<test namespace>, **kwargs)``, added to the executor."""
        kwargs.setdefault("namespace", self.namespace)
        return self.adopt(factory(context=self.context, **kwargs))

    def adopt(self, node: Node) -> Node:
        """A node already built on :attr:`context`, added to the executor and torn down with it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kwargs) -> Node:
        """A plain node ``name`` in the test namespace."""
        return self.add(lambda **kw: Node(name, **kw), **kwargs)

    @property
    def probe(self) -> Node:
        """A plain node for test publishers, subscriptions and clients."""
        if self._probe is None:
            self._probe = self.node("probe")
        return self._probe

    def spin_until(self, predicate, timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return bool(predicate())
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, future, timeout: float = 5.0):
        assert self.spin_until(future.done, timeout), "service call timed out"
        return future.result()

    def parameter_client(self, node: Node) -> AsyncParameterClient:
        name = node.get_fully_qualified_name()
        if name not in self._clients:
            client = AsyncParameterClient(self.probe, name)
            assert self.spin_until(client.services_are_ready, 5.0), f"parameter services of {name} not ready"
            self._clients[name] = client
        return self._clients[name]

    def set_parameters(self, node: Node, **values):
        """Through the node's set_parameters service (what ``ros2 param set`` does): the results."""
        client = self.parameter_client(node)
        params = [Parameter(name.replace("__", "."), value=v) for name, v in values.items()]
        return self.wait(client.set_parameters(params)).results

    def set_parameters_atomically(self, node: Node, values: dict):
        client = self.parameter_client(node)
        params = [Parameter(name, value=v) for name, v in values.items()]
        return self.wait(client.set_parameters_atomically(params)).result

    def get_parameters(self, node: Node, *names: str):
        client = self.parameter_client(node)
        values = self.wait(client.get_parameters(list(names))).values
        return [parameter_value_to_python(v) for v in values]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes.clear()
        self.context.try_shutdown()


@pytest.fixture
def ros():
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
