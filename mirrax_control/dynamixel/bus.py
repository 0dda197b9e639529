"""The driver's bus I/O through dynamixel_sdk (PortHandler, Protocol 2.0, GroupSync*).

Every SDK call goes through `_io`, which turns a vanished port (pyserial/OS errors) into
PortLost and leaves the port usable after ANY exception (a KeyboardInterrupt from SIGINT
included); a missing or bad status packet is a BusError naming the servo and the register.

A status packet may come late (a busy computer): the SDK flushes what has arrived before each
transmission, but one arriving after that answers the next instruction to the same servo, as
the SDK matches a status by the servo ID alone (the rig's "servo ID 1 is model 21248": another
status's bytes read as a model number). So a ping or read takes only a status with its own
parameter count (or an error status, which has none).
"""
from __future__ import annotations

import os
import termios
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TypeVar

import serial
from dynamixel_sdk import (
    COMM_SUCCESS,
    INST_PING,
    INST_READ,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from dynamixel_sdk.protocol2_packet_handler import (
    PKT_ERROR,
    PKT_ID,
    PKT_INSTRUCTION,
    PKT_LENGTH_H,
    PKT_LENGTH_L,
    PKT_PARAMETER0,
)

from mirrax_control.dynamixel import control_table as ct

T = TypeVar("T")
STATUS_FIELDS = 4  # instruction, error and CRC: a status's length field minus its parameters


class BusError(RuntimeError):
    """A transaction failed (no, corrupt or error status packet)."""


class PortLost(BusError):
    """The serial port could not be opened or disappeared."""


class SyncReadError(BusError):
    """A Sync Read stopped at the first servo whose status packet was missing or corrupt."""

    def __init__(self, message: str, dxl_id: int) -> None:
        super().__init__(message)
        self.dxl_id = dxl_id


class DxlPort(PortHandler):
    """PortHandler whose status timeout uses the real USB latency instead of a fixed 16 ms."""

    def __init__(self, port_name: str, latency_ms: float, margin_ms: float) -> None:
        super().__init__(port_name)
        self.latency_ms = latency_ms
        self.margin_ms = margin_ms

    def timeout_ms(self, packet_length: int) -> float:
        """The wait for a status of `packet_length` bytes: their transmission, the USB latency
        both ways, the margin."""
        return self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + self.margin_ms

    def setPacketTimeout(self, packet_length: int) -> None:  # SDK method name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.timeout_ms(packet_length)


class DxlBus:
    def __init__(self, port: str, baudrate: int, latency_ms: float = 16.0,
                 margin_ms: float = 4.0) -> None:
        self.port_name = port
        self.baudrate = baudrate
        self._port = DxlPort(port, latency_ms, margin_ms)
        self._ph = PacketHandler(2.0)
        self.interrupted = False  # a transfer was cut short: a late status may still arrive

    def set_timeout_margin(self, margin_ms: float) -> None:
        self._port.margin_ms = margin_ms

    def status_timeout_ms(self, packet_length: int) -> float:
        return self._port.timeout_ms(packet_length)

    def open(self) -> None:
        try:
            ok = self._port.setBaudRate(self.baudrate)
        except (OSError, serial.SerialException, termios.error) as exc:
            raise PortLost(f"cannot open port {self.port_name}: {exc}") from exc
        if not ok:
            raise PortLost(f"cannot open port {self.port_name}: baud rate {self.baudrate} "
                           "is not supported by dynamixel_sdk")

    def close(self) -> None:
        try:
            if self._port.is_open:
                self._port.closePort()
        except (OSError, serial.SerialException, termios.error):
            pass
        self._port.is_open = False

    def drain(self, quiet_s: float = 0.02, limit_s: float = 0.5) -> None:
        """Discard input until the line has been quiet for quiet_s (at most limit_s)."""
        def run() -> None:
            start = last = time.monotonic()
            while time.monotonic() - last < quiet_s and time.monotonic() - start < limit_s:
                if self._port.readPort(1024):
                    last = time.monotonic()
                time.sleep(0.001)
        self._io(run)

    def _io(self, call: Callable[[], T]) -> T:
        """Run one SDK transfer. The SDK sets `is_using` for the transfer and clears it only on
        its own return paths: whatever exception leaves the call, clear it here, or every later
        transfer (the shutdown's too) fails with "Port is in use!"."""
        try:
            return call()
        except (OSError, serial.SerialException, termios.error, TypeError, AttributeError) as exc:
            raise PortLost(f"port {self.port_name} failed: {exc}") from exc
        except BaseException:
            self.interrupted = True
            raise
        finally:
            self._port.is_using = False

    def recover_from_interrupt(self) -> None:
        """After an interrupted transfer: let its status packet arrive and discard it."""
        if self.interrupted:
            self.interrupted = False
            self.drain(quiet_s=0.005, limit_s=0.05)

    def _check(self, what: str, result: int, error: int) -> None:
        if result != COMM_SUCCESS:
            raise BusError(f"{what}: {self._ph.getTxRxResult(result)}")
        if error & ~ct.ERROR_ALERT:
            raise BusError(f"{what}: {self._ph.getRxPacketError(error)}")

    def _ask(self, dxl_id: int, instruction: int, params: list[int], answer: int) -> tuple[bytes, int, int]:
        """One instruction and its status: (the status's parameters, result, error). A status of
        `dxl_id` with other than `answer` parameters and no error answers an earlier instruction:
        skipped, the wait for this one's goes on (the SDK's timeout, set at the transmission)."""
        tx = [0] * PKT_PARAMETER0 + list(params) + [0, 0]
        tx[PKT_ID], tx[PKT_INSTRUCTION] = dxl_id, instruction
        tx[PKT_LENGTH_L], tx[PKT_LENGTH_H] = (len(params) + 3) & 0xFF, (len(params) + 3) >> 8

        def transfer() -> tuple[list[int], int, int]:
            rx, result, error = self._ph.txRxPacket(self._port, tx)
            while result == COMM_SUCCESS and (
                    rx[PKT_ID] != dxl_id or (rx[PKT_LENGTH_L] | rx[PKT_LENGTH_H] << 8) - STATUS_FIELDS
                    != answer and not error & ~ct.ERROR_ALERT):
                self._port.is_using = True  # rxPacket clears it
                rx, result = self._ph.rxPacket(self._port, False)
                error = rx[PKT_ERROR] if result == COMM_SUCCESS else 0
            return rx, result, error

        rx, result, error = self._io(transfer)
        ok = result == COMM_SUCCESS
        return bytes(rx[PKT_PARAMETER0 + 1:PKT_PARAMETER0 + 1 + answer]) if ok else b"", result, error

    def ping(self, dxl_id: int) -> int:
        """Model number of `dxl_id`."""
        data, result, error = self._ask(dxl_id, INST_PING, [], 3)
        self._check(f"ping of servo ID {dxl_id} on {self.port_name} at {self.baudrate} baud",
                    result, error)
        return int.from_bytes(data[:2], "little")

    def _read(self, dxl_id: int, address: int, length: int) -> tuple[bytes, int, int]:
        return self._ask(dxl_id, INST_READ, list(address.to_bytes(2, "little") + length.to_bytes(2, "little")),
                         length)

    def read(self, dxl_id: int, reg: ct.Register) -> int:
        data, result, error = self._read(dxl_id, reg.address, reg.size)
        self._check(f"read of {reg.name} ({reg.address}) from servo ID {dxl_id}", result, error)
        return ct.decode(reg, data, reg.address)

    def write(self, dxl_id: int, reg: ct.Register, value: int) -> None:
        data = list(ct.to_unsigned(value, reg.size).to_bytes(reg.size, "little"))
        result, error = self._io(
            lambda: self._ph.writeTxRx(self._port, dxl_id, reg.address, reg.size, data))
        self._check(f"write of {reg.name} ({reg.address}) = {value} to servo ID {dxl_id}",
                    result, error)

    def reboot(self, dxl_id: int) -> None:
        result, error = self._io(lambda: self._ph.reboot(self._port, dxl_id))
        self._check(f"reboot of servo ID {dxl_id}", result, error)

    def sync_write(self, reg: ct.Register, values: Mapping[int, int]) -> None:
        """One Sync Write instruction (no status packets come back)."""
        if not values:
            return
        group = GroupSyncWrite(self._port, self._ph, reg.address, reg.size)
        for dxl_id, value in values.items():
            group.addParam(dxl_id, list(ct.to_unsigned(value, reg.size).to_bytes(reg.size, "little")))
        result = self._io(group.txPacket)
        self._check(f"sync write of {reg.name}", result, 0)

    def sync_read(self, address: int, length: int, ids: Iterable[int]) -> dict[int, bytes]:
        """One Sync Read; raises BusError unless every servo answered."""
        group = GroupSyncRead(self._port, self._ph, address, length)
        for dxl_id in ids:
            group.addParam(dxl_id)
        if not group.data_dict:
            return {}
        result = self._io(group.txRxPacket)
        if result != COMM_SUCCESS:  # the SDK stops at the first failed servo, leaving it empty
            failed = next((i for i, data in group.data_dict.items() if not data), -1)
            raise SyncReadError(f"sync read of {length} bytes at {address}: status of servo ID "
                                f"{failed}: {self._ph.getTxRxResult(result)}", failed)
        return {dxl_id: bytes(data) for dxl_id, data in group.data_dict.items()}

    def read_block(self, dxl_id: int, address: int, length: int) -> bytes:
        data, result, error = self._read(dxl_id, address, length)
        self._check(f"read of {length} bytes at {address} from servo ID {dxl_id}", result, error)
        return data


def usb_latency_timer(port: str, want_ms: int = 1) -> tuple[int | None, str, bool]:
    """Set the USB serial latency timer of `port` to `want_ms` where permitted.

    Returns (latency in ms or None for a non-USB device, message, whether to warn).
    """
    device = os.path.realpath(port)
    path = Path("/sys/bus/usb-serial/devices") / os.path.basename(device) / "latency_timer"
    if not path.exists():
        return None, f"{port} ({device}) is not a USB serial device (no {path}): latency timer skipped", False
    current = int(path.read_text().strip())
    if current <= want_ms:
        return current, f"USB latency timer of {port} is {current} ms", False
    try:
        path.write_text(f"{want_ms}\n")
    except OSError:
        return current, (f"USB latency timer of {port} is {current} ms, which adds up to "
                         f"{2 * current} ms to every read; fix: echo {want_ms} | sudo tee {path}"), True
    return want_ms, f"USB latency timer of {port} set from {current} to {want_ms} ms", False
