"""colcon build of the package in a temporary workspace, then the installed
lib/mirrax_control/setpoint_node runs with the installed parameter file, publishes wheel commands,
and on SIGINT sends one last safe command and exits 0. Domain id 34."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.nodes.setpoint_node import WHEEL_TOPIC

ROOT = Path(__file__).resolve().parents[1]
EXCLUDE = (".venv", "build", "install", "log", ".git", "__pycache__", "*.egg-info", ".pytest_cache",
           ".ruff_cache", "*.png")
COLCON = shutil.which("colcon") or shutil.which("colcon", path=str(Path(sys.executable).parent))


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    if COLCON is None:
        pytest.skip("colcon is not installed")
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(ROOT, ws / "src" / "mirrax_control", ignore=shutil.ignore_patterns(*EXCLUDE))
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("COLCON", "AMENT_PREFIX", "PYTHONPATH"))}
    build = subprocess.run([COLCON, "build", "--base-paths", "src", "--build-base", "B",
                            "--install-base", "I"], cwd=ws, env=clean, capture_output=True, text=True,
                           timeout=300, check=False)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return ws / "I" / "mirrax_control"


def test_installed_setpoint_node_starts_publishes_and_stops_safely(install):
    script = install / "lib" / "mirrax_control" / "setpoint_node"
    params = install / "share" / "mirrax_control" / "config" / "mirrax.yaml"
    assert script.is_file() and params.is_file()
    site = install / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    # the environment `source install/setup.bash` gives, without the source tree
    env = {**os.environ, "ROS_DOMAIN_ID": "34", "AMENT_PREFIX_PATH": str(install), "PYTHONPATH": str(site)}
    # started with SIGINT ignored, as a background job of a script starts it (sh: trap '' INT;
    # exec keeps the ignore): the node must stop on SIGINT whatever disposition it inherits
    proc = subprocess.Popen(["sh", "-c", "trap '' INT; exec \"$0\" \"$@\"", str(script),
                             "--ros-args", "--params-file", str(params)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with ros(34) as r:
            wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
            assert r.spin_until(lambda: wheels.last is not None, 30.0), "no wheel command"
            odom_pub = r.probe.create_publisher(Odometry, "odom", qos_profile_sensor_data)
            joint_pub = r.probe.create_publisher(JointState, "joint_states", qos_profile_sensor_data)

            def feed():
                odom = Odometry()
                odom.header.frame_id, odom.pose.pose.orientation.w = "odom", 1.0
                odom_pub.publish(odom)
                joint_pub.publish(JointState(name=["phi1", "phi2"], position=[0.0, 0.0]))

            r.probe.create_timer(0.02, feed)
            goal = PoseStamped()
            goal.header.frame_id, goal.pose.orientation.w = "odom", 1.0
            goal_pub = r.probe.create_publisher(PoseStamped, "goal_pose", 10)
            assert r.spin_until(lambda: goal_pub.get_subscription_count() > 0, 10.0)
            goal_pub.publish(goal)  # where it is: QPs without an active row (OSQP then prints)
            r.spin_for(0.5)
            goal.pose.position.x = 0.5
            goal_pub.publish(goal)
            assert r.spin_until(lambda: np.max(np.abs(wheels.last.data)) > 1e-3, 10.0)
            proc.send_signal(signal.SIGINT)
            sent = time.monotonic()
            exited = r.spin_until(lambda: proc.poll() is not None, 60.0)
            print(f"setpoint_node exited {time.monotonic() - sent:.2f} s after SIGINT")
            if not exited:  # what it was doing: its own log, then killed
                proc.kill()
                pytest.fail("setpoint_node still running 60 s after SIGINT:\n"
                            + proc.communicate(timeout=10)[0][-3000:])
            # its last command, acked before it exited: the safe one (nothing follows it)
            assert r.spin_until(lambda: np.all(np.array(wheels.last.data) == 0.0), 5.0), \
                "last command is not the safe one"
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.communicate(timeout=10)[0]
    assert "waiting for a goal" in output, output
    assert "Polishing" not in output, "OSQP's C prints reach the node's output"
