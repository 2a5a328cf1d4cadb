"""The joint's AS5600 magnetic absolute encoder: magnet angle -> RAW ANGLE, ANGLE, STATUS, AGC and MAGNITUDE registers.

Facts from the ams AS5600 datasheet (DS000365): I2C address 0x36; 12-bit angles, 4096 counts per turn, stored
high byte first with value bits 11:8 in bits 3:0 of the high register (RAW ANGLE 0x0C/0x0D, ANGLE 0x0E/0x0F,
MAGNITUDE 0x1B/0x1C, ZPOS 0x01/0x02); STATUS 0x0B with MD (bit 5, magnet detected), ML (bit 4, AGC at maximum
gain: magnet too weak) and MH (bit 3, AGC at minimum gain: magnet too strong); AGC 0x1A, 0..255 at 5 V. The
register pointer auto-increments ("always"; the chip's hold on the angle pairs is invisible to pair reads).

Model: raw = floor((direction * angle + offset) / 2 pi * 4096 + noise) mod 4096, with optional white noise in
counts. ANGLE = (RAW ANGLE - ZPOS) mod 4096, ZPOS as the firmware wrote it (full range: MPOS and MANG are not
modelled and must stay 0). MD follows magnet_detected; ML and MH follow the AGC value at its limits.
"""

from __future__ import annotations

import math

from hil_sim.errors import InputError
from hil_sim.plant.sensors._device import RegisterDevice, rng_of

AS5600_ADDR = 0x36
AS5600_COUNTS_PER_REV = 4096
REG_ZPOS_H = 0x01
REG_MPOS_H = 0x03
REG_MANG_H = 0x05
REG_STATUS = 0x0B
REG_RAW_ANGLE_H = 0x0C
REG_ANGLE_H = 0x0E
REG_AGC = 0x1A
REG_MAGNITUDE_H = 0x1B
STATUS_MH = 0x08
STATUS_ML = 0x10
STATUS_MD = 0x20
AGC_MAX_5V = 255


class As5600(RegisterDevice):
    """AS5600 register model.

    Parameters
    ----------
    offset_rad : float
        Magnet angle at the joint's zero: raw counts read offset_rad / 2 pi * 4096 at angle 0.
    direction : int
        +1 if the angle grows with raw counts (DIR pin to GND and the magnet turning clockwise seen from the chip's
        top), -1 otherwise.
    agc_raw : int
        AGC register, 0..agc_max; 0 sets MH (magnet too strong), agc_max sets ML (too weak).
    magnitude_raw : int
        MAGNITUDE register, 0..4095.
    magnet_detected : bool
        STATUS.MD.
    noise_counts : float
        Standard deviation of white noise added before quantisation, in counts (0: none).
    rng : numpy Generator, int seed or None
        Noise source (seed 0 when None).
    """

    def __init__(
        self,
        addr: int = AS5600_ADDR,
        offset_rad: float = 0.0,
        direction: int = 1,
        agc_raw: int = 128,
        magnitude_raw: int = 2048,
        magnet_detected: bool = True,
        noise_counts: float = 0.0,
        agc_max: int = AGC_MAX_5V,
        rng=None,
    ):
        super().__init__(addr, "always")
        if direction not in (1, -1):
            raise InputError(f"direction is +1 or -1, not {direction!r}")
        if not 0 <= agc_raw <= agc_max <= 255 or not 0 <= magnitude_raw <= 4095 or noise_counts < 0:
            raise InputError("agc_raw must be in 0..agc_max (<= 255), magnitude_raw in 0..4095, noise_counts >= 0")
        self.offset_rad = float(offset_rad)
        self.direction = direction
        self.agc_raw = int(agc_raw)
        self.agc_max = int(agc_max)
        self.magnitude_raw = int(magnitude_raw)
        self.magnet_detected = bool(magnet_detected)
        self.noise_counts = float(noise_counts)
        self.rng = rng_of(rng)
        self.raw_angle_counts = 0
        self._write_outputs()

    @staticmethod
    def counts_of(angle_rad: float) -> int:
        """Raw counts of a magnet angle, noise-free: floor(angle / 2 pi * 4096) mod 4096."""
        return math.floor(angle_rad / (2.0 * math.pi) * AS5600_COUNTS_PER_REV) % AS5600_COUNTS_PER_REV

    @property
    def zpos_counts(self) -> int:
        """ZPOS as the firmware left it."""
        return (self.regs[REG_ZPOS_H] & 0x0F) << 8 | self.regs[REG_ZPOS_H + 1]

    @property
    def angle_counts(self) -> int:
        """ANGLE: RAW ANGLE less ZPOS, modulo 4096."""
        return (self.raw_angle_counts - self.zpos_counts) % AS5600_COUNTS_PER_REV

    @property
    def status_raw(self) -> int:
        """STATUS from magnet_detected and the AGC's limits."""
        status = STATUS_MD if self.magnet_detected else 0
        if self.agc_raw == 0:
            status |= STATUS_MH
        elif self.agc_raw == self.agc_max:
            status |= STATUS_ML
        return status

    def _outputs(self) -> tuple[bytes, bytes]:
        """STATUS, RAW ANGLE and ANGLE (0x0B..0x0F); AGC and MAGNITUDE (0x1A..0x1C)."""
        raw, angle, magnitude = self.raw_angle_counts, self.angle_counts, self.magnitude_raw
        return (
            bytes((self.status_raw, raw >> 8 & 0x0F, raw & 0xFF, angle >> 8 & 0x0F, angle & 0xFF)),
            bytes((self.agc_raw, magnitude >> 8 & 0x0F, magnitude & 0xFF)),
        )

    def _write_outputs(self) -> None:
        angles, agc = self._outputs()
        self.regs[REG_STATUS : REG_ANGLE_H + 2] = angles
        self.regs[REG_AGC : REG_MAGNITUDE_H + 2] = agc

    def update(self, t_s: float, angle_rad: float) -> int:
        """New output registers for the magnet at angle_rad (the joint angle phi) at emulated time t_s.

        Returns the RAW ANGLE in counts. Gives STATUS..ANGLE and AGC..MAGNITUDE to the chip when attached and changed.
        """
        del t_s  # no sampling delay is modelled: the registers follow the angle at each update
        self._pull()
        r = self.regs
        if r[REG_MPOS_H] or r[REG_MPOS_H + 1] or r[REG_MANG_H] or r[REG_MANG_H + 1]:
            raise InputError("the AS5600 model covers the full range only: MPOS and MANG must stay 0")
        x = (self.direction * angle_rad + self.offset_rad) / (2.0 * math.pi) * AS5600_COUNTS_PER_REV
        if self.noise_counts:
            x += self.noise_counts * self.rng.standard_normal()
        self.raw_angle_counts = math.floor(x) % AS5600_COUNTS_PER_REV
        angles, agc = self._outputs()
        self._put(REG_STATUS, angles)
        self._put(REG_AGC, agc)
        return self.raw_angle_counts
