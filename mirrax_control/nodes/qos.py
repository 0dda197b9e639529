"""The QoS profiles of the control loop's topics (msg_docs: "Why these QoS"), and when a message
was published."""
from __future__ import annotations

import time
from typing import Any

from rclpy.qos import QoSProfile, ReliabilityPolicy

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # goals, diagnostics
# Pose, joint_states and commands: only the newest matters. A deeper queue is taken one message
# per executor turn, so on a busy machine a node would read (or execute) a backlog of old ones.
LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # measurements
COMMANDS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)   # wheel and leg commands


def published_at(node: Any, info: dict[str, int]) -> float:
    """When a message taken now was published, on time.monotonic(): now less its age by the DDS
    source timestamp (rclpy's MessageInfo; the system clock, as the node's). A message that waited
    in a queue or for the CPU is that much older. Now when the stamp is missing, ahead or over
    1 s old (clocks of two machines apart)."""
    now = time.monotonic()
    age = 1e-9 * (node.get_clock().now().nanoseconds - info.get("source_timestamp", 0))
    return now - age if 0.0 <= age <= 1.0 else now
