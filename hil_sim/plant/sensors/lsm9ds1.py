"""The LSM9DS1 9-axis IMU: specific force, angular rate and magnetic field in the body frame -> output registers.

Facts from the ST LSM9DS1 datasheet (DocID025715):

- Two I2C devices in one package. Accelerometer/gyroscope (AG) at 0x6B or 0x6A, WHO_AM_I (0x0F) = 0x68; its
  pointer auto-increments while CTRL_REG8 (0x22) bit 2 IF_ADD_INC is set ("ctrl_bit"; set at power-on).
  Magnetometer (M) at 0x1E or 0x1C, WHO_AM_I = 0x3D; auto-increments only when bit 7 of the sub-address is set
  ("msb_flag").
- AG: CTRL_REG1_G (0x10) ODR_G[7:5] FS_G[4:3]; CTRL_REG6_XL (0x20) ODR_XL[7:5] FS_XL[4:3]; CTRL_REG8 BLE bit 1
  (big-endian outputs). With the gyroscope on, both run at ODR_G (14.9, 59.5, 119, 238, 476, 952 Hz); the
  accelerometer alone runs at ODR_XL (10, 50, 119, 238, 476, 952 Hz). Outputs X, Y, Z little-endian int16:
  gyro OUT_X_L_G 0x18..0x1D, accel OUT_X_L_XL 0x28..0x2D; STATUS_REG (0x17, mirrored at 0x27) XLDA bit 0,
  GDA bit 1.
- M: CTRL_REG1_M (0x20) OM[6:5] DO[4:2] FAST_ODR bit 1 (DO: 0.625 .. 80 Hz; FAST_ODR: 1000, 560, 300, 155 Hz
  for low-power .. ultra-high performance); CTRL_REG2_M (0x21) FS[6:5]; CTRL_REG3_M (0x22) MD[1:0]
  (00 continuous, 01 single, 1x power-down, 11 at power-on); CTRL_REG4_M (0x23) BLE bit 1. Outputs OUT_X_L_M
  0x28..0x2D, STATUS_REG_M 0x27 (ZYXDA bit 3, XDA/YDA/ZDA bits 2:0).
- Sensitivities, table 3: accelerometer 0.061, 0.122, 0.244, 0.732 mg/LSB at +-2, 4, 8, 16 g; gyroscope 8.75,
  17.50, 70 mdps/LSB at 245, 500, 2000 dps; magnetometer 0.14, 0.29, 0.43, 0.58 mgauss/LSB at +-4, 8, 12,
  16 gauss.
- Axes (figure 1): the magnetometer's X axis points opposite the AG die's X; Y and Z agree (PX4's LSM9DS1 driver
  negates mag X for the same reason). MAG_AXES_FROM_AG holds that.

Model (per sensor axis, SI inputs in the body frame, M = mounting, the sensor-from-body rotation):

    accel_counts = round((M f + b_a + n_a) / (g0 * S_a))      f: specific force (a - g), m/s^2; at rest +1 g up
    gyro_counts  = round(deg(M w + b_g + n_g) / S_g)          w: angular rate, rad/s
    mag_counts   = round((A M B + b_m + n_m) / S_m)           B: field, gauss; A = MAG_AXES_FROM_AG

clipped to int16, with S the sensitivity of the range the firmware wrote (decoded again whenever it writes),
b a constant bias and n white noise (independent per axis and sample, seeded numpy Generator). A new sample is
taken at each output-data-rate tick (floor(t_s * ODR) changes) from the inputs of that update; between ticks the
registers hold and an update only checks its inputs and the firmware's writes. A powered-down output (ODR 0, MD
power-down) holds too. Data-ready bits are set once data exists and never cleared (the bridge does not report
register reads). The per-sample arithmetic is on Python floats, summed in the order written above (numpy's 3 x 3
matmul may fuse multiply-adds, differing in the last bit: a count only at an exact rounding tie).
"""

from __future__ import annotations

import math
import struct

import numpy as np

from hil_sim.errors import InputError
from hil_sim.plant.sensors._device import RegisterDevice, floats3, rng_of, vector3

