"""One emulated AVR running an unmodified firmware ELF, stepped by the host to absolute cycle counts (ctypes bridge)."""

import ctypes
import functools
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hil_sim.emu.build import build_bridge
from hil_sim.emu.errors import EmulatorError

BRIDGE_API_VERSION = 6
NO_EMULATOR_ENV = "LANDFISH_NO_EMULATOR"  # set: no chip can be made (the test suite sets it for tests not marked emu)
STATE_NAMES = {0: "limbo", 1: "stopped", 2: "running", 3: "sleeping", 4: "step", 5: "step_done", 6: "done", 7: "crashed"}

_u8p = ctypes.POINTER(ctypes.c_uint8)
_u64p = ctypes.POINTER(ctypes.c_uint64)
_SIGNATURES = {
    "bridge_api_version": (ctypes.c_int, []),
    "bridge_chip_new": (
        ctypes.c_void_p,
        [ctypes.c_char_p, ctypes.c_uint32, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t],
    ),
    "bridge_chip_free": (None, [ctypes.c_void_p]),
    "bridge_reset": (None, [ctypes.c_void_p]),
    "bridge_set_log_level": (None, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_run_until": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint64]),
    "bridge_cycle": (ctypes.c_uint64, [ctypes.c_void_p]),
    "bridge_run_counts": (None, [ctypes.c_void_p, _u64p, _u64p]),
    "bridge_state": (ctypes.c_int, [ctypes.c_void_p]),
    "bridge_freq_hz": (ctypes.c_uint32, [ctypes.c_void_p]),
    "bridge_uart_count": (ctypes.c_int, [ctypes.c_void_p]),
    "bridge_uart_read": (ctypes.c_size_t, [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t]),
    "bridge_uart_write": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t]),
    "bridge_uart_tx_pending": (ctypes.c_size_t, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_uart_rx_pending": (ctypes.c_size_t, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_uart_tx_dropped": (ctypes.c_uint64, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_pty_open": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_pty_path": (ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_pty_pump": (None, [ctypes.c_void_p]),
    "bridge_pty_set_pump_cycles": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "bridge_pin_set": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, ctypes.c_int]),
    "bridge_pin_level": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int]),
    "bridge_pin_observed": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, _u64p, _u64p]),
    "bridge_pin_trace": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, ctypes.c_size_t]),
    "bridge_pin_listen": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]),
    "bridge_pin_unlisten": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, ctypes.c_void_p]),
    "bridge_pin_trace_read": (ctypes.c_size_t, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]),
    "bridge_port_regs": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, _u8p, _u8p, _u8p]),
    "bridge_edge_push": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_char, ctypes.c_int, ctypes.c_int]),
    "bridge_edge_push_many": (
        ctypes.c_int,
        [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p],
    ),
    "bridge_edge_pending": (ctypes.c_size_t, [ctypes.c_void_p]),
    "bridge_data_size": (ctypes.c_uint32, [ctypes.c_void_p]),
    "bridge_mem_read": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint32]),
    "bridge_mem_write": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint8]),
    "bridge_eeprom_size": (ctypes.c_uint32, [ctypes.c_void_p]),
    "bridge_eeprom_read": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_char_p, ctypes.c_uint32]),
    "bridge_eeprom_write": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_char_p, ctypes.c_uint32]),
    "bridge_pin_release": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int]),
    "bridge_adc_set_mv": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32]),
    "bridge_set_bus_timing": (None, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_set_irq_timing": (None, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_irq_counts": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, _u64p, _u64p]),
    "bridge_spi_attach": (
        ctypes.c_int,
        [ctypes.c_void_p, ctypes.c_char, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p],
    ),
    "bridge_spi_attach_test_slave": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char, ctypes.c_int]),
    "bridge_spi_detach": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]),
    "bridge_spi_slave_counts": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, _u64p, _u64p]),
    "bridge_spi_bytes": (ctypes.c_uint64, [ctypes.c_void_p]),
    "bridge_i2c_add_device": (
        ctypes.c_int,
        [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t],
    ),
    "bridge_i2c_regs_write": (
        ctypes.c_int,
        [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8, ctypes.c_char_p, ctypes.c_size_t],
    ),
    "bridge_i2c_regs_read": (
        ctypes.c_int,
        [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8, ctypes.c_char_p, ctypes.c_size_t],
    ),
    "bridge_i2c_written": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_int]),
    "bridge_i2c_set_present": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]),
    "bridge_i2c_counts": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, _u64p, _u64p, _u64p, _u64p, _u64p]),
}
I2C_AUTOINC_MODES = {"always": 0, "msb_flag": 1, "ctrl_bit": 2}
# C types of an SPI slave's callbacks (landfish_bridge.h): exchange(ctx, mosi, cycle) -> miso; select(ctx, on, cycle).
SPI_EXCHANGE_FN = ctypes.CFUNCTYPE(ctypes.c_uint8, ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint64)
SPI_SELECT_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64)


