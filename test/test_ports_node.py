"""setpoint_node with a port from its obstacles_file, over real DDS (domain id 77): the port's
walls reach the world and its support reaches the balance rows."""
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import ros
from setpoint_helpers import FakeRobot, diag_values, goal, make_node, moving
from std_msgs.msg import Float64MultiArray

from mirrax_control.modes import Mode
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC

STRAIGHT = np.array([0.75, 0.0, 0.0, math.pi / 2, -math.pi / 2])  # in the tube, 5 mm each side


def test_port_from_the_obstacles_file_holds_the_straight_robot(tmp_path):
    world = tmp_path / "port.yaml"
    world.write_text("angles: degrees\nports: [{x: 0.0, y: 0.0, yaw: 0.0, width: 0.15}]\n")
    with ros(77) as r:
        node = make_node(r, obstacles_file=str(world), initial_goal_legs=list(STRAIGHT[3:]))
        FakeRobot(r.probe, q=STRAIGHT)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        legs = r.listen(Float64MultiArray, LEG_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        goal(r, x=0.9)  # deeper in the tube, legs straight
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last)
                            and len(legs.messages) >= 5 and diags.last is not None, 5.0)
        values = diag_values(diags.last)
        world = next(s for s in diags.last.status if s.name.endswith(": world"))
        assert {kv.key: kv.value for kv in world.values}["walls"] == "4"  # tube sides, facility wall
        # 5 mm each side; 0.1 mm for the pose the node predicts to its cycle's time (it moves)
        assert abs(float(values["min_clearance"]) - 0.005) < 1e-4
        # Held by the tube, h_b - R = d_b - R_max < 0: the balance row is not at its bound (without
        # the relaxation h_b = d_b > 0, and its row binds, demanding dh_b/dt <= -eta_b d_b).
        recent = [diag_values(m).get("active") for m in diags.messages[-5:]]
        assert any(recent) and not any("balance" in a for a in recent if a), recent
        assert np.isfinite(np.array([m.data for m in legs.messages[-5:]])).all()
