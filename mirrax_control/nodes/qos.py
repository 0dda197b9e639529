"""The QoS profiles of the control loop's topics (msg_docs: "Why these QoS")."""
from __future__ import annotations

from rclpy.qos import QoSProfile, ReliabilityPolicy

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # goals, diagnostics
# Pose, joint_states and commands: only the newest matters. A deeper queue is taken one message
# per executor turn, so on a busy machine a node would read (or execute) a backlog of old ones.
LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # measurements
COMMANDS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)   # wheel and leg commands