G0_M_S2 = 9.80665  # standard gravity: 1 g
AG_ADDR_HIGH, AG_ADDR_LOW = 0x6B, 0x6A
M_ADDR_HIGH, M_ADDR_LOW = 0x1E, 0x1C
WHO_AM_I_AG, WHO_AM_I_M = 0x68, 0x3D
REG_WHO_AM_I = 0x0F
# AG die
REG_CTRL_REG1_G = 0x10
REG_STATUS_REG_G = 0x17
REG_OUT_X_L_G = 0x18
REG_CTRL_REG4 = 0x1E
REG_CTRL_REG5_XL = 0x1F
REG_CTRL_REG6_XL = 0x20
REG_CTRL_REG8 = 0x22
REG_STATUS_REG = 0x27
REG_OUT_X_L_XL = 0x28
# M die
REG_CTRL_REG1_M = 0x20
REG_CTRL_REG2_M = 0x21
REG_CTRL_REG3_M = 0x22
REG_CTRL_REG4_M = 0x23
REG_STATUS_REG_M = 0x27
REG_OUT_X_L_M = 0x28

# Range field code -> sensitivity (table 3) and full scale.
ACCEL_MG_PER_LSB = {0: 0.061, 1: 0.732, 2: 0.122, 3: 0.244}
ACCEL_FULL_SCALE_G = {0: 2, 1: 16, 2: 4, 3: 8}
GYRO_MDPS_PER_LSB = {0: 8.75, 1: 17.50, 3: 70.0}
GYRO_FULL_SCALE_DPS = {0: 245, 1: 500, 3: 2000}
MAG_MGAUSS_PER_LSB = {0: 0.14, 1: 0.29, 2: 0.43, 3: 0.58}
MAG_FULL_SCALE_GAUSS = {0: 4, 1: 8, 2: 12, 3: 16}
# Rate field code -> Hz.
AG_ODR_HZ = {1: 14.9, 2: 59.5, 3: 119.0, 4: 238.0, 5: 476.0, 6: 952.0}
XL_ONLY_ODR_HZ = {1: 10.0, 2: 50.0, 3: 119.0, 4: 238.0, 5: 476.0, 6: 952.0}
MAG_ODR_HZ = {0: 0.625, 1: 1.25, 2: 2.5, 3: 5.0, 4: 10.0, 5: 20.0, 6: 40.0, 7: 80.0}
MAG_FAST_ODR_HZ = {0: 1000.0, 1: 560.0, 2: 300.0, 3: 155.0}  # by OM
MAG_AXES_FROM_AG = np.diag([-1.0, 1.0, 1.0])

AG_POWER_ON = {REG_WHO_AM_I: WHO_AM_I_AG, REG_CTRL_REG4: 0x38, REG_CTRL_REG5_XL: 0x38, REG_CTRL_REG8: 0x04}
M_POWER_ON = {REG_WHO_AM_I: WHO_AM_I_M, REG_CTRL_REG1_M: 0x10, REG_CTRL_REG3_M: 0x03}


def misalignment(roll_rad: float = 0.0, pitch_rad: float = 0.0, yaw_rad: float = 0.0) -> np.ndarray:
    """Sensor-from-body rotation of a sensor turned by z-y-x Euler angles (yaw, then pitch, then roll) on the body.

    Returns M, shape (3, 3), with v_sensor = M @ v_body: M = (Rz(yaw) Ry(pitch) Rx(roll))^T. A sensor yawed
    +90 deg sees the body's +x as its -y.
    """
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return (rz @ ry @ rx).T


def _rotation(mounting) -> np.ndarray:
    m = np.eye(3) if mounting is None else np.asarray(mounting, dtype=np.float64)
    if m.shape != (3, 3) or not np.allclose(m @ m.T, np.eye(3), atol=1e-9) or np.linalg.det(m) < 0:
        raise InputError("mounting must be a 3 x 3 rotation matrix (orthonormal, determinant +1)")
    return m


def _rows(m: np.ndarray) -> tuple:
    """A 3 x 3 matrix as a tuple of row tuples of Python floats."""
    return tuple(tuple(row) for row in np.asarray(m, dtype=np.float64).tolist())


