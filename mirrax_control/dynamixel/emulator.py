"""A chain of emulated XM430-W350 servos speaking Protocol 2.0 on a pseudo-terminal.

The driver (or any dynamixel_sdk program) opens the pty slave, or the symlink made at `link`,
as if it were a U2D2. Implemented: ping, read, write, sync read, sync write, reboot; status
packets with the error field (alert bit 0x80 while a hardware error is set); the EEPROM lock
while torque is on (access error 0x07); Status Return Level; Return Delay Time; the bus
watchdog; Drive Mode (reverse direction, time-based profile); Homing Offset; the turn count
lost at power-up and reboot (Present Position within one turn); profile reset on a mode
change; simple dynamics. Fault injection: drop or corrupt status packets, silence a servo,
set hardware error bits, add latency, close the pty and reopen it at the same link, power-cycle
a servo (optionally turned by hand meanwhile).

CLI: mirrax-dxl-emulator --ids 1 2 3 4 5 6 --link /tmp/mirrax_dxl [--power-up 5=2800 6=1000]
"""
from __future__ import annotations

import argparse
import os
import select
import signal
import threading
import time
import tty
from collections.abc import Mapping
from pathlib import Path
from typing import Self

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel import protocol as pr
from mirrax_control.dynamixel.emulated_servo import Servo


