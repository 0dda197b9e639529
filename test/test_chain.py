"""setpoint_node + driver_node + the emulated servo chain: a goal on goal_pose moves the wheels.

Both nodes run as subprocesses over real DDS; the driver talks to the emulator through
dynamixel_sdk on a pty and closes the loop with its wheel odometry (pose_source odom).
"""
import math
import os
import subprocess
import sys
from pathlib import Path

import rclpy
from dxl_fixtures import DriverProcess, emulated_bus, ros_env, wait_for
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from mirrax_control.dynamixel import control_table as ct

DOMAIN = 64
ROOT = Path(__file__).resolve().parents[1]
# The emulated servos start at position 2048 (pi/3 at the 3:1 output): offsets put both legs at 0.
LEG_AT_START = 2048 / 4096 * 2 * math.pi / 3.0
OFFSETS = [0.0, 0.0, 0.0, 0.0, -LEG_AT_START, -LEG_AT_START]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def test_goal_pose_moves_the_emulated_wheels(tmp_path: Path) -> None:
    with emulated_bus(tmp_path) as emulator:
        # legs limited to 1.9 rad: the leg_angle rule then reads phi = 0 (the U shape) at
        # power-up, inside its window (-0.094, 1.894) rad (README: leg angles at power-up)
        driver = DriverProcess(emulator.port, tmp_path / "driver.log", DOMAIN,
                               position_offset=OFFSETS, timeout_margin_ms=100.0,
                               init_timeout_margin_ms=2000.0,
                               leg_position_min=[-0.1, -1.9], leg_position_max=[1.9, 0.1])
        log = open(tmp_path / "setpoint.log", "w")  # noqa: SIM115 (closed below)
        setpoint = subprocess.Popen(
            [sys.executable, "-m", "mirrax_control.nodes.setpoint_node", "--ros-args",
             "--params-file", str(ROOT / "config" / "mirrax.yaml")],
            stdout=log, stderr=subprocess.STDOUT, env=ros_env(DOMAIN), cwd=ROOT)
        context = Context()
        rclpy.init(context=context, domain_id=DOMAIN)
        node = rclpy.create_node("chain_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        odom: list[Odometry] = []
        node.create_subscription(Odometry, "odom", odom.append, qos_profile_sensor_data)
        goal_pub = node.create_publisher(PoseStamped, "goal_pose", QoSProfile(depth=10))

        def spin(seconds: float) -> None:
            executor.spin_once(timeout_sec=seconds)

        def wheel_goals() -> list[int]:
            raw = [emulator.value(i, ct.GOAL_VELOCITY) for i in (1, 2, 3, 4)]
            return [v - (1 << 32) if v >= 1 << 31 else v for v in raw]

        try:
            assert wait_for(lambda: odom, 60.0, spin=spin), "no odom from the driver:\n" + driver.output()
            assert wheel_goals() == [0, 0, 0, 0]  # no goal yet: the safe command
            goal = PoseStamped()
            goal.header.frame_id = "odom"
            goal.pose.position.x = 0.3
            goal.pose.orientation.w = 1.0

            def moving() -> bool:
                goal_pub.publish(goal)
                return all(v > 0 for v in wheel_goals())

            assert wait_for(moving, 60.0, poll=0.1, spin=spin), \
                f"wheels did not move: {wheel_goals()}\n" + (tmp_path / "setpoint.log").read_text()
            x0 = odom[-1].pose.pose.position.x
            assert wait_for(lambda: odom[-1].pose.pose.position.x > x0 + 0.01, 30.0, spin=spin), \
                "odometry did not advance towards the goal"
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
            setpoint.terminate()
            try:
                setpoint.wait(10.0)
            except subprocess.TimeoutExpired:
                setpoint.kill()
            log.close()
            driver.stop()


