"""The emulator answers dynamixel_sdk's own calls over a pty, as an XM430-W350 chain would.

The emulator thread shares this process's GIL and the machine's cores: a status packet may
come seconds late on a busy machine (a niced run at load 20 timed a ping out after 0.5 s). The
port's status timeout is a hang guard only, 10 s, as the SDK returns on the answer; the cases
that expect no answer (a missing ID, a dropped status, a silenced servo, a corrupt broadcast)
wait SILENT_MARGIN_MS, as no answer ever comes. Motion is checked by direction here and
by exact numbers in test_dxl_servo_model.py (explicit dt, no wall clock).
"""
import termios
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from dxl_fixtures import emulated_bus, wait_for
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel import protocol as pr
from mirrax_control.dynamixel.bus import DxlPort
from mirrax_control.dynamixel.emulator import Emulator

TIMEOUT_MARGIN_MS = 10_000.0  # hang guard for the answered cases
SILENT_MARGIN_MS = 50.0       # for the cases that expect no answer at all


@contextmanager
def silent(port: DxlPort) -> Iterator[None]:
    """The next transfers expect no status packet: a short timeout."""
    port.margin_ms = SILENT_MARGIN_MS
    try:
        yield
    finally:
        port.margin_ms = TIMEOUT_MARGIN_MS


@pytest.fixture
def bus(tmp_path: Path) -> Iterator[tuple[Emulator, PortHandler, PacketHandler]]:
    with emulated_bus(tmp_path) as emulator:
        port = DxlPort(emulator.port, latency_ms=16.0, margin_ms=TIMEOUT_MARGIN_MS)
        assert port.setBaudRate(1000000)
        try:
            yield emulator, port, PacketHandler(2.0)
        finally:
            port.closePort()


def test_ping_read_write(bus) -> None:
    _emulator, port, ph = bus
    for dxl_id in range(1, 7):
        assert ph.ping(port, dxl_id) == (ct.MODEL_NUMBER_XM430_W350, COMM_SUCCESS, 0)
    with silent(port):
        assert ph.ping(port, 9)[1] == COMM_RX_TIMEOUT
    assert ph.read1ByteTxRx(port, 1, ct.RETURN_DELAY_TIME.address) == (250, COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ct.RETURN_DELAY_TIME.address, 0) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, ct.OPERATING_MODE.address, ct.MODE_VELOCITY) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address, ct.to_unsigned(-120, 4)) == (COMM_SUCCESS, 0)
    value, result, error = ph.read4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address)
    assert (ct.to_signed(value, 4), result, error) == (-120, COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 1, ct.PRESENT_INPUT_VOLTAGE.address) == (120, COMM_SUCCESS, 0)


def test_access_rules(bus) -> None:
    emulator, port, ph = bus
    assert ph.write1ByteTxRx(port, 2, ct.TORQUE_ENABLE.address, 1) == (COMM_SUCCESS, 0)
    # EEPROM is locked while torque is on: access error, value unchanged
    assert ph.write1ByteTxRx(port, 2, ct.OPERATING_MODE.address, 1) == (COMM_SUCCESS, ct.ERROR_ACCESS)
    assert emulator.value(2, ct.OPERATING_MODE) == ct.MODE_POSITION
    assert ph.write1ByteTxRx(port, 2, ct.TORQUE_ENABLE.address, 0) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 2, ct.OPERATING_MODE.address, 1) == (COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 2, ct.MODEL_NUMBER.address, 1) == (COMM_SUCCESS, ct.ERROR_ACCESS)
    assert ph.write2ByteTxRx(port, 2, ct.GOAL_VELOCITY.address, 1) == (COMM_SUCCESS, ct.ERROR_DATA_LENGTH)
    assert ph.write1ByteTxRx(port, 2, ct.OPERATING_MODE.address, 2) == (COMM_SUCCESS, ct.ERROR_DATA_RANGE)
    assert ph.write4ByteTxRx(port, 2, ct.GOAL_VELOCITY.address, 351) == (COMM_SUCCESS, ct.ERROR_DATA_LIMIT)
    assert (2, ct.OPERATING_MODE.address, ct.ERROR_ACCESS) in emulator.rejected_writes