def _rotate(m: tuple, v: tuple) -> tuple[float, float, float]:
    """m @ v for a row-tuple matrix and a 3-tuple, summed left to right."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    x, y, z = v
    return m00 * x + m01 * y + m02 * z, m10 * x + m11 * y + m12 * z, m20 * x + m21 * y + m22 * z


def _count(value: float) -> int:
    """One int16 count: clipped to the register's range, rounded half to even (as numpy's rint)."""
    return round(-32768.0 if value < -32768.0 else 32767.0 if value > 32767.0 else value)


def _counts(value, per_lsb: float) -> tuple[int, int, int]:
    """Quantise three values to int16 counts: round half to even, clipped to the register's range."""
    x, y, z = value
    return _count(x / per_lsb), _count(y / per_lsb), _count(z / per_lsb)


def _noisy(a: tuple, b: tuple, noise: tuple | None, draw: tuple | None) -> tuple[float, float, float]:
    """(a + b) + noise * draw per axis; without noise, a + b."""
    if noise is None:
        return a[0] + b[0], a[1] + b[1], a[2] + b[2]
    return (a[0] + b[0] + noise[0] * draw[0], a[1] + b[1] + noise[1] * draw[1], a[2] + b[2] + noise[2] * draw[2])


_XYZ_FORMATS = (struct.Struct("<3h"), struct.Struct(">3h"))  # X, Y, Z int16: little-endian, or BLE set


