"""DxlBus against a status packet that comes late: it answers no other instruction.

The SDK flushes the input before each transmission and matches a status by the servo ID alone;
a status arriving after the flush (an earlier instruction's, late on a busy machine) used to be
taken for the answer (the rig's "servo ID 1 is model 21248"). Here the late status is put on
the line right after the flush, so no timing is involved. References: XM430-W350 e-Manual
(model number 1020, Return Delay Time 250 at delivery, Present Position at power-up 2048 here).
"""
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from dxl_fixtures import emulated_bus

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel import protocol as pr
from mirrax_control.dynamixel.bus import BusError, DxlBus
from mirrax_control.dynamixel.emulator import Emulator

MARGIN_MS = 5000.0  # every case here is answered: the SDK returns on the answer, not the timeout


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[tuple[Emulator, DxlBus]]:
    with emulated_bus(tmp_path, ids=[1, 2]) as emulator:
        bus = DxlBus(emulator.port, 1000000, latency_ms=0.0, margin_ms=MARGIN_MS)
        bus.open()
        try:
            yield emulator, bus
        finally:
            bus.close()


def late_after_flush(emulator: Emulator, bus: DxlBus, frame: bytes) -> None:
    """Put `frame` on the line just after the next transmission's flush (once)."""
    port, flush = bus._port, bus._port.clearPort

    def flush_then_late() -> None:
        flush()
        port.clearPort = flush
        os.write(emulator._fds[0], frame)  # the master side: it reaches the port's input

    port.clearPort = flush_then_late


@pytest.mark.parametrize("late_params", [b"", bytes(4)])  # a write's status, a 4-byte read's
def test_ping_takes_its_own_status(rig, late_params: bytes) -> None:
    emulator, bus = rig
    late_after_flush(emulator, bus, pr.encode_status(1, 0, late_params))
    assert bus.ping(1) == 1020
    assert bus.ping(2) == 1020


def test_read_takes_its_own_status(rig) -> None:
    emulator, bus = rig
    late_after_flush(emulator, bus, pr.encode_status(1, 0, (1000).to_bytes(4, "little")))
    assert bus.read(1, ct.RETURN_DELAY_TIME) == 250
    late_after_flush(emulator, bus, pr.encode_status(1, 0))
    assert bus.read_block(1, ct.PRESENT_POSITION.address, 4) == (2048).to_bytes(4, "little")
    late_after_flush(emulator, bus, pr.encode_status(2, 0, bytes([7])))  # another servo's
    assert bus.read(1, ct.RETURN_DELAY_TIME) == 250


def test_stuffed_status_and_error_status(rig) -> None:
    _emulator, bus = rig
    value = 0xFFFDFFFF  # little-endian FF FF FD FF: stuffed both ways
    bus.write(1, ct.HOMING_OFFSET, ct.to_signed(value, 4))
    assert bus.read(1, ct.HOMING_OFFSET) == ct.to_signed(value, 4)
    # a read past the control table: an error status without the parameters is the answer
    with pytest.raises(BusError, match="servo ID 1: .RxPacketError. Writing or Reading is not available"):
        bus.read_block(1, 1000, 4)
