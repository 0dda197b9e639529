"""setpoint_node's parameters: a bad one at start exits naming it, run-time changes are validated
(locally and over the set_parameters service), the packaged parameter file loads and matches the
declared defaults. Domain ids 18-20."""
import os
import subprocess
import sys

import pytest
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_helpers import ros
from setpoint_helpers import (
    CONFIG,
    ROOT,
    make_node,
)

from mirrax_control.config import read_parameters
from mirrax_control.nodes import mock_driver_node, ros_params, setpoint_node


@pytest.mark.parametrize("args, name", [
    (["-p", "controller.eta:=-1.0"], "controller.eta"),
    (["-p", "controller.balance_model:=tipping"], "controller.balance_model"),
    (["-p", "rate_hz:=10.0"], "controller.dt"),
    (["-p", "controller.u_lim:=[2.0, 1.5, 1.5, 1.5, 0.8, 0.8]"], "controller.u_lim"),
    (["-p", "controller.eta:=10"], "controller.eta"),
    (["-p", "trigger:=clock"], "trigger: expected one of input, timer, got 'clock'"),
])
def test_bad_parameter_at_start_exits_naming_it(args, name):
    env = {**os.environ, "ROS_DOMAIN_ID": "18", "PYTHONPATH": f"{ROOT}{os.pathsep}"
           f"{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-m", "mirrax_control.nodes.setpoint_node", "--ros-args",
                           *args], check=False, capture_output=True, text=True, timeout=30, env=env)
    assert proc.returncode == 2
    assert name in proc.stderr, proc.stderr


def test_runtime_parameter_changes_validated():
    with ros(19) as r:
        node = make_node(r)
        assert node.set_parameters([Parameter("controller.eta", value=-1.0)])[0].successful is False
        result = node.set_parameters([Parameter("controller.u_lim", value=[2.0, 1.5, 1.5, 1.5, 0.8, 0.8])])[0]
        assert not result.successful and "u_lim_max" in result.reason
        result = node.set_parameters([Parameter("controller.balance_model", value="tipping")])[0]
        assert not result.successful and "controller.balance_model" in result.reason
        assert not node.set_parameters([Parameter("robot.wheel_radius", value=0.1)])[0].successful
        assert node.params.eta == 10.0 and node.get_parameter("controller.eta").value == 10.0
        assert node.params.balance_model == "support_line"

        client = r.probe.create_client(SetParameters, "/setpoint_node/set_parameters")
        assert r.spin_until(client.service_is_ready, 5.0)

        def call(*params):
            future = client.call_async(SetParameters.Request(
                parameters=[p.to_parameter_msg() for p in params]))
            assert r.spin_until(future.done, 5.0)
            return future.result().results[0]

        result = call(Parameter("controller.balance_margin", value=-0.1))
        assert not result.successful and node.params.balance_margin == 0.035
        old = node.controller
        assert call(Parameter("controller.eta", value=5.0)).successful
        assert node.params.eta == 5.0 and node.controller is not old and node.controller.params.eta == 5.0
        assert call(Parameter("controller.enable_balance", value=False)).successful
        assert not node.params.enable_balance
        assert call(Parameter("goal_tolerance_xy", value=0.1)).successful
        assert node.logic.tolerances.xy == 0.1


def test_packaged_parameter_file_loads_and_matches_the_declared_defaults():
    doc = yaml.safe_load(CONFIG.read_text())
    assert list(doc) == ["/**"]  # one block: a node-specific section would beat -p (README)
    flat = read_parameters()
    nodes = [{name: default for name, (default, _) in module.NODE_PARAMETERS.items()}
             for module in (setpoint_node, mock_driver_node)]
    for own in nodes:
        assert {name: flat[name] for name in own} == own
    # one block: a shared name means one value; scan_offset, the lidar mount, is one by design
    # (and command_timeout, the robot's, which setpoint_node's prediction uses)
    assert set(nodes[0]) & set(nodes[1]) == {"scan_offset", "command_timeout"}
    for key in set(flat) - set(nodes[0]) - set(nodes[1]):  # every core key has its own description
        assert key in ros_params.ROBOT_SPECS or key in ros_params.CONTROLLER_SPECS \
            or key in ros_params.PLANNING_SPECS or key in ros_params.UNCERTAINTY_SPECS, key
    with ros(20) as r:
        node = make_node(r, "--ros-args", "--params-file", str(CONFIG))
        assert node.get_parameter("rate_hz").value == 20.0
        assert node.get_parameter("controller.eta").value == 10.0
        assert node.get_parameter("robot.wheel_leg").value == [1, 1, 2, 2]
        descriptor = node.describe_parameter("controller.eta")
        assert descriptor.floating_point_range[0].to_value == 100.0
        assert node.describe_parameter("robot.wheel_radius").read_only