class Lsm9ds1AccelGyro(RegisterDevice):
    """The LSM9DS1's accelerometer/gyroscope die (see the module docstring for the model).

    Parameters
    ----------
    addr : int
        0x6B (SDO_A/G high) or 0x6A.
    mounting : array (3, 3) or None
        Sensor-from-body rotation (misalignment(...)); identity when None.
    accel_bias_m_s2, gyro_bias_rad_s : float or array (3,)
        Constant bias per sensor axis.
    accel_noise_m_s2, gyro_noise_rad_s : float or array (3,)
        Standard deviation of the white noise per sample and sensor axis.
    rng : numpy Generator, seed or None
    """

    def __init__(
        self,
        addr: int = AG_ADDR_HIGH,
        mounting=None,
        accel_bias_m_s2=0.0,
        accel_noise_m_s2=0.0,
        gyro_bias_rad_s=0.0,
        gyro_noise_rad_s=0.0,
        rng=None,
    ):
        super().__init__(addr, "ctrl_bit", AG_POWER_ON)
        self.mounting = _rotation(mounting)
        self.accel_bias_m_s2 = vector3(accel_bias_m_s2, "accel_bias_m_s2")
        self.accel_noise_m_s2 = vector3(accel_noise_m_s2, "accel_noise_m_s2")
        self.gyro_bias_rad_s = vector3(gyro_bias_rad_s, "gyro_bias_rad_s")
        self.gyro_noise_rad_s = vector3(gyro_noise_rad_s, "gyro_noise_rad_s")
        if np.any(self.accel_noise_m_s2 < 0) or np.any(self.gyro_noise_rad_s < 0):
            raise InputError("noise standard deviations must be >= 0")
        self.rng = rng_of(rng)
        self.accel_counts = (0, 0, 0)
        self.gyro_counts = (0, 0, 0)
        self.samples = 0  # samples taken so far
        # The constructor's values as Python floats, for the per-sample arithmetic (no noise: no draws).
        self._mounting = _rows(self.mounting)
        self._accel_bias = tuple(self.accel_bias_m_s2.tolist())
        self._gyro_bias = tuple(self.gyro_bias_rad_s.tolist())
        noisy = bool(np.any(self.accel_noise_m_s2) or np.any(self.gyro_noise_rad_s))
        self._accel_noise = tuple(self.accel_noise_m_s2.tolist()) if noisy else None
        self._gyro_noise = tuple(self.gyro_noise_rad_s.tolist()) if noisy else None
        self._tick = None  # floor(t_s * ODR) of the last sample
        self._config = None  # decoded by _decode()

    # ---- what the firmware configured
    @property
    def accel_range_code(self) -> int:
        return self.regs[REG_CTRL_REG6_XL] >> 3 & 3

    @property
    def gyro_range_code(self) -> int:
        return self.regs[REG_CTRL_REG1_G] >> 3 & 3

    @property
    def accel_range_g(self) -> int:
        return ACCEL_FULL_SCALE_G[self.accel_range_code]

    @property
    def gyro_range_dps(self) -> int:
        return GYRO_FULL_SCALE_DPS.get(self.gyro_range_code, 0)

    @property
    def accel_mg_per_lsb(self) -> float:
        return ACCEL_MG_PER_LSB[self.accel_range_code]

    @property
    def gyro_mdps_per_lsb(self) -> float:
        if self.gyro_range_code not in GYRO_MDPS_PER_LSB:
            raise InputError(f"CTRL_REG1_G = 0x{self.regs[REG_CTRL_REG1_G]:02x}: FS_G = 10 is not available")
        return GYRO_MDPS_PER_LSB[self.gyro_range_code]

    @property
    def odr_hz(self) -> float:
        """The output data rate the firmware chose; 0 when both outputs are powered down."""
        odr_g, odr_xl = self.regs[REG_CTRL_REG1_G] >> 5, self.regs[REG_CTRL_REG6_XL] >> 5
        if odr_g:
            return AG_ODR_HZ.get(odr_g, 0.0)
        return XL_ONLY_ODR_HZ.get(odr_xl, 0.0)

    # ---- model
    def accel_counts_of(self, specific_force_m_s2) -> tuple[int, int, int]:
        """Counts for a body-frame specific force at the configured range, bias included, no noise."""
        return self._accel(floats3(specific_force_m_s2, "specific_force_m_s2"), None, self.accel_mg_per_lsb * 1e-3)

    def gyro_counts_of(self, angular_rate_rad_s) -> tuple[int, int, int]:
        """Counts for a body-frame angular rate at the configured range, bias included, no noise."""
        return self._gyro(floats3(angular_rate_rad_s, "angular_rate_rad_s"), None, self.gyro_mdps_per_lsb * 1e-3)

    def _accel(self, f: tuple, draw: tuple | None, per_lsb: float) -> tuple[int, int, int]:
        """Accelerometer counts: (M f + b + noise) / g0, quantised."""
        ax, ay, az = _noisy(_rotate(self._mounting, f), self._accel_bias, self._accel_noise if draw else None, draw)
        return _counts((ax / G0_M_S2, ay / G0_M_S2, az / G0_M_S2), per_lsb)

    def _gyro(self, w: tuple, draw: tuple | None, per_lsb: float) -> tuple[int, int, int]:
        """Gyroscope counts: deg(M w + b + noise), quantised."""
        rx, ry, rz = _noisy(_rotate(self._mounting, w), self._gyro_bias, self._gyro_noise if draw else None, draw)
        return _counts((math.degrees(rx), math.degrees(ry), math.degrees(rz)), per_lsb)

    def _decode(self) -> None:
        """What the update needs of the configuration registers: (rate Hz, accel on, gyro on, big endian, scales)."""
        r = self.regs
        gyro_code = r[REG_CTRL_REG1_G] >> 3 & 3
        gyro_per_lsb = GYRO_MDPS_PER_LSB[gyro_code] * 1e-3 if gyro_code in GYRO_MDPS_PER_LSB else None
        self._config = (
            self.odr_hz,
            r[REG_CTRL_REG6_XL] >> 5 != 0,
            r[REG_CTRL_REG1_G] >> 5 != 0,
            bool(r[REG_CTRL_REG8] & 0x02),
            self.accel_mg_per_lsb * 1e-3,
            gyro_per_lsb,
        )
        self._decoded = True

    def update(self, t_s: float, specific_force_m_s2, angular_rate_rad_s) -> bool:
        """Take a sample if an ODR tick passed since the last one; True if the outputs changed.

        specific_force_m_s2 : (3,) body-frame specific force (acceleration less gravity), m/s^2
        angular_rate_rad_s : (3,) body-frame angular rate, rad/s
        """
        f = floats3(specific_force_m_s2, "specific_force_m_s2")
        w = floats3(angular_rate_rad_s, "angular_rate_rad_s")
        if self._pull() or not self._decoded:
            self._decode()
        rate, accel_on, gyro_on, big_endian, accel_per_lsb, gyro_per_lsb = self._config
        if rate == 0.0:
            return False
        tick = math.floor(t_s * rate)
        if tick == self._tick:
            return False
        self._tick = tick
        if gyro_on and gyro_per_lsb is None:
            raise InputError(f"CTRL_REG1_G = 0x{self.regs[REG_CTRL_REG1_G]:02x}: FS_G = 10 is not available")
        xyz = _XYZ_FORMATS[big_endian]
        noisy = self._accel_noise is not None
        if accel_on:
            self.accel_counts = self._accel(f, tuple(self.rng.standard_normal(3).tolist()) if noisy else None, accel_per_lsb)
            xyz.pack_into(self.regs, REG_OUT_X_L_XL, *self.accel_counts)
        if gyro_on:
            self.gyro_counts = self._gyro(w, tuple(self.rng.standard_normal(3).tolist()) if noisy else None, gyro_per_lsb)
            xyz.pack_into(self.regs, REG_OUT_X_L_G, *self.gyro_counts)
        status = (0x01 if accel_on else 0) | (0x02 if gyro_on else 0)
        self.regs[REG_STATUS_REG_G] = self.regs[REG_STATUS_REG] = status
        self.samples += 1
        self._push(REG_STATUS_REG_G, REG_OUT_X_L_G + 5)
        self._push(REG_STATUS_REG, REG_OUT_X_L_XL + 5)
        return True