def test_sync_write_read_and_dynamics(bus) -> None:
    emulator, port, ph = bus
    for dxl_id in (1, 2):
        ph.write1ByteTxRx(port, dxl_id, ct.OPERATING_MODE.address, ct.MODE_VELOCITY)
        ph.write1ByteTxRx(port, dxl_id, ct.TORQUE_ENABLE.address, 1)
    ph.write4ByteTxRx(port, 5, ct.PROFILE_VELOCITY.address, 200)
    ph.write1ByteTxRx(port, 5, ct.TORQUE_ENABLE.address, 1)
    write = GroupSyncWrite(port, ph, ct.GOAL_VELOCITY.address, 4)
    for dxl_id, value in ((1, 100), (2, -100)):
        write.addParam(dxl_id, list(ct.to_unsigned(value, 4).to_bytes(4, "little")))
    assert write.txPacket() == COMM_SUCCESS
    goal = GroupSyncWrite(port, ph, ct.GOAL_POSITION.address, 4)
    goal.addParam(5, list((2048 + 1000).to_bytes(4, "little")))
    assert goal.txPacket() == COMM_SUCCESS
    read = GroupSyncRead(port, ph, ct.FAST_READ_ADDRESS, ct.FAST_READ_LENGTH)
    for dxl_id in range(1, 7):
        read.addParam(dxl_id)
    assert wait_for(lambda: emulator.value(2, ct.PRESENT_VELOCITY) == -100, 10.0)
    assert read.txRxPacket() == COMM_SUCCESS
    p0 = [ct.to_signed(read.getData(i, ct.PRESENT_POSITION.address, 4), 4) for i in (1, 2)]
    assert ct.to_signed(read.getData(2, ct.PRESENT_VELOCITY.address, 4), 4) == -100

    def turned() -> bool:  # both motors a few degrees on, each its own way
        assert read.txRxPacket() == COMM_SUCCESS
        p = [ct.to_signed(read.getData(i, ct.PRESENT_POSITION.address, 4), 4) for i in (1, 2)]
        return p[0] - p0[0] > 50 and p[1] - p0[1] < -50

    assert wait_for(turned, 10.0)
    assert wait_for(lambda: emulator.value(5, ct.PRESENT_POSITION) == 3048, 10.0)


def test_bad_crc_gets_crc_error_status(bus) -> None:
    emulator, port, ph = bus
    frame = bytearray(pr.encode(3, pr.INST_READ, bytes([132, 0, 4, 0])))
    frame[-1] ^= 0x55
    port.clearPort()
    port.writePort(bytes(frame))
    port.setPacketTimeoutMillis(TIMEOUT_MARGIN_MS)
    rx, result = ph.rxPacket(port, False)
    assert result == COMM_SUCCESS and rx[4] == 3 and rx[8] == ct.ERROR_CRC
    # a corrupt broadcast gets no reply at all
    broadcast = bytearray(pr.encode(pr.BROADCAST_ID, pr.INST_PING))
    broadcast[-2] ^= 0x01
    port.writePort(bytes(broadcast))
    port.setPacketTimeoutMillis(SILENT_MARGIN_MS)
    assert ph.rxPacket(port, False)[1] == COMM_RX_TIMEOUT
    assert emulator.crc_errors == 2


def test_byte_stuffed_values_round_trip(bus) -> None:
    emulator, port, ph = bus
    value = 0xFFFDFFFF  # little-endian FF FF FD FF: stuffed in the write and in the status
    assert ph.write4ByteTxRx(port, 4, ct.HOMING_OFFSET.address, value) == (COMM_SUCCESS, 0)
    assert emulator.value(4, ct.HOMING_OFFSET) == ct.to_signed(value, 4)
    assert ph.read4ByteTxRx(port, 4, ct.HOMING_OFFSET.address) == (value, COMM_SUCCESS, 0)


