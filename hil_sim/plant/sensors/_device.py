"""The part all sensor models share: a 256-byte register image, the firmware's writes to it, and the emulator link.

A model owns its output registers and computes them in update(); the firmware owns its configuration registers.
Without an emulator a test plays the firmware with firmware_write(). With one, attach(chip) puts the image on the
chip's TWI bus as an I2C device; each update() first pulls the writes the firmware made since the last update
(I2cDevice.written()) and, when there were any, the device's registers (I2cDevice.read_regs), then computes, then
pushes only the output registers (I2cDevice.write_regs), so nothing the firmware configured is ever overwritten.
The firmware does not run during an update, so pull and push see one consistent image.

Between updates only the firmware's writes change the device's registers (the host's go through this model), so
the model's image mirrors the device's and a slice without writes needs no read-back. A model keeps what it
decoded from its configuration registers until the firmware writes again. The model owns its device's record of
writes: clearing it elsewhere (I2cDevice.written()) hides those writes from the model.
"""

from __future__ import annotations

import math

import numpy as np

from hil_sim.errors import InputError

REGISTER_COUNT = 256
_isfinite = math.isfinite


def rng_of(rng) -> np.random.Generator:
    """A numpy Generator from a Generator, a seed (int or SeedSequence) or None (seed 0: reproducible by default)."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(0 if rng is None else rng)


def vector3(value, name: str) -> np.ndarray:
    """A float vector of shape (3,) from a scalar (all axes) or three values."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 finite values (or one for all axes), not {value!r}") from None
    if v.ndim == 0:
        v = np.full(3, float(v))
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be 3 finite values (or one for all axes), not {value!r}")
    return np.array(v, dtype=np.float64)


def floats3(value, name: str) -> tuple[float, float, float]:
    """vector3 as three Python floats; a tuple or list of three finite numbers (the per-slice case) skips numpy."""
    if type(value) is tuple or type(value) is list:
        try:
            x, y, z = value
            x, y, z = float(x), float(y), float(z)
        except (TypeError, ValueError):
            pass
        else:
            if _isfinite(x) and _isfinite(y) and _isfinite(z):
                return x, y, z
    x, y, z = vector3(value, name).tolist()  # the general case, and the errors
    return x, y, z


class RegisterDevice:
    """A register image at an I2C address, with the bridge's auto-increment mode ("always", "msb_flag", "ctrl_bit")."""

    def __init__(self, addr: int, autoinc: str, preset: dict[int, int] | None = None):
        if not 0 <= int(addr) <= 0x7F:
            raise InputError(f"an I2C address has 7 bits, not 0x{int(addr):x}")
        self.addr = int(addr)
        self.autoinc = autoinc
        self.regs = bytearray(REGISTER_COUNT)
        for reg, value in (preset or {}).items():
            self.regs[reg] = value
        self.device = None  # the hil_sim.emu I2cDevice once attached
        self._pending: dict[int, int] = {}  # firmware_write() registers not yet seen by update()
        self._decoded = False  # False: the configuration registers must be decoded again at the next update

    def registers(self) -> bytes:
        """The 256-byte register image as the firmware would read it now."""
        return bytes(self.regs)

    def attach(self, chip):
        """Put this part on an emulated chip's TWI bus (hil_sim.emu.Chip) and return its I2cDevice."""
        if self.device is not None:
            raise InputError(f"the device at 0x{self.addr:02x} is already attached")
        self.device = chip.i2c_add_device(self.addr, self.autoinc, bytes(self.regs))
        return self.device

    def firmware_write(self, reg: int, data) -> None:
        """Store bytes from register reg on, as a firmware I2C write with auto-increment would (tests, no emulator)."""
        data = bytes(data)
        if not (0 <= reg and reg + len(data) <= REGISTER_COUNT):
            raise InputError(f"{len(data)} bytes at register 0x{reg:x} do not fit 256 registers")
        self.regs[reg : reg + len(data)] = data
        if self.device is not None:
            self.device.write_regs(reg, data)
        for r in range(reg, reg + len(data)):
            self._pending[r] = self._pending.get(r, 0) + 1

    def reset_registers(self, preset: dict[int, int] | None = None) -> None:
        """Every register 0 but preset's, here and on the device (a power-on); decoded again at the next update."""
        regs = bytearray(REGISTER_COUNT)
        for reg, value in (preset or {}).items():
            regs[reg] = value
        self.regs[:] = regs
        if self.device is not None:
            self.device.write_regs(0, bytes(regs))
        self._decoded = False

    def _pull(self) -> dict[int, int]:
        """Take in the firmware's side: {register: writes} since the last pull, and the registers if it wrote."""
        written, self._pending = self._pending, {}
        if self.device is not None:
            fresh = self.device.written()
            if fresh:
                self.regs[:] = self.device.read_regs(0, REGISTER_COUNT)
                for reg, n in fresh.items():
                    written[reg] = written.get(reg, 0) + n
        return written

    def _push(self, first: int, last: int) -> None:
        """Give registers first..last (inclusive) to the device."""
        if self.device is not None:
            self.device.write_regs(first, bytes(self.regs[first : last + 1]))

    def _put(self, first: int, data: bytes) -> None:
        """Store output bytes from register first on, and give them to the device only if they changed."""
        end = first + len(data)
        if self.regs[first:end] != data:
            self.regs[first:end] = data
            if self.device is not None:
                self.device.write_regs(first, data)