class Lsm9ds1Magnetometer(RegisterDevice):
    """The LSM9DS1's magnetometer die (see the module docstring for the model).

    Parameters
    ----------
    addr : int
        0x1E (SDO_M high) or 0x1C.
    mounting : array (3, 3) or None
        Sensor-from-body rotation of the package (the AG die's axes); the die's own axes follow from it.
    bias_gauss : float or array (3,)
        Constant offset per magnetometer axis (hard iron), gauss.
    noise_gauss : float or array (3,)
        Standard deviation of the white noise per sample and axis, gauss.
    rng : numpy Generator, seed or None
    """

    def __init__(self, addr: int = M_ADDR_HIGH, mounting=None, bias_gauss=0.0, noise_gauss=0.0, rng=None):
        super().__init__(addr, "msb_flag", M_POWER_ON)
        self.mounting = _rotation(mounting)
        self.bias_gauss = vector3(bias_gauss, "bias_gauss")
        self.noise_gauss = vector3(noise_gauss, "noise_gauss")
        if np.any(self.noise_gauss < 0):
            raise InputError("noise standard deviations must be >= 0")
        self.rng = rng_of(rng)
        self.mag_counts = (0, 0, 0)
        self.samples = 0
        self._axes = _rows(MAG_AXES_FROM_AG @ self.mounting)  # the M die's axes from the body's
        self._bias = tuple(self.bias_gauss.tolist())
        self._noise = tuple(self.noise_gauss.tolist()) if np.any(self.noise_gauss) else None
        self._tick = None
        self._config = None

    @property
    def range_code(self) -> int:
        return self.regs[REG_CTRL_REG2_M] >> 5 & 3

    @property
    def range_gauss(self) -> int:
        return MAG_FULL_SCALE_GAUSS[self.range_code]

    @property
    def mgauss_per_lsb(self) -> float:
        return MAG_MGAUSS_PER_LSB[self.range_code]

    @property
    def mode(self) -> str:
        """ "continuous", "single" or "power-down", from CTRL_REG3_M MD."""
        md = self.regs[REG_CTRL_REG3_M] & 3
        return ("continuous", "single", "power-down", "power-down")[md]

    @property
    def odr_hz(self) -> float:
        c1 = self.regs[REG_CTRL_REG1_M]
        if c1 & 0x02:
            return MAG_FAST_ODR_HZ[c1 >> 5 & 3]
        return MAG_ODR_HZ[c1 >> 2 & 7]

    def mag_counts_of(self, field_gauss) -> tuple[int, int, int]:
        """Counts for a body-frame field at the configured range, bias included, no noise."""
        return self._mag(floats3(field_gauss, "field_gauss"), None, self.mgauss_per_lsb * 1e-3)

    def _mag(self, field: tuple, draw: tuple | None, per_lsb: float) -> tuple[int, int, int]:
        """Magnetometer counts: A M B + b + noise, quantised."""
        return _counts(_noisy(_rotate(self._axes, field), self._bias, self._noise if draw else None, draw), per_lsb)

    def _decode(self) -> None:
        """What the update needs of the configuration registers: (MD bits, rate Hz, big endian, scale)."""
        md = self.regs[REG_CTRL_REG3_M] & 3
        self._config = (md, self.odr_hz if md == 0 else 0.0, bool(self.regs[REG_CTRL_REG4_M] & 0x02), self.mgauss_per_lsb * 1e-3)
        self._decoded = True

    def update(self, t_s: float, field_gauss) -> bool:
        """Take a sample if converting and an ODR tick passed (or a single conversion was asked for).

        field_gauss : (3,) body-frame magnetic field, gauss (the Earth's is about 0.25 to 0.65 gauss)
        """
        field = floats3(field_gauss, "field_gauss")
        if self._pull() or not self._decoded:
            self._decode()
        md, rate, big_endian, per_lsb = self._config
        if md >= 2:  # power-down
            return False
        if md == 0:  # continuous: at each ODR tick
            tick = math.floor(t_s * rate)
            if tick == self._tick:
                return False
            self._tick = tick
        self.mag_counts = self._mag(field, tuple(self.rng.standard_normal(3).tolist()) if self._noise else None, per_lsb)
        _XYZ_FORMATS[big_endian].pack_into(self.regs, REG_OUT_X_L_M, *self.mag_counts)
        self.regs[REG_STATUS_REG_M] = 0x0F  # ZYXDA, ZDA, YDA, XDA
        self.samples += 1
        self._push(REG_STATUS_REG_M, REG_OUT_X_L_M + 5)
        if md == 1:  # one conversion, then the die powers down (MD = 11)
            self.regs[REG_CTRL_REG3_M] |= 0x03
            self._push(REG_CTRL_REG3_M, REG_CTRL_REG3_M)
            self._decode()
        return True