def test_bus_watchdog(bus) -> None:
    emulator, port, ph = bus
    ph.write1ByteTxRx(port, 1, ct.OPERATING_MODE.address, ct.MODE_VELOCITY)
    ph.write1ByteTxRx(port, 1, ct.TORQUE_ENABLE.address, 1)
    ph.write4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address, 80)
    ph.write1ByteTxRx(port, 1, ct.BUS_WATCHDOG.address, 2)  # 40 ms
    assert wait_for(lambda: emulator.value(1, ct.BUS_WATCHDOG) == -1, 10.0)
    assert emulator.value(1, ct.GOAL_VELOCITY) == 0
    assert ph.read4ByteTxRx(port, 1, ct.PRESENT_VELOCITY.address) == (0, COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address, 80) == (COMM_SUCCESS, ct.ERROR_DATA_RANGE)
    # e-Manual, Bus Watchdog(98): 0 clears the Bus Watchdog Error; a new time (1..127) does not
    # (the register keeps reading -1 and the goals stay read-only)
    ph.write1ByteTxRx(port, 1, ct.BUS_WATCHDOG.address, 5)
    assert ph.read1ByteTxRx(port, 1, ct.BUS_WATCHDOG.address) == (0xFF, COMM_SUCCESS, 0)  # -1
    assert ph.write4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address, 80) == (COMM_SUCCESS, ct.ERROR_DATA_RANGE)
    assert ph.write1ByteTxRx(port, 1, ct.BUS_WATCHDOG.address, 0) == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, ct.BUS_WATCHDOG.address) == (0, COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, ct.GOAL_VELOCITY.address, 80) == (COMM_SUCCESS, 0)


def test_fault_injection(bus) -> None:
    emulator, port, ph = bus
    emulator.drop_status(1, dxl_id=2)
    with silent(port):
        assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 2)[1] == COMM_SUCCESS
    emulator.corrupt_status(1)
    assert ph.ping(port, 1)[1] == COMM_RX_CORRUPT
    emulator.silence(3)
    read = GroupSyncRead(port, ph, ct.FAST_READ_ADDRESS, ct.FAST_READ_LENGTH)
    for dxl_id in range(1, 7):
        read.addParam(dxl_id)
    with silent(port):
        assert read.txRxPacket() == COMM_RX_TIMEOUT
    emulator.silence(3, False)
    assert read.txRxPacket() == COMM_SUCCESS
    ph.write1ByteTxRx(port, 6, ct.TORQUE_ENABLE.address, 1)
    emulator.set_hardware_error(6, 0x20)  # overload: in Shutdown (63), so torque goes off
    _model, result, error = ph.ping(port, 6)
    assert result == COMM_SUCCESS and error & ct.ERROR_ALERT
    assert ph.read1ByteTxRx(port, 6, ct.HARDWARE_ERROR_STATUS.address)[0] == 0x20
    assert emulator.value(6, ct.TORQUE_ENABLE) == 0
    assert ph.reboot(port, 6) == (COMM_SUCCESS, ct.ERROR_ALERT)
    assert ph.read1ByteTxRx(port, 6, ct.HARDWARE_ERROR_STATUS.address) == (0, COMM_SUCCESS, 0)
    emulator.latency_s = 0.010
    start = time.monotonic()
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    assert time.monotonic() - start >= 0.010
    emulator.latency_s = 0.0


def test_port_closes_and_reopens(bus, tmp_path: Path) -> None:
    emulator, port, ph = bus
    emulator.close_port()
    assert not (tmp_path / "dxl").exists()
    with pytest.raises((OSError, termios.error)):  # SerialException is an OSError
        ph.ping(port, 1)
    port.is_using = False
    port.closePort()
    emulator.reopen_port()
    fresh = DxlPort(emulator.port, latency_ms=16.0, margin_ms=TIMEOUT_MARGIN_MS)
    assert fresh.setBaudRate(1000000)
    assert ph.ping(fresh, 1)[1] == COMM_SUCCESS
    fresh.closePort()
