"""Serial transport: the only module that opens serial ports. Lines in, lines out, with clear errors.

A line also owns the clock that every wait above it uses (now(), sleep(), the timeouts of its reads): the wall clock
on a real port (SerialLine), the rig's emulated clock on a virtual rig in this process (RigLine). Clients never ask
which one they have.
"""

from __future__ import annotations

import dataclasses
import time
import weakref

import serial
from serial.tools import list_ports

from hil_sim.errors import LandfishError

DEFAULT_BAUD = 250000
EMULATED_EPSILON_S = 1e-9  # emulated deadlines are sums of float seconds: a nanosecond of slack keeps them exact


class TransportError(LandfishError):
    """A port could not be opened, was lost, or did not answer in time."""


@dataclasses.dataclass(frozen=True)
class PortInfo:
    """One serial port the system knows about."""

    device: str
    description: str
    hwid: str
    vid: int | None
    pid: int | None
    serial_number: str | None


def list_serial_ports() -> list[PortInfo]:
    """Every serial port pyserial can see, sorted by device path."""
    ports = [PortInfo(p.device, p.description or "", p.hwid or "", p.vid, p.pid, p.serial_number) for p in list_ports.comports()]
    return sorted(ports, key=lambda p: p.device)


class SerialLine:
    """A newline-delimited serial link. Use as a context manager; close() is idempotent."""

    def __init__(self, port: str, baud: int = DEFAULT_BAUD, timeout_s: float = 1.0):
        self.port = port
        self.timeout_s = timeout_s
        try:
            # exclusive=True makes a second opener fail instead of silently sharing the bytes.
            self._serial = serial.Serial(port, baud, timeout=0.05, write_timeout=timeout_s, exclusive=True)
        except serial.SerialException as exc:
            text = str(exc)
            if "Errno 2" in text or "No such file" in text:
                raise TransportError(f"no such serial port: {port} (see `landfish devices`)") from None
            if "Errno 11" in text or "busy" in text.lower() or "lock" in text.lower():
                raise TransportError(f"serial port {port} is busy: another program has it open") from None
            if "Errno 13" in text:
                raise TransportError(f"no permission to open {port} (add yourself to the 'dialout' group)") from None
            raise TransportError(f"cannot open {port}: {text}") from None
        self._buffer = bytearray()

    def __enter__(self) -> SerialLine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def now(self) -> float:
        """The line's clock, in seconds: the wall clock (monotonic)."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Wait on the line's clock; bytes that arrive meanwhile are kept for the next read."""
        time.sleep(max(0.0, seconds))

    def close(self) -> None:
        """Release the port."""
        if self._serial is not None:
            try:
                self._serial.close()
            finally:
                self._serial = None

    def write_line(self, data: bytes) -> None:
        """Send bytes followed by a newline (if they do not end with one)."""
        if not data.endswith(b"\n"):
            data += b"\n"
        try:
            self._serial.write(data)
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"lost the link on {self.port}: {exc}") from None

    def read_line(self, timeout_s: float | None = None) -> bytes | None:
        """The next complete line without its newline, or None when none arrives within the timeout."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                line = bytes(self._buffer[:end]).rstrip(b"\r")
                del self._buffer[: end + 1]
                return line
            if time.monotonic() >= deadline:
                return None
            try:
                chunk = self._serial.read(max(1, self._serial.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise TransportError(f"lost the link on {self.port}: {exc}") from None
            self._buffer.extend(chunk)

    def read_exact(self, n: int, timeout_s: float | None = None) -> bytes:
        """The next n raw bytes, or fewer if the timeout ends first (a broken link); for binary data after a line.

        Bytes read_line() took in past its newline come first, so a binary payload that follows a text reply
        (the logger's `read`) is never split or lost between the two readers.
        """
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while len(self._buffer) < n:
            if time.monotonic() >= deadline:
                break
            try:
                chunk = self._serial.read(max(1, min(n - len(self._buffer), self._serial.in_waiting)))
            except (serial.SerialException, OSError) as exc:
                raise TransportError(f"lost the link on {self.port}: {exc}") from None
            self._buffer.extend(chunk)
        data = bytes(self._buffer[:n])
        del self._buffer[:n]
        return data

    def drain(self, quiet_s: float = 0.05) -> bytes:
        """Discard input until the line has been quiet for quiet_s; return what was discarded."""
        dropped = bytearray(self._buffer)
        self._buffer.clear()
        while True:
            chunk = self._serial.read(4096)
            if not chunk:
                time.sleep(quiet_s)
                chunk = self._serial.read(4096)
                if not chunk:
                    return bytes(dropped)
            dropped.extend(chunk)


class RigClock:
    """The virtual clock of one emulated rig in this process, shared by every line on it (the landfish's two boards).

    step() runs the rig one slice, then takes what each line's chip sent during it into that line's buffer, so every
    byte a board sends is taken at the end of the slice it was sent in, whichever line stepped the rig and whenever
    the host reads it. A recorder (host.rig_record.RigRecorder) sees each board's bytes with that slice's number and
    emulated time, and each host write with the slice after which it entered the chip.
    """

    _clocks: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def __init__(self, rig):
        self.rig = rig
        self.lines: list[RigLine] = []
        self.steps = 0  # slices run through this clock
        self.recorder = None
        rig.clock_held = True  # the rig's background thread (BackgroundRig.start) is refused from now on

    @classmethod
    def of(cls, rig) -> RigClock:
        """The rig's clock, made on first use."""
        clock = cls._clocks.get(rig)
        if clock is None:
            clock = cls._clocks[rig] = cls(rig)
        return clock

    def now(self) -> float:
        """The rig's emulated time, in seconds."""
        return self.rig.time_s

    def attach(self, line: RigLine) -> None:
        """A line joins the clock, in place of an earlier line on the same chip's UART (a reconnection); what its
        chip sent before is its first input."""
        self.lines = [old for old in self.lines if old.chip is not line.chip or old.uart != line.uart]
        self.lines.append(line)
        self._take(line)

    def detach(self, line: RigLine) -> None:
        """A closed line takes no more bytes."""
        if line in self.lines:
            self.lines.remove(line)

    def _take(self, line: RigLine) -> None:
        data = line.chip.uart_read(line.uart)
        if data:
            line._buffer.extend(data)
            if self.recorder is not None:
                self.recorder.board_bytes(line.board, self.steps, self.now(), data)

    def step(self) -> None:
        """Run the rig one slice and take every board's output of that slice."""
        self.rig.step()
        self.steps += 1
        for line in self.lines:
            self._take(line)

    def write(self, line: RigLine, data: bytes) -> None:
        """Bytes from the host into the line's chip UART, now."""
        if self.recorder is not None:
            self.recorder.host_bytes(line.board, self.steps, self.now(), data)
        line.chip.uart_write(data, line.uart)


class RigLine:
    """A board's serial link on an emulated rig in this process, on the rig's own clock (the virtual clock).

    Emulated time advances only while the host waits: a read steps the rig one slice at a time until its bytes are
    there or its timeout has passed in emulated seconds, and written bytes enter the chip's UART at the current
    emulated cycle. The host's own computation takes no emulated time, so the same commands give the same run,
    byte for byte, whatever the machine's load. Several lines may share one rig (the landfish's two boards), through
    the rig's RigClock: each keeps the bytes its chip sent while another line was stepping the rig.

    rig: has step() and time_s; chip: has uart_read() and uart_write() (hil_sim.emu.Chip); board names the link in
    a recording (drive, logger).
    """

    def __init__(self, rig, chip, port: str, timeout_s: float = 1.0, uart: int = 0, board: str = "board"):
        self.rig = rig
        self.chip = chip
        self.port = port
        self.timeout_s = timeout_s
        self.uart = uart
        self.board = board
        self._buffer = bytearray()
        self.clock = RigClock.of(rig)
        self.clock.attach(self)

    def __enter__(self) -> RigLine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Leave the rig's clock (the rig's owner closes the rig itself)."""
        self.clock.detach(self)

    def now(self) -> float:
        """The rig's emulated time, in seconds."""
        return self.clock.now()

    def _passed(self, deadline_s: float) -> bool:
        return self.now() >= deadline_s - EMULATED_EPSILON_S

    def _step(self) -> None:
        self.clock.step()

    def sleep(self, seconds: float) -> None:
        """Run the rig for seconds of emulated time (at least one slice when seconds > 0, so a caller that waits in
        a loop always moves on); the bytes the board sends meanwhile are kept."""
        if seconds <= 0:
            return
        end = self.now() + seconds
        self._step()
        while not self._passed(end):
            self._step()

    def write_line(self, data: bytes) -> None:
        """Send bytes followed by a newline; they reach the chip's UART now, in emulated time."""
        if not data.endswith(b"\n"):
            data += b"\n"
        self.clock.write(self, data)

    def read_line(self, timeout_s: float | None = None) -> bytes | None:
        """The next complete line without its newline, or None when none arrives within the timeout (emulated)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = self.now() + timeout_s
        stepped = False
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                line = bytes(self._buffer[:end]).rstrip(b"\r")
                del self._buffer[: end + 1]
                return line
            # A positive timeout always steps the rig at least once, so a caller's wait loop never stands still.
            if timeout_s <= 0 or (stepped and self._passed(deadline)):
                return None
            self._step()
            stepped = True

    def read_exact(self, n: int, timeout_s: float | None = None) -> bytes:
        """The next n raw bytes, or fewer if the timeout (emulated) ends first; after read_line's leftovers."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = self.now() + timeout_s
        stepped = False
        while len(self._buffer) < n and timeout_s > 0 and not (stepped and self._passed(deadline)):
            self._step()
            stepped = True
        data = bytes(self._buffer[:n])
        del self._buffer[:n]
        return data

    def drain(self, quiet_s: float = 0.05) -> bytes:
        """Discard input until the line has been quiet for quiet_s of emulated time; return what was discarded."""
        dropped = bytearray(self._buffer)
        self._buffer.clear()
        quiet_from = self.now()
        while not self._passed(quiet_from + quiet_s):
            self._step()
            if self._buffer:
                dropped.extend(self._buffer)
                self._buffer.clear()
                quiet_from = self.now()
        return bytes(dropped)
