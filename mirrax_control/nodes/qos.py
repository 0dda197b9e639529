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


MAX_SKEW = 0.1  # s a stamp may be ahead of this node's clock before it is named a clock fault


def publish_time(now: float, clock_ns: int, stamp_ns: int) -> tuple[float, str]:
    """When a message taken at `now` (time.monotonic()) was published, from its DDS source
    timestamp `stamp_ns` and this node's system clock `clock_ns`, and what is wrong with the
    stamp ('' when nothing). A message that waited in a queue or for the CPU is that much older,
    however old: an old command is stale, never fresh. Without a stamp, or with one ahead of the
    clock (two machines' clocks apart), the arrival time stands in."""
    if stamp_ns <= 0:
        return now, ""
    age = 1e-9 * (clock_ns - stamp_ns)
    if age < 0.0:
        problem = (f"source_timestamp {stamp_ns} ns is {-age:.3f} s ahead of this node's clock"
                   " (clocks apart?): aged from its arrival") if age < -MAX_SKEW else ""
        return now, problem
    problem = (f"source_timestamp {stamp_ns} ns is {age:.2f} s old: stale (if it was sent just "
               "now, the clocks of two machines are that far apart)") if age > 1.0 else ""
    return now - age, problem


def published_at(node: Any, info: dict[str, int]) -> float:
    """publish_time of a message taken now, with rclpy's MessageInfo; a bad stamp is logged."""
    when, problem = publish_time(time.monotonic(), node.get_clock().now().nanoseconds,
                                 info.get("source_timestamp", 0))
    if problem:
        node.get_logger().error(problem, throttle_duration_sec=5.0)
    return when
