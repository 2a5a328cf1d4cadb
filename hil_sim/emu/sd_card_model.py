"""ctypes wrapper of the SD card model (sd_card.c, linked into the bridge library), for the rig, tests and benchmarks.

attach_to() puts a card on a chip's SPI bus, where the chip calls the model in C; the other methods let Python drive
the same code byte by byte.
"""

import ctypes
import functools
import os
from pathlib import Path
from typing import TYPE_CHECKING

from hil_sim.emu.build import build_bridge
from hil_sim.emu.errors import EmulatorError

if TYPE_CHECKING:
    from hil_sim.emu.chip import Chip, SpiSlave

BLOCK_BYTES = 512

KIND_SDHC = 0
KIND_SDSC = 1
FAULT_NONE = 0
FAULT_REMOVED = 1
FAULT_WRITE_ERROR = 2
FAULT_FULL = 3

_SIGNATURES = {
    "sd_card_open_kind": (ctypes.c_void_p, [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t]),
    "sd_card_close": (None, [ctypes.c_void_p]),
    "sd_card_select": (None, [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint64]),
    "sd_card_exchange": (ctypes.c_uint8, [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint64]),
    "sd_card_advance": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "sd_card_set_busy_cycles": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "sd_card_set_fault": (None, [ctypes.c_void_p, ctypes.c_int]),
    "sd_card_set_limit_block": (None, [ctypes.c_void_p, ctypes.c_uint32]),
    "sd_card_power_off": (None, [ctypes.c_void_p]),
    "sd_card_power_on": (None, [ctypes.c_void_p]),
    "sd_card_flush": (ctypes.c_int, [ctypes.c_void_p]),
    "sd_card_set_ncr_bytes": (None, [ctypes.c_void_p, ctypes.c_uint]),
    "sd_card_set_access_bytes": (None, [ctypes.c_void_p, ctypes.c_uint]),
    "sd_card_set_access_cycles": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "sd_card_set_stop_busy_cycles": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "sd_card_set_init_polls": (None, [ctypes.c_void_p, ctypes.c_uint]),
    "sd_card_set_power_up_bytes": (None, [ctypes.c_void_p, ctypes.c_uint]),
    "sd_card_capacity_blocks": (ctypes.c_uint32, [ctypes.c_void_p]),
    "sd_card_blocks_written": (ctypes.c_uint64, [ctypes.c_void_p]),
    "sd_card_blocks_read": (ctypes.c_uint64, [ctypes.c_void_p]),
    "sd_card_commands": (ctypes.c_uint64, [ctypes.c_void_p]),
    "sd_card_set_stall": (None, [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint32, ctypes.c_double, ctypes.c_uint64]),
    "sd_card_stall_next": (None, [ctypes.c_void_p, ctypes.c_uint64]),
    "sd_card_stalls": (ctypes.c_uint64, [ctypes.c_void_p]),
    "sd_card_last_stall_cycle": (ctypes.c_uint64, [ctypes.c_void_p]),
}


class SdCardError(EmulatorError):
    """The SD card model cannot be compiled, or an image cannot be opened as a card."""


@functools.cache
def _library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build_bridge()))  # sd_card.c is linked into the bridge library
    for name, (restype, argtypes) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    return lib