class Lsm9ds1:
    """One LSM9DS1 package: both dies with one mounting, updated together.

    Parameters
    ----------
    ag_addr, m_addr : int
        0x6B / 0x1E (the head IMU) or 0x6A / 0x1C (the tail IMU).
    mounting : array (3, 3) or None
        Sensor-from-body rotation (misalignment(...)).
    seed : int, numpy SeedSequence or None
        Seeds the two dies' independent noise streams (0 when None).
    accel_bias_m_s2, accel_noise_m_s2, gyro_bias_rad_s, gyro_noise_rad_s, mag_bias_gauss, mag_noise_gauss
        See Lsm9ds1AccelGyro and Lsm9ds1Magnetometer.
    """

    def __init__(
        self,
        ag_addr: int = AG_ADDR_HIGH,
        m_addr: int = M_ADDR_HIGH,
        mounting=None,
        seed=None,
        accel_bias_m_s2=0.0,
        accel_noise_m_s2=0.0,
        gyro_bias_rad_s=0.0,
        gyro_noise_rad_s=0.0,
        mag_bias_gauss=0.0,
        mag_noise_gauss=0.0,
    ):
        ag_seq, m_seq = np.random.SeedSequence(0 if seed is None else seed).spawn(2)
        self.ag = Lsm9ds1AccelGyro(
            ag_addr,
            mounting,
            accel_bias_m_s2,
            accel_noise_m_s2,
            gyro_bias_rad_s,
            gyro_noise_rad_s,
            rng=np.random.default_rng(ag_seq),
        )
        self.mag = Lsm9ds1Magnetometer(m_addr, mounting, mag_bias_gauss, mag_noise_gauss, rng=np.random.default_rng(m_seq))

    def attach(self, chip):
        """Both dies on the chip's TWI bus; returns their I2cDevices (AG, M)."""
        return self.ag.attach(chip), self.mag.attach(chip)

    def update(self, t_s: float, specific_force_m_s2, angular_rate_rad_s, field_gauss) -> bool:
        """Update both dies (inputs in the body frame, SI units and gauss); True if either took a sample."""
        ag = self.ag.update(t_s, specific_force_m_s2, angular_rate_rad_s)
        return self.mag.update(t_s, field_gauss) or ag