@functools.cache
def load_bridge() -> ctypes.CDLL:
    """Build the bridge if needed, load it once per process and declare its C signatures."""
    path = build_bridge()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise EmulatorError(f"cannot load the simavr bridge {path}: {exc}") from exc
    for name, (restype, argtypes) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    if lib.bridge_api_version() != BRIDGE_API_VERSION:
        raise EmulatorError(f"{path} has bridge API {lib.bridge_api_version()}, expected {BRIDGE_API_VERSION}: rebuild it")
    return lib


class PinRecord(NamedTuple):
    """What the chip last put on a pin: its level, the cycle of that change and how many changes so far."""

    level: int
    change_cycle: int
    change_count: int


class RunCounts(NamedTuple):
    """The emulator's work since the chip was made: simulator steps (each runs one instruction, or while the core
    sleeps jumps to the next cycle timer) and the cycles of the steps that left the core asleep."""

    steps: int
    sleep_cycles: int


class IrqCounts(NamedTuple):
    """Interrupts entered since the chip was made, and the cycles from their entries (response included) to the end
    of their RETI."""

    entries: int
    cycles: int


class SpiSlaveCounts(NamedTuple):
    """What an SPI slave has done: bytes it answered (clocked while it was selected), and how often it was selected."""

    bytes: int
    selects: int


class I2cCounts(NamedTuple):
    """An I2C device's traffic: acknowledged SLA+W and SLA+R phases (a register read with a repeated START is one of
    each), addressings left unacknowledged while it was absent, and data bytes written to it and read from it."""

    write_phases: int
    read_phases: int
    nacks: int
    bytes_written: int
    bytes_read: int


def _port_byte(port: str) -> bytes:
    if not isinstance(port, str) or len(port) != 1 or not port.isalpha():
        raise EmulatorError(f"a port is one letter such as 'B', not {port!r}")
    return port.upper().encode()