def create_image(path: str | os.PathLike, size_bytes: int, fill: bytes | None = None) -> Path:
    """Write a card image of size_bytes (a multiple of 512): sparse zeros, or fill repeated to the size."""
    if size_bytes <= 0 or size_bytes % BLOCK_BYTES:
        raise SdCardError(f"an SD image size must be a positive multiple of {BLOCK_BYTES} bytes, not {size_bytes}")
    path = Path(path)
    with open(path, "wb") as f:
        if fill:
            f.write((fill * (size_bytes // len(fill) + 1))[:size_bytes])
        else:
            f.truncate(size_bytes)
    return path


class SdCardModel:
    """One SD card on an image file, driven byte by byte like the bridge's SPI hook does.

    Parameters
    ----------
    image_path : path of the image file; its size is the capacity.
    kind : KIND_SDHC (block addressed) or KIND_SDSC (byte addressed, at most 1 GiB).
    """

    def __init__(self, image_path: str | os.PathLike, kind: int = KIND_SDHC):
        self._lib = _library()
        err = ctypes.create_string_buffer(512)
        handle = self._lib.sd_card_open_kind(os.fsencode(image_path), kind, err, len(err))
        if not handle:
            raise SdCardError(err.value.decode(errors="replace"))
        self._card = ctypes.c_void_p(handle)
        self._slaves = []  # SpiSlaves of chips the card is attached to

    def attach_to(self, chip: "Chip", cs_port: str, cs_pin: int) -> "SpiSlave":
        """Put the card on chip's SPI bus, selected while the chip drives cs_port/cs_pin low; returns the SpiSlave.

        The chip calls sd_card_exchange() and sd_card_select() itself, in C, with the bytes' cycles: no Python runs
        per byte. close() takes the card off every bus it is on first.
        """
        lib = self._lib
        exchange = ctypes.cast(lib.sd_card_exchange, ctypes.c_void_p).value
        select = ctypes.cast(lib.sd_card_select, ctypes.c_void_p).value
        slave = chip.spi_attach(cs_port, cs_pin, exchange, select, self._handle().value)
        self._slaves.append(slave)
        return slave

    def close(self) -> None:
        """Take the card off any SPI bus, commit every written block to the image and release it."""
        for slave in self._slaves:
            try:
                slave.detach()
            except EmulatorError:
                pass  # already detached, or its chip is closed
        self._slaves.clear()
        if self._card is not None:
            self._lib.sd_card_close(self._card)
            self._card = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _handle(self) -> ctypes.c_void_p:
        if self._card is None:
            raise SdCardError("the SD card is closed")
        return self._card

    def select(self, selected: bool, cycle: int) -> None:
        self._lib.sd_card_select(self._handle(), int(bool(selected)), cycle)

    def exchange(self, mosi: int, cycle: int) -> int:
        return self._lib.sd_card_exchange(self._handle(), mosi, cycle)

    def advance(self, cycle: int) -> None:
        self._lib.sd_card_advance(self._handle(), cycle)

    def set_busy_cycles(self, cycles: int) -> None:
        self._lib.sd_card_set_busy_cycles(self._handle(), cycles)

    def set_stall(self, cycles: int, every: int = 0, chance: float = 0.0, seed: int = 1) -> None:
        """Stall data block writes: their busy lasts cycles for every every-th block the card takes (0: none) and for
        each block with probability chance (seeded: the same blocks each run). cycles 0 turns stalls off."""
        self._lib.sd_card_set_stall(self._handle(), cycles, every, chance, seed)

    def stall_next(self, cycles: int) -> None:
        """The next data block the card takes stalls for cycles, whatever the pattern."""
        self._lib.sd_card_stall_next(self._handle(), cycles)

    @property
    def stalls(self) -> int:
        """Data blocks that stalled so far."""
        return self._lib.sd_card_stalls(self._handle())

    @property
    def last_stall_cycle(self) -> int:
        """The card's clock (cycles) when the last stall began."""
        return self._lib.sd_card_last_stall_cycle(self._handle())

    def set_fault(self, fault: int) -> None:
        self._lib.sd_card_set_fault(self._handle(), fault)

    def set_limit_block(self, block: int) -> None:
        self._lib.sd_card_set_limit_block(self._handle(), block)

    def power_off(self) -> None:
        self._lib.sd_card_power_off(self._handle())

    def power_on(self) -> None:
        self._lib.sd_card_power_on(self._handle())

    def flush(self) -> None:
        if self._lib.sd_card_flush(self._handle()) != 0:
            raise SdCardError("writing the SD card image failed")

    def set_ncr_bytes(self, n: int) -> None:
        self._lib.sd_card_set_ncr_bytes(self._handle(), n)

    def set_access_bytes(self, n: int) -> None:
        self._lib.sd_card_set_access_bytes(self._handle(), n)

    def set_access_cycles(self, cycles: int) -> None:
        self._lib.sd_card_set_access_cycles(self._handle(), cycles)

    def set_stop_busy_cycles(self, cycles: int) -> None:
        self._lib.sd_card_set_stop_busy_cycles(self._handle(), cycles)

    def set_init_polls(self, n: int) -> None:
        self._lib.sd_card_set_init_polls(self._handle(), n)

    def set_power_up_bytes(self, n: int) -> None:
        self._lib.sd_card_set_power_up_bytes(self._handle(), n)

    @property
    def capacity_blocks(self) -> int:
        return self._lib.sd_card_capacity_blocks(self._handle())

    @property
    def blocks_written(self) -> int:
        return self._lib.sd_card_blocks_written(self._handle())

    @property
    def blocks_read(self) -> int:
        return self._lib.sd_card_blocks_read(self._handle())

    @property
    def commands(self) -> int:
        return self._lib.sd_card_commands(self._handle())
