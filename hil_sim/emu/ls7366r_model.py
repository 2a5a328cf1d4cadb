"""ctypes wrapper of the LS7366R quadrature counter model (ls7366r.c, linked into the bridge library).

attach_to() puts a counter on a chip's SPI bus with its chip select and wires its INDEX/ input to a chip output; the
chip then calls the model in C. push_edges() feeds its A/B inputs at exact cycles, applied lazily when the counter is
next observed. The other methods drive the same code from Python, for tests.
"""

from __future__ import annotations

import ctypes
import functools
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hil_sim.emu.build import build_bridge
from hil_sim.emu.errors import EmulatorError

if TYPE_CHECKING:
    from hil_sim.emu.chip import Chip, SpiSlave

_u32p = ctypes.POINTER(ctypes.c_uint32)
_u8p = ctypes.POINTER(ctypes.c_uint8)
_u64p = ctypes.POINTER(ctypes.c_uint64)
_SIGNATURES = {
    "ls7366r_new": (ctypes.c_void_p, []),
    "ls7366r_free": (None, [ctypes.c_void_p]),
    "ls7366r_select": (None, [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64]),
    "ls7366r_exchange": (ctypes.c_uint8, [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint64]),
    "ls7366r_index": (None, [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64]),
    "ls7366r_push_edges": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]),
    "ls7366r_set_inputs": (None, [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]),
    "ls7366r_registers": (None, [ctypes.c_void_p, ctypes.c_uint64, _u32p, _u32p, _u8p, _u8p, _u8p]),
    "ls7366r_counts": (None, [ctypes.c_void_p, _u64p, _u64p, _u64p]),
}

# Instruction bytes (the datasheet's IR: operation in B7B6, register in B5B4B3) and the MDR0 bits the logger uses.
CLR, RD, WR, LOAD = 0x00, 0x40, 0x80, 0xC0
MDR0, MDR1, DTR, CNTR, OTR, STR = 0x08, 0x10, 0x18, 0x20, 0x28, 0x30


class Ls7366rRegisters(NamedTuple):
    cntr: int
    otr: int
    mdr0: int
    mdr1: int
    str: int


@functools.cache
def _library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build_bridge()))
    for name, (restype, argtypes) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    return lib


class Ls7366rModel:
    """One LS7366R counter, at power-up (every register 0, inputs low)."""

    def __init__(self):
        self._lib = _library()
        handle = self._lib.ls7366r_new()
        if not handle:
            raise EmulatorError("out of memory for an LS7366R model")
        self._q = ctypes.c_void_p(handle)
        self._slaves: list[SpiSlave] = []
        self._index: list[tuple[Chip, str, int]] = []

    def attach_to(self, chip: Chip, cs: tuple[str, int], index: tuple[str, int] | None = None) -> SpiSlave:
        """Put the counter on chip's SPI bus with chip select cs (port, pin) and INDEX/ on the chip's pin index."""
        lib = self._lib
        handle = self._handle().value
        slave = chip.spi_attach(
            cs[0],
            cs[1],
            ctypes.cast(lib.ls7366r_exchange, ctypes.c_void_p).value,
            ctypes.cast(lib.ls7366r_select, ctypes.c_void_p).value,
            handle,
        )
        self._slaves.append(slave)
        if index is not None:
            chip.listen_pin(index[0], index[1], ctypes.cast(lib.ls7366r_index, ctypes.c_void_p).value, handle)
            self._index.append((chip, *index))
        return slave

    def close(self) -> None:
        """Take the counter off its buses and pins and free it."""
        for slave in self._slaves:
            try:
                slave.detach()
            except EmulatorError:
                pass  # its chip is closed already
        for chip, port, pin in self._index:
            try:
                chip.unlisten_pin(port, pin, self._q.value)
            except EmulatorError:
                pass  # its chip is closed already
        self._slaves.clear()
        self._index.clear()
        if self._q is not None:
            self._lib.ls7366r_free(self._q)
            self._q = None

    def _handle(self) -> ctypes.c_void_p:
        if self._q is None:
            raise EmulatorError("the LS7366R model is closed")
        return self._q

    def push_edges(self, cycles, channels, levels) -> None:
        """Queue input edges: channel 0 = A, 1 = B, at non-decreasing cycles after the last one queued."""
        c = np.ascontiguousarray(cycles, dtype=np.uint64)
        if c.size == 0:
            return
        ch = np.ascontiguousarray(
            channels if np.shape(channels) == c.shape else np.broadcast_to(channels, c.shape), dtype=np.uint8
        )  # broadcast only a scalar: it costs more than the copy per slice
        lv = np.ascontiguousarray(levels if np.shape(levels) == c.shape else np.broadcast_to(levels, c.shape), dtype=np.uint8)
        code = self._lib.ls7366r_push_edges(self._handle(), c.size, c.ctypes.data, ch.ctypes.data, lv.ctypes.data)
        if code == -1:
            raise EmulatorError("LS7366R input edges must come in time order")
        if code != 0:
            raise EmulatorError("out of memory for LS7366R input edges")

    def set_inputs(self, a: int, b: int) -> None:
        """The A/B levels before any queued edge (no count)."""
        self._lib.ls7366r_set_inputs(self._handle(), int(bool(a)), int(bool(b)))

    def select(self, selected: bool, cycle: int) -> None:
        self._lib.ls7366r_select(self._handle(), int(bool(selected)), cycle)

    def exchange(self, mosi: int, cycle: int) -> int:
        return self._lib.ls7366r_exchange(self._handle(), mosi, cycle)

    def index(self, level: int, cycle: int) -> None:
        self._lib.ls7366r_index(self._handle(), int(bool(level)), cycle)

    def transaction(self, data: bytes, cycle: int) -> bytes:
        """Select, clock the bytes (an instruction, then data), deselect; the bytes read back."""
        self.select(True, cycle)
        out = bytes(self.exchange(b, cycle) for b in data)
        self.select(False, cycle)
        return out

    def registers(self, cycle: int) -> Ls7366rRegisters:
        """CNTR, OTR, MDR0, MDR1 and STR after the edges up to cycle."""
        cntr, otr = ctypes.c_uint32(), ctypes.c_uint32()
        mdr0, mdr1, status = ctypes.c_uint8(), ctypes.c_uint8(), ctypes.c_uint8()
        self._lib.ls7366r_registers(
            self._handle(),
            cycle,
            ctypes.byref(cntr),
            ctypes.byref(otr),
            ctypes.byref(mdr0),
            ctypes.byref(mdr1),
            ctypes.byref(status),
        )
        return Ls7366rRegisters(cntr.value, otr.value, mdr0.value, mdr1.value, status.value)

    @property
    def counts(self) -> dict[str, int]:
        """Illegal transitions (both inputs changed at one cycle), instructions and INDEX/ assertions so far."""
        illegal, instructions, pulses = ctypes.c_uint64(), ctypes.c_uint64(), ctypes.c_uint64()
        self._lib.ls7366r_counts(self._handle(), ctypes.byref(illegal), ctypes.byref(instructions), ctypes.byref(pulses))
        return {"illegal": illegal.value, "instructions": instructions.value, "index_pulses": pulses.value}