class Chip:
    """An emulated AVR (simavr) running a firmware ELF, advanced only by run_until().

    Parameters
    ----------
    mcu : str
        simavr's name of the chip, e.g. "atmega328p" or "atmega2560".
    freq_hz : int
        Clock frequency; a cycle lasts 1 / freq_hz seconds.
    elf_path : str or Path
        Firmware ELF, loaded unmodified. Its .eeprom section, if any, fills the EEPROM.
    log_level : int
        simavr's log level (0 none, 1 output, 2 errors, 3 warnings, 4 trace).
    """

    def __init__(self, mcu: str, freq_hz: int, elf_path, log_level: int = 2):
        if os.environ.get(NO_EMULATOR_ENV):
            raise EmulatorError(f"the AVR emulator is switched off here ({NO_EMULATOR_ENV} is set): this needs a virtual board")
        self._lib = load_bridge()
        self.mcu = mcu
        self.freq_hz = int(freq_hz)
        self.elf_path = Path(elf_path)
        err = ctypes.create_string_buffer(512)
        handle = self._lib.bridge_chip_new(mcu.encode(), self.freq_hz, str(self.elf_path).encode(), err, len(err))
        if not handle:
            raise EmulatorError(err.value.decode(errors="replace") or f"cannot create {mcu}")
        self._handle = ctypes.c_void_p(handle)
        self._lib.bridge_set_log_level(self._handle, log_level)
        self._spi_callbacks = {}  # slave id -> the Python callbacks C holds pointers to

    # ---- life cycle
    def close(self) -> None:
        """Free the chip and close its pseudo-terminals; later calls raise EmulatorError."""
        if getattr(self, "_handle", None) is not None:
            self._lib.bridge_chip_free(self._handle)
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()

    def _h(self) -> ctypes.c_void_p:
        if getattr(self, "_handle", None) is None:
            raise EmulatorError("the chip is closed")
        return self._handle

    def reset(self) -> None:
        """Reset the chip like its RESET pin: EEPROM, pins the host drives, queued edges and the cycle count carry on;
        UART bytes not yet delivered to the firmware are dropped."""
        self._lib.bridge_reset(self._h())

    # ---- time
    def run_until(self, cycle: int) -> str:
        """Run to the absolute cycle count (the last instruction may overshoot by a few cycles); return the state.

        Returns "running" or "sleeping" normally; "done" (the firmware stopped, e.g. sleep with interrupts off) or
        "crashed" leave the cycle count short of the target.
        """
        return STATE_NAMES.get(self._lib.bridge_run_until(self._h(), int(cycle)), "unknown")

    def run_until_s(self, time_s: float) -> str:
        """Run to an absolute emulated time in seconds; see run_until."""
        return self.run_until(round(time_s * self.freq_hz))

    @property
    def cycle(self) -> int:
        """Cycles executed since the chip was created (a reset does not restart the count)."""
        return self._lib.bridge_cycle(self._h())

    @property
    def run_counts(self) -> RunCounts:
        """Steps the emulator took and cycles the core slept, since the chip was created (not restarted by reset)."""
        steps, sleep_cycles = ctypes.c_uint64(), ctypes.c_uint64()
        self._lib.bridge_run_counts(self._h(), ctypes.byref(steps), ctypes.byref(sleep_cycles))
        return RunCounts(steps.value, sleep_cycles.value)

    @property
    def time_s(self) -> float:
        """Emulated time since the chip was created, in seconds."""
        return self.cycle / self.freq_hz

    @property
    def state(self) -> str:
        """simavr's core state: "running", "sleeping", "done", "crashed", ..."""
        return STATE_NAMES.get(self._lib.bridge_state(self._h()), "unknown")

    # ---- UART
    def uart_read(self, uart: int = 0) -> bytes:
        """Drain and return the bytes the firmware has sent on UART n."""
        h = self._h()
        n = self._lib.bridge_uart_tx_pending(h, uart)
        if n == 0:
            return b""
        buf = ctypes.create_string_buffer(n)
        got = self._lib.bridge_uart_read(h, uart, buf, n)
        return buf.raw[:got]

    def uart_write(self, data: bytes, uart: int = 0) -> None:
        """Queue bytes for the firmware's UART n; they enter the chip at the line's pace once its receiver is on."""
        data = bytes(data)
        if self._lib.bridge_uart_write(self._h(), uart, data, len(data)) != 0:
            raise EmulatorError(f"{self.mcu} has no UART {uart}")

    def uart_pending(self, uart: int = 0) -> tuple[int, int]:
        """(bytes sent by the firmware not yet read, bytes queued for the firmware not yet delivered)."""
        h = self._h()
        return self._lib.bridge_uart_tx_pending(h, uart), self._lib.bridge_uart_rx_pending(h, uart)

    def uart_tx_dropped(self, uart: int = 0) -> int:
        """TX bytes discarded because the host let more than 64 MiB pile up."""
        return self._lib.bridge_uart_tx_dropped(self._h(), uart)

    @property
    def uart_count(self) -> int:
        """Number of UARTs the chip has."""
        return self._lib.bridge_uart_count(self._h())

    # ---- pseudo-terminal
    def open_pty(self, uart: int = 0, pump_cycles: int | None = None) -> str:
        """Attach UART n to a raw pseudo-terminal and return the slave path (open it like /dev/ttyUSB0).

        run_until() moves bytes between the terminal and the UART every pump_cycles (default: one emulated
        millisecond) and at its end; pump() does it at any time. Once a pty is open, read the UART through it, not
        with uart_read(). Bytes the firmware sends before a client opens the path are discarded by the client's open.
        """
        h = self._h()
        code = self._lib.bridge_pty_open(h, uart)
        if code != 0:
            raise EmulatorError(f"cannot open a pseudo-terminal for UART {uart} of {self.mcu} (code {code})")
        if pump_cycles is not None:
            self._lib.bridge_pty_set_pump_cycles(h, int(pump_cycles))
        return self.pty_path_of(uart)

    def pty_path_of(self, uart: int = 0) -> str | None:
        """Slave path of UART n's pseudo-terminal, or None when it has none."""
        path = self._lib.bridge_pty_path(self._h(), uart)
        return path.decode() if path else None

    @property
    def pty_path(self) -> str | None:
        """Slave path of UART 0's pseudo-terminal, or None before open_pty()."""
        return self.pty_path_of(0)

    def pump(self) -> None:
        """Move bytes between every open pseudo-terminal and its UART now."""
        self._lib.bridge_pty_pump(self._h())

    # ---- GPIO
    def set_pin(self, port: str, pin: int, level: int) -> None:
        """Drive input pin `pin` of port `port` (e.g. "D", 2) high or low now; INTn and PCINT edges follow."""
        if self._lib.bridge_pin_set(self._h(), _port_byte(port), int(pin), 1 if level else 0) != 0:
            raise EmulatorError(f"{self.mcu} has no pin P{port}{pin}")

    def release_pin(self, port: str, pin: int) -> None:
        """Stop driving a pin set with set_pin(); an input with its pull-up on then reads high again.

        While the host drives a pin, the firmware's pull-up (PORTx bit set on an input) does not override the host's
        level, as on the chip, where the pull-up is far weaker than an external driver.
        """
        if self._lib.bridge_pin_release(self._h(), _port_byte(port), int(pin)) != 0:
            raise EmulatorError(f"{self.mcu} has no pin P{port}{pin}")

    def pin(self, port: str, pin: int) -> int:
        """Level of a pin now: the PORT bit when DDR makes it an output, else the PIN bit (what the firmware reads).

        A timer's compare output (OC1A in PWM mode, ...) does not show in PORT: read it with pin_observed().
        """
        level = self._lib.bridge_pin_level(self._h(), _port_byte(port), int(pin))
        if level < 0:
            raise EmulatorError(f"{self.mcu} has no pin P{port}{pin}")
        return level

    def pin_observed(self, port: str, pin: int) -> PinRecord:
        """What the chip last drove on a pin (PORT writes, timer outputs), with the cycle of that change."""
        cycle, count = ctypes.c_uint64(), ctypes.c_uint64()
        level = self._lib.bridge_pin_observed(self._h(), _port_byte(port), int(pin), ctypes.byref(cycle), ctypes.byref(count))
        if level < 0:
            raise EmulatorError(f"{self.mcu} has no pin P{port}{pin}")
        return PinRecord(level, cycle.value, count.value)

    def listen_pin(self, port: str, pin: int, fn: int, ctx: int | None = None) -> None:
        """Have a C function (an address: a device model's, in the bridge library) told of every level change the chip
        makes on port/pin, as fn(ctx, level, cycle). Up to 4 listeners a pin, told in the order they were added."""
        code = self._lib.bridge_pin_listen(self._h(), _port_byte(port), int(pin), fn, ctx)
        if code != 0:
            why = "it has 4 listeners already" if code == -2 else "no such pin"
            raise EmulatorError(f"cannot listen to P{port}{pin} of {self.mcu}: {why}")

    def unlisten_pin(self, port: str, pin: int, ctx: int | None) -> None:
        """Remove the listeners of port/pin that were added with ctx."""
        if self._lib.bridge_pin_unlisten(self._h(), _port_byte(port), int(pin), ctx) != 0:
            raise EmulatorError(f"no pin P{port}{pin} on {self.mcu}")

    def trace_pin(self, port: str, pin: int, capacity: int = 1_000_000) -> None:
        """Record every level change the firmware makes on one output pin (capacity 0 stops recording)."""
        if self._lib.bridge_pin_trace(self._h(), _port_byte(port), int(pin), int(capacity)) != 0:
            raise EmulatorError(f"cannot trace P{port}{pin} of {self.mcu}")

    def read_trace(self) -> tuple[np.ndarray, np.ndarray]:
        """(cycles, levels) of the traced pin's changes since the last read, oldest first."""
        n = 1 << 16
        cycles, levels = [], []
        while True:
            c = np.empty(n, dtype=np.uint64)
            lv = np.empty(n, dtype=np.uint8)
            got = self._lib.bridge_pin_trace_read(self._h(), c.ctypes.data, lv.ctypes.data, n)
            cycles.append(c[:got])
            levels.append(lv[:got])
            if got < n:
                return np.concatenate(cycles), np.concatenate(levels)

    def port_regs(self, port: str) -> tuple[int, int, int]:
        """(PORTx, DDRx, PINx) raw register values of a port."""
        regs = [ctypes.c_uint8() for _ in range(3)]
        if self._lib.bridge_port_regs(self._h(), _port_byte(port), *(ctypes.byref(r) for r in regs)) != 0:
            raise EmulatorError(f"{self.mcu} has no port {port}")
        return regs[0].value, regs[1].value, regs[2].value

    # ---- scheduled edges
    def schedule_edge(self, cycle: int, port: str, pin: int, level: int) -> None:
        """Queue a level change of an input pin at an absolute cycle; edges must be pushed in time order."""
        code = self._lib.bridge_edge_push(self._h(), int(cycle), _port_byte(port), int(pin), 1 if level else 0)
        if code == -2:
            raise EmulatorError(f"edge at cycle {cycle} is earlier than the last queued edge")
        if code != 0:
            raise EmulatorError(f"cannot queue an edge on P{port}{pin} of {self.mcu} (code {code})")

    def schedule_edges(self, cycles, port, pin, levels) -> None:
        """Queue many edges at once: cycles and levels are arrays; port and pin are scalars or arrays of that length.

        The cycles must be non-decreasing and not earlier than the last queued edge.
        """
        cycles_arr = np.ascontiguousarray(cycles, dtype=np.uint64)
        n = cycles_arr.size
        if n == 0:
            return
        ports = np.broadcast_to(np.asarray([_port_byte(p)[0] for p in np.atleast_1d(port)], dtype=np.uint8), (n,))
        pins = np.broadcast_to(np.asarray(pin, dtype=np.uint8), (n,))
        lev = np.broadcast_to((np.asarray(levels) != 0).astype(np.uint8), (n,))
        ports, pins, lev = (np.ascontiguousarray(a) for a in (ports, pins, lev))
        code = self._lib.bridge_edge_push_many(
            self._h(), n, cycles_arr.ctypes.data, ports.ctypes.data, pins.ctypes.data, lev.ctypes.data
        )
        if code != 0:
            i = -code - 1
            raise EmulatorError(
                f"edge {i} (cycle {int(cycles_arr[i])}, P{chr(ports[i])}{pins[i]}) is out of order or on no pin; "
                f"the {i} edges before it were queued"
            )

    @property
    def pending_edges(self) -> int:
        """Queued edges not yet applied."""
        return self._lib.bridge_edge_pending(self._h())

    # ---- data space
    def read_reg(self, addr: int) -> int:
        """Byte at a data-space address (register, I/O register or SRAM), read without I/O side effects.

        Values that simavr only computes when the firmware reads them (TCNTn) may be stale here; OCRnx, ICRn,
        TCCRnx and all plain registers are exact.
        """
        value = self._lib.bridge_mem_read(self._h(), int(addr))
        if value < 0:
            raise EmulatorError(f"address 0x{addr:x} is outside the data space of {self.mcu}")
        return value

    def read_u16(self, addr: int) -> int:
        """Little-endian 16-bit value at addr, addr + 1 (e.g. OCR1A at 0x88, ICR1 at 0x86)."""
        return self.read_reg(addr) | (self.read_reg(addr + 1) << 8)

    def write_reg(self, addr: int, value: int) -> None:
        """Store a byte at a data-space address, bypassing simavr's I/O handlers."""
        if self._lib.bridge_mem_write(self._h(), int(addr), int(value) & 0xFF) != 0:
            raise EmulatorError(f"address 0x{addr:x} is outside the data space of {self.mcu}")

    # ---- EEPROM
    @property
    def eeprom_size(self) -> int:
        """EEPROM size in bytes."""
        return self._lib.bridge_eeprom_size(self._h())

    def eeprom_read(self) -> bytes:
        """The whole EEPROM as it is now."""
        n = self.eeprom_size
        buf = ctypes.create_string_buffer(n)
        if self._lib.bridge_eeprom_read(self._h(), 0, buf, n) != 0:
            raise EmulatorError("cannot read the EEPROM")
        return buf.raw

    def eeprom_write(self, data: bytes, offset: int = 0) -> None:
        """Overwrite EEPROM bytes from offset (e.g. before the first run_until, or to corrupt it before reset())."""
        data = bytes(data)
        if self._lib.bridge_eeprom_write(self._h(), int(offset), data, len(data)) != 0:
            raise EmulatorError(f"{len(data)} bytes at offset {offset} do not fit the {self.eeprom_size}-byte EEPROM")

    # ---- ADC
    def set_adc_mv(self, channel: int, mv: float) -> None:
        """Put a voltage, in millivolts, on ADC input `channel` (0-7: simavr 1.6 models no ADC8-15 on the ATmega2560).

        The firmware's next conversion reads it against its reference: AVCC and AREF are 5000 mV, so with the AVCC
        reference the 10-bit result is mv * 1023 / 5000 (simavr scales by 1023, not 1024).
        """
        mv_int = round(mv)
        if mv_int < 0 or self._lib.bridge_adc_set_mv(self._h(), int(channel), mv_int) != 0:
            raise EmulatorError(f"{self.mcu} has no ADC channel {channel}, or {mv} mV is negative")

    # ---- interrupts
    def set_irq_timing(self, datasheet_timing: bool) -> None:
        """True (the default): each interrupt entry takes the datasheet's response, 4 cycles on the ATmega328P and 5
        on the ATmega2560 (the PC pushed, before the vector's JMP), 4 or 5 more when it wakes the core from sleep, and
        a pending interrupt waits one instruction after RETI. False: simavr 1.6's own timing, a zero-cycle entry and
        wake-up and two instructions after RETI. Applies to interrupts entered from then on; RETI itself takes its
        datasheet cycles (4 or 5) either way."""
        self._lib.bridge_set_irq_timing(self._h(), 1 if datasheet_timing else 0)

    def irq_counts(self, vector: int | None = None) -> IrqCounts:
        """Interrupts entered through `vector` (its number in the vector table) since the chip was made, and the cycles
        from each entry, the response and any wake-up included, to the end of its RETI; a nested interrupt's cycles
        count in its outer one's too. None: all interrupts, and the cycles any of them was running (nested ones
        counted once), the CPU's time in interrupts."""
        entries, cycles = ctypes.c_uint64(), ctypes.c_uint64()
        if (
            self._lib.bridge_irq_counts(
                self._h(), -1 if vector is None else int(vector), ctypes.byref(entries), ctypes.byref(cycles)
            )
            != 0
        ):
            raise EmulatorError(f"no interrupt vector {vector}")
        return IrqCounts(entries.value, cycles.value)

    # ---- SPI and TWI
    def set_bus_timing(self, true_timing: bool) -> None:
        """True (the default): each SPI byte lasts 8 SCK periods and each TWI byte, address or data, 9 SCL periods at
        the clock the firmware set (SCL periods longer than 4294 cycles are capped). False: simavr's stock timing, a
        fixed 100 us per SPI byte, 9 us per TWI data byte and an instant SLA+W.

        Either way the bridge repairs two TWI faults of simavr 1.6: TWINT is cleared by writing a one (simavr kept it
        set, so a master polling TWINT ran ahead of the bus), and SLA+W ends with status 0x18 (ACK) or 0x20 (NACK)
        instead of 0x28 or 0x30."""
        self._lib.bridge_set_bus_timing(self._h(), 1 if true_timing else 0)

    @property
    def spi_bytes(self) -> int:
        """Bytes the firmware's SPI master has clocked so far, with or without a slave."""
        return self._lib.bridge_spi_bytes(self._h())

    def spi_attach(self, cs_port: str, cs_pin: int, exchange, select=None, ctx: int | None = None) -> "SpiSlave":
        """Attach an SPI slave whose chip select is cs_port/cs_pin (active low, while the chip drives it as an output).

        exchange and select are C functions (addresses, e.g. of a device model's functions in another ctypes
        library) or SPI_EXCHANGE_FN / SPI_SELECT_FN wrappers of Python callables, which are much slower. exchange
        hears every byte the master clocks, selected or not (an SD card counts its power-up clocks), at the cycle the
        byte ends; while the slave is selected, its return value is the byte the master reads for that same
        transfer. select (optional) hears each change of the chip select. ctx is passed to both.
        """

        def address(fn):
            return None if fn is None else fn if isinstance(fn, int) else ctypes.cast(fn, ctypes.c_void_p).value

        sid = self._lib.bridge_spi_attach(self._h(), _port_byte(cs_port), int(cs_pin), address(exchange), address(select), ctx)
        if sid < 0:
            raise EmulatorError(f"cannot attach an SPI slave on P{cs_port}{cs_pin} of {self.mcu} (code {sid})")
        self._spi_callbacks[sid] = (exchange, select)  # Python callbacks must live as long as C may call them
        return SpiSlave(self, sid)

    def spi_attach_test_slave(self, cs_port: str = "B", cs_pin: int = 4) -> "SpiSlave":
        """Attach the bridge's SPI test slave, selected while the chip drives cs_port/cs_pin low as an output.

        It answers each byte with the previous byte it received plus one (modulo 256); the first byte after each
        select reads 0. The default chip select is the Mega's D10 (PB4); the RedBoard's D10 is PB2.
        """
        sid = self._lib.bridge_spi_attach_test_slave(self._h(), _port_byte(cs_port), int(cs_pin))
        if sid < 0:
            raise EmulatorError(f"cannot attach an SPI slave on P{cs_port}{cs_pin} of {self.mcu} (code {sid})")
        return SpiSlave(self, sid)

    def i2c_add_device(self, addr: int, autoinc: str = "always", regs: bytes = b"") -> "I2cDevice":
        """Put an I2C register device (256 registers) at 7-bit address `addr` on the chip's TWI bus.

        A write transaction's first data byte sets the register pointer and further bytes are stored from it; a read
        returns bytes from the pointer. autoinc says when the pointer advances after a byte: "always"; "msb_flag"
        (LSM9DS1 magnetometer: only when bit 7 of the sub-address was set, bit 7 being stripped); "ctrl_bit"
        (LSM9DS1 accelerometer/gyroscope: while bit 2, IF_ADD_INC, of register 0x22 is set; it resets to 0x04 unless
        regs sets it). regs fills the registers from 0; the rest read 0. The device keeps its registers across
        reset() of the chip, as a separate chip would.
        """
        if autoinc not in I2C_AUTOINC_MODES:
            raise EmulatorError(f"autoinc is one of {sorted(I2C_AUTOINC_MODES)}, not {autoinc!r}")
        regs = bytes(regs)
        if len(regs) > 256:
            raise EmulatorError(f"an I2C device has 256 registers, not {len(regs)}")
        if not 0 <= int(addr) <= 0x7F:
            raise EmulatorError(f"an I2C address has 7 bits, not 0x{int(addr):x}")
        did = self._lib.bridge_i2c_add_device(self._h(), int(addr), I2C_AUTOINC_MODES[autoinc], regs, len(regs))
        if did == -3:
            raise EmulatorError(f"an I2C device at 0x{int(addr):02x} already exists")
        if did < 0:
            raise EmulatorError(f"cannot add an I2C device to {self.mcu} (code {did})")
        return I2cDevice(self, did, int(addr))


