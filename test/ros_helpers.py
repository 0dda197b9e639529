"""Launch-free ROS 2 tests: a fresh rclpy Context per test on its own domain, one executor, and
bounded waits (spin until a predicate holds or a deadline passes; every loop bounded in count)."""
from __future__ import annotations

import importlib
import re
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

MAX_SPINS_PER_SECOND = 5000  # bound on spin_once calls: events can wake the executor often
FLOATS = {"double", "float"}
PUB_EXAMPLE = re.compile(r"ros2 topic pub (?:--?[\w-]+(?: \w+)? )*(\S+) (\S+) \"(\{.*\})\"")


def message_class(type_name: str) -> type:
    """'geometry_msgs/PoseStamped' or 'geometry_msgs/msg/PoseStamped' -> the class."""
    package, *_, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def set_fields(msg: Any, values: dict[str, Any]) -> Any:
    """Fill a message from a YAML mapping as `ros2 topic pub` does (a stand-in for
    rosidl_runtime_py.set_message_fields): unknown fields raise, numbers are converted."""
    types = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in types:
            raise AttributeError(f"{type(msg).__name__} has no field {key!r}")
        kind = types[key]
        element = kind.removeprefix("sequence<").removesuffix(">")
        if isinstance(value, dict):
            set_fields(getattr(msg, key), value)
        elif kind.startswith("sequence<") and "/" in element:
            setattr(msg, key, [set_fields(message_class(element)(), v) for v in value])
        elif kind.startswith("sequence<"):
            setattr(msg, key, [float(v) if element in FLOATS else v for v in value])
        else:
            setattr(msg, key, float(value) if kind in FLOATS else value)
    return msg


def pub_examples(markdown: str) -> list[tuple[str, Any]]:
    """(topic, message) of every one-line `ros2 topic pub ... TOPIC TYPE "{yaml}"` example."""
    import yaml

    return [(topic, set_fields(message_class(kind)(), yaml.safe_load(payload)))
            for topic, kind, payload in PUB_EXAMPLE.findall(markdown)]


@dataclass
class Received:
    """Messages of one topic with their arrival times (time.monotonic())."""

    messages: list[Any] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def __call__(self, msg: Any) -> None:
        self.messages.append(msg)
        self.times.append(time.monotonic())

    @property
    def last(self) -> Any:
        return self.messages[-1] if self.messages else None

    def since(self, t: float) -> list[Any]:
        return [m for m, s in zip(self.messages, self.times) if s >= t]


class Ros:
    """A context, an executor and the nodes of one test."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []
        self.probe = self.add(Node("probe", context=context))

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def listen(self, msg_type: type, topic: str, qos: QoSProfile | int = 10) -> Received:
        received = Received()
        self.probe.create_subscription(msg_type, topic, received, qos)
        return received

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until predicate() is true (True) or timeout seconds pass (False)."""
        deadline = time.monotonic() + timeout
        for _ in range(int(timeout * MAX_SPINS_PER_SECOND) + 1):
            if predicate():
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))
        return predicate()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        for node in reversed(self.nodes):
            node.destroy_node()


@contextmanager
def ros(domain_id: int) -> Iterator[Ros]:
    """A fresh context on ROS domain `domain_id` (tests use 10-49), shut down on exit."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    session = None
    try:
        session = Ros(context)
        yield session
    finally:
        if session is not None:
            session.close()
        context.try_shutdown()
