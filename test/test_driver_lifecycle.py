"""driver_node as a managed (lifecycle) node: transitions requested over ROS with
lifecycle_msgs ChangeState / GetState, against the emulated servo chain through dynamixel_sdk;
what each transition did is read back from the emulator's registers and from the driver
process's open files (the port). Domain ids 74-75."""
from __future__ import annotations

from pathlib import Path

from dxl_fixtures import LEG_SHAFTS, DriverProcess, emulated_bus, slave_fds, wait_for
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.dynamixel import control_table as ct

WHEEL_IDS, ALL_IDS = [1, 2, 3, 4], [1, 2, 3, 4, 5, 6]
TIMEOUT = 30.0      # s, bound of every wait (a transition talks to six servos on a busy machine)
MARGIN_MS = 100.0   # status timeout margin: the emulator thread shares the cores (as test_driver_node)
WHEEL_COMMAND = 0.5  # rad/s


class Client:
    """ChangeState / GetState of /driver_node, a wheel command publisher and joint_states."""

    def __init__(self, r) -> None:
        self.r = r
        self.change = r.probe.create_client(ChangeState, "/driver_node/change_state")
        self.get = r.probe.create_client(GetState, "/driver_node/get_state")
        self.wheels = r.probe.create_publisher(Float64MultiArray, "wheel_velocity_controller/commands", 10)
        self.joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)

    def _call(self, client, request):
        assert self.r.spin_until(client.service_is_ready, TIMEOUT), f"{client.srv_name} not offered"
        future = client.call_async(request)
        assert self.r.spin_until(future.done, TIMEOUT), f"{client.srv_name}: no response"
        return future.result()

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(transition=Transition(id=transition_id))).success

    def drive(self, until, timeout: float = TIMEOUT) -> bool:
        """Publish the wheel command at 20 Hz until `until()` holds."""
        self.r.probe.create_timer(0.05, lambda: self.wheels.publish(Float64MultiArray(data=[WHEEL_COMMAND] * 4)))
        return self.r.spin_until(until, timeout)


def port_open(driver: DriverProcess, emulator) -> bool:
    """The driver process has the emulator's pty open (its file descriptors, from /proc)."""
    return slave_fds(emulator.slave_name, driver.proc.pid) > 0


def registers(emulator, reg: ct.Register, ids=ALL_IDS) -> list[int]:
    return [emulator.value(i, reg) for i in ids]


def test_transitions_do_what_they_say(tmp_path: Path) -> None:
    with emulated_bus(tmp_path, shafts=LEG_SHAFTS) as emulator, \
            DriverProcess(emulator.port, tmp_path / "driver.log", 74, autostart=False,
                          timeout_margin_ms=MARGIN_MS, init_timeout_margin_ms=2000.0) as driver, ros(74) as r:
        client = Client(r)
        assert client.state() == "unconfigured", driver.output()
        assert not port_open(driver, emulator)
        assert registers(emulator, ct.OPERATING_MODE) == [ct.MODE_POSITION] * 6  # factory: untouched

        emulator.poke(3, ct.FIRMWARE_VERSION, 37)  # older than the bus watchdog
        assert not client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.state() == "unconfigured"
        assert "configure failed: servo ID 3 (wheel3): firmware_version (6) is 37" in driver.output(), \
            driver.output()
        assert not port_open(driver, emulator)
        assert registers(emulator, ct.TORQUE_ENABLE) == [0] * 6
        emulator.poke(3, ct.FIRMWARE_VERSION, 48)

        assert client.transition(Transition.TRANSITION_CONFIGURE), driver.output()
        assert client.state() == "inactive"
        assert port_open(driver, emulator)
        assert registers(emulator, ct.OPERATING_MODE) == [ct.MODE_VELOCITY] * 4 + [ct.MODE_EXTENDED_POSITION] * 2
        assert registers(emulator, ct.TORQUE_ENABLE) == [0] * 6   # checked and set up, still limp
        count = len(client.joints.messages)
        r.spin_for(0.3)
        assert len(client.joints.messages) == count  # no cycle while inactive

        assert client.transition(Transition.TRANSITION_ACTIVATE), driver.output()
        assert client.state() == "active"
        # a servo whose start lost a status on the busy machine is started again by recover()
        # within a second (the driver's own rule): a bounded wait
        assert wait_for(lambda: registers(emulator, ct.TORQUE_ENABLE) == [1] * 6, 10.0, spin=r.spin_for), \
            registers(emulator, ct.TORQUE_ENABLE)
        assert client.drive(lambda: all(v != 0 for v in registers(emulator, ct.GOAL_VELOCITY, WHEEL_IDS))
                            and len(client.joints.messages) > count)

        # deactivate while the wheel command keeps coming: stopped when the transition returns
        assert client.transition(Transition.TRANSITION_DEACTIVATE), driver.output()
        assert registers(emulator, ct.GOAL_VELOCITY, WHEEL_IDS) == [0] * 4
        assert registers(emulator, ct.TORQUE_ENABLE) == [0] * 6
        assert client.state() == "inactive"
        r.spin_for(0.3)  # the commands keep coming; nothing is written while inactive
        assert registers(emulator, ct.GOAL_VELOCITY, WHEEL_IDS) == [0] * 4
        assert registers(emulator, ct.TORQUE_ENABLE) == [0] * 6
        assert port_open(driver, emulator)

        assert client.transition(Transition.TRANSITION_CLEANUP), driver.output()
        assert client.state() == "unconfigured"
        assert not port_open(driver, emulator)

        # again, then shut down from active: the servos are left limp, the port closed
        assert client.transition(Transition.TRANSITION_CONFIGURE), driver.output()
        assert client.transition(Transition.TRANSITION_ACTIVATE), driver.output()
        assert client.drive(lambda: all(v != 0 for v in registers(emulator, ct.GOAL_VELOCITY, WHEEL_IDS)))
        assert registers(emulator, ct.TORQUE_ENABLE) == [1] * 6
        assert client.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN), driver.output()
        assert client.state() == "finalized"
        assert registers(emulator, ct.GOAL_VELOCITY, WHEEL_IDS) == [0] * 4
        assert registers(emulator, ct.TORQUE_ENABLE) == [0] * 6
        assert not port_open(driver, emulator)


def test_configure_without_a_servo_fails_naming_it(tmp_path: Path) -> None:
    with emulated_bus(tmp_path, ids=[1, 2, 3, 4, 5], shafts={5: LEG_SHAFTS[5]}) as emulator, \
            DriverProcess(emulator.port, tmp_path / "driver.log", 75, autostart=False,
                          timeout_margin_ms=MARGIN_MS) as driver, ros(75) as r:
        client = Client(r)
        assert not client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.state() == "unconfigured"
        assert "configure failed: ping of servo ID 6 (phi2)" in driver.output(), driver.output()
        assert not port_open(driver, emulator)
        assert registers(emulator, ct.TORQUE_ENABLE, [1, 2, 3, 4, 5]) == [0] * 5
        assert client.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert client.state() == "finalized"