class SpiSlave:
    """An SPI slave attached to a Chip (see Chip.spi_attach_test_slave)."""

    def __init__(self, chip: Chip, slave_id: int):
        self.chip = chip
        self.slave_id = slave_id

    @property
    def counts(self) -> SpiSlaveCounts:
        """Bytes answered while selected, and selects, so far."""
        nbytes, selects = ctypes.c_uint64(), ctypes.c_uint64()
        code = self.chip._lib.bridge_spi_slave_counts(self.chip._h(), self.slave_id, ctypes.byref(nbytes), ctypes.byref(selects))
        if code != 0:
            raise EmulatorError(f"SPI slave {self.slave_id} is detached")
        return SpiSlaveCounts(nbytes.value, selects.value)

    def detach(self) -> None:
        """Take the slave off the bus."""
        if self.chip._lib.bridge_spi_detach(self.chip._h(), self.slave_id) != 0:
            raise EmulatorError(f"SPI slave {self.slave_id} is already detached")
        self.chip._spi_callbacks.pop(self.slave_id, None)


class I2cDevice:
    """An I2C register device on a Chip's TWI bus (see Chip.i2c_add_device); the host reads and writes its registers
    between run_until() calls, e.g. to update a sensor's output registers."""

    def __init__(self, chip: Chip, device_id: int, addr: int):
        self.chip = chip
        self.device_id = device_id
        self.addr = addr

    def write_regs(self, offset: int, data: bytes) -> None:
        """Store bytes in registers offset, offset + 1, ... (the firmware is not told)."""
        data = bytes(data)
        if not (0 <= offset and offset + len(data) <= 256):
            raise EmulatorError(f"{len(data)} bytes at register 0x{offset:x} do not fit 256 registers")
        self.chip._lib.bridge_i2c_regs_write(self.chip._h(), self.device_id, offset, data, len(data))

    def read_regs(self, offset: int = 0, n: int = 256) -> bytes:
        """Registers offset .. offset + n - 1 as they are now."""
        if not (0 <= offset and n >= 0 and offset + n <= 256):
            raise EmulatorError(f"{n} registers from 0x{offset:x} do not fit 256 registers")
        buf = ctypes.create_string_buffer(max(n, 1))
        self.chip._lib.bridge_i2c_regs_read(self.chip._h(), self.device_id, offset, buf, n)
        return buf.raw[:n]

    def written(self, clear: bool = True) -> dict[int, int]:
        """{register: number of firmware writes} for every register the firmware wrote since the last clear."""
        lib, h = self.chip._lib, self.chip._h()
        if lib.bridge_i2c_written(h, self.device_id, None, 0) <= 0:  # nothing written: the common case, no copy
            return {}
        counts = np.zeros(256, dtype=np.uint32)
        lib.bridge_i2c_written(h, self.device_id, counts.ctypes.data, 1 if clear else 0)
        return {int(r): int(counts[r]) for r in np.flatnonzero(counts)}

    def set_present(self, present: bool) -> None:
        """An absent device does not acknowledge its address (the firmware sees 0x20 for SLA+W, 0x48 for SLA+R)."""
        self.chip._lib.bridge_i2c_set_present(self.chip._h(), self.device_id, 1 if present else 0)

    @property
    def counts(self) -> I2cCounts:
        """Address phases and data bytes so far (see I2cCounts)."""
        vals = [ctypes.c_uint64() for _ in range(5)]
        self.chip._lib.bridge_i2c_counts(self.chip._h(), self.device_id, *(ctypes.byref(v) for v in vals))
        return I2cCounts(*(v.value for v in vals))