class Emulator:
    """Servo chain on a pty, served by a background thread. Use start()/stop() or `with`."""

    def __init__(self, ids: list[int], link: str | Path | None = None,
                 shafts: Mapping[int, float] | None = None) -> None:
        """shafts: true motor angle (ticks, any number of turns) per ID at power-up (2048)."""
        self.servos = {i: Servo(i, (shafts or {}).get(i, 2048.0)) for i in ids}
        self.link = Path(link) if link is not None else None
        self.latency_s = 0.0
        self.crc_errors = 0
        self.rejected_writes: list[tuple[int, int, int]] = []  # (id, address, error)
        self.lock = threading.RLock()
        self._drop: list[int | None] = []
        self._corrupt: list[int | None] = []
        self._fds: tuple[int, int] | None = None
        self.slave_name = ""
        self._parser = pr.PacketParser()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_advance = time.monotonic()

    @property
    def port(self) -> str:
        """What a driver should open: the link if one was given, else the pty slave."""
        return str(self.link) if self.link is not None else self.slave_name

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.close_port()

    # --- fault injection and inspection -------------------------------------------------
    def drop_status(self, count: int = 1, dxl_id: int | None = None) -> None:
        """Do not send the next `count` status packets (of `dxl_id`, or of any servo)."""
        with self.lock:
            self._drop.extend([dxl_id] * count)

    def corrupt_status(self, count: int = 1, dxl_id: int | None = None) -> None:
        """Send the next `count` status packets with a wrong CRC."""
        with self.lock:
            self._corrupt.extend([dxl_id] * count)

    def silence(self, dxl_id: int, silent: bool = True) -> None:
        """A silent servo neither executes nor answers anything (cable cut)."""
        with self.lock:
            self.servos[dxl_id].silent = silent

    def set_hardware_error(self, dxl_id: int, bits: int) -> None:
        with self.lock:
            self.servos[dxl_id].set_hardware_error(bits)

    def value(self, dxl_id: int, reg: ct.Register) -> int:
        with self.lock:
            return self.servos[dxl_id].get(reg)

    def shaft(self, dxl_id: int) -> float:
        """The true motor angle (ticks) of `dxl_id`, whatever its registers say."""
        with self.lock:
            return self.servos[dxl_id].shaft

    def set_register(self, dxl_id: int, reg: ct.Register, value: int) -> None:
        """Change a register in place (a fault, a setting another tool changed while running),
        without the restart of poke."""
        with self.lock:
            self.servos[dxl_id]._set(reg, value)

    def poke(self, dxl_id: int, reg: ct.Register, value: int) -> None:
        """Set a register as another tool (Dynamixel Wizard) would have left it."""
        with self.lock:
            servo = self.servos[dxl_id]
            servo._set(reg, value)
            servo.reboot()  # the new EEPROM value in effect, as after a power cycle

    def power_cycle(self, dxl_id: int, shaft: float | None = None) -> None:
        """Power off, the shaft turned by hand to `shaft` (ticks) if given, power on."""
        with self.lock:
            servo = self.servos[dxl_id]
            if shaft is not None:
                servo.shaft = float(shaft)
            servo.reboot()

    def close_port(self) -> None:
        """Close the pty (the device disappears: the driver's I/O fails) and remove the link."""
        with self.lock:
            if self._fds is not None:
                for fd in self._fds:
                    os.close(fd)
                self._fds = None
            if self.link is not None and self.link.is_symlink():
                self.link.unlink()

    def reopen_port(self) -> None:
        """A new pty at the same link path (the adapter was plugged back in)."""
        with self.lock:
            self.close_port()
            self._open_pty()

    # --- server ---------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo or newline translation before the client configures it
        self._fds = (master, slave)  # keep the slave open: the master never sees a hang-up
        self.slave_name = os.ttyname(slave)
        self._parser = pr.PacketParser()
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.slave_name)
            os.replace(tmp, self.link)

    def _serve(self) -> None:
        while not self._stop.is_set():
            fds = self._fds
            if fds is None:
                self._stop.wait(0.002)
                self._advance()
                continue
            try:
                ready, _, _ = select.select([fds[0]], [], [], 0.002)
                data = os.read(fds[0], 4096) if ready else b""
            except (OSError, ValueError):  # closed under us by close_port
                continue
            # the packets first: they arrived while this thread may not have run (a busy machine);
            # a real servo would have seen them on arrival, before its bus watchdog ran out
            replies: list[tuple[float, bytes]] = []
            with self.lock:
                for packet in self._parser.feed(data):
                    replies.extend(self._handle(packet))
            self._advance()
            self._send(fds[0], replies)

    def _advance(self) -> None:
        with self.lock:
            now = time.monotonic()
            dt, self._last_advance = now - self._last_advance, now
            for servo in self.servos.values():
                if not servo.silent:
                    servo.advance(dt, now)

    def _send(self, fd: int, replies: list[tuple[float, bytes]]) -> None:
        if replies and self.latency_s > 0:
            time.sleep(self.latency_s)
        for delay, frame in replies:
            if delay > 0:
                time.sleep(delay)
            try:
                os.write(fd, frame)
            except OSError:
                return

    def _status(self, servo: Servo, error: int = 0, params: bytes = b"") -> list[tuple[float, bytes]]:
        frame = pr.encode_status(servo.dxl_id, servo.error_byte(error), params)
        if self._take(self._drop, servo.dxl_id):
            return []
        if self._take(self._corrupt, servo.dxl_id):
            frame = frame[:-1] + bytes([frame[-1] ^ 0xFF])
        return [(servo.get(ct.RETURN_DELAY_TIME) * ct.RETURN_DELAY_UNIT_S, frame)]

    @staticmethod
    def _take(queue: list[int | None], dxl_id: int) -> bool:
        for i, target in enumerate(queue):
            if target is None or target == dxl_id:
                del queue[i]
                return True
        return False

    def _handle(self, packet: pr.Packet) -> list[tuple[float, bytes]]:
        target = self.servos.get(packet.dxl_id)
        if target is not None and target.silent:
            target = None
        if not packet.crc_ok:
            self.crc_errors += 1  # e-Manual error 0x03: "CRC of the sent Packet does not match"
            return self._status(target, ct.ERROR_CRC) if target is not None else []
        now = time.monotonic()
        for servo in self.servos.values():
            if not servo.silent:
                servo.last_instruction = now
        inst, params = packet.instruction, packet.params
        if inst == pr.INST_SYNC_WRITE:
            self._sync_write(params)
            return []
        if inst == pr.INST_SYNC_READ:
            return self._sync_read(params)
        if packet.dxl_id == pr.BROADCAST_ID:
            return self._broadcast(inst, params)
        if target is None:
            return []
        level = target.get(ct.STATUS_RETURN_LEVEL)
        if inst == pr.INST_PING:
            model = target.get(ct.MODEL_NUMBER).to_bytes(2, "little")
            return self._status(target, 0, model + bytes([target.get(ct.FIRMWARE_VERSION)]))
        if inst == pr.INST_READ and len(params) == 4:
            error, data = target.read(int.from_bytes(params[:2], "little"),
                                      int.from_bytes(params[2:], "little"))
            return self._status(target, error, data) if level >= 1 else []
        if inst == pr.INST_WRITE and len(params) > 2:
            error = self._write(target, params)
            return self._status(target, error) if level >= 2 else []
        if inst == pr.INST_REBOOT:
            reply = self._status(target) if level >= 2 else []
            target.reboot()
            return reply
        return self._status(target, ct.ERROR_INSTRUCTION) if level >= 2 else []

    def _write(self, servo: Servo, params: bytes) -> int:
        address = int.from_bytes(params[:2], "little")
        error = servo.write(address, params[2:])
        if error:
            self.rejected_writes.append((servo.dxl_id, address, error))
        return error

    def _broadcast(self, inst: int, params: bytes) -> list[tuple[float, bytes]]:
        replies: list[tuple[float, bytes]] = []
        for servo in self.servos.values():
            if servo.silent:
                continue
            if inst == pr.INST_PING:
                model = servo.get(ct.MODEL_NUMBER).to_bytes(2, "little")
                replies += self._status(servo, 0, model + bytes([servo.get(ct.FIRMWARE_VERSION)]))
            elif inst == pr.INST_WRITE and len(params) > 2:
                self._write(servo, params)
        return replies

    def _sync_write(self, params: bytes) -> None:
        address, length = int.from_bytes(params[:2], "little"), int.from_bytes(params[2:4], "little")
        body = params[4:]
        if length < 1 or len(body) % (length + 1):
            return
        for i in range(0, len(body), length + 1):
            servo = self.servos.get(body[i])
            if servo is not None and not servo.silent:
                self._write(servo, address.to_bytes(2, "little") + body[i + 1:i + 1 + length])

    def _sync_read(self, params: bytes) -> list[tuple[float, bytes]]:
        address, length = int.from_bytes(params[:2], "little"), int.from_bytes(params[2:4], "little")
        replies: list[tuple[float, bytes]] = []
        for dxl_id in params[4:]:
            servo = self.servos.get(dxl_id)
            if servo is None or servo.silent or servo.get(ct.STATUS_RETURN_LEVEL) < 1:
                continue
            error, data = servo.read(address, length)
            replies += self._status(servo, error, data)
        return replies


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Emulated XM430-W350 chain on a pseudo-terminal")
    parser.add_argument("--ids", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    parser.add_argument("--link", default="/tmp/mirrax_dxl", help="symlink to the pty slave")
    parser.add_argument("--power-up", nargs="*", default=[], metavar="ID=TICKS",
                        help="true motor angle of a servo at power-up (ticks, any number of turns; "
                             "Present Position reads it within one turn), default 2048")
    args = parser.parse_args(argv)
    shafts = {int(i): float(t) for i, t in (item.split("=") for item in args.power_up)}
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    with Emulator(args.ids, args.link, shafts) as emulator:
        print(f"emulating XM430-W350 IDs {args.ids} on {emulator.slave_name}, link {emulator.port}",
              flush=True)
        done.wait()


if __name__ == "__main__":
    main()
