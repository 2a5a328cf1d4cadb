"""What each body's IMU measures as the landfish moves on level ground: specific force, angular rate, magnetic field.

Frames and signs (hil_sim/model, docs/model.md): the head's centre of mass is at r1 = (x, y) with heading theta;
the tail's heading is theta + phi, and its centre of mass is r2 = r1 - l1 e(theta) - l2 e(theta + phi), with
e(a) = (cos a, sin a), n(a) = (-sin a, cos a). phi > 0 turns the tail's heading counter-clockwise, which swings its
rear end to the head's right. Each body frame has x forward along its heading, y to its left, z up (the frame of
wagging_inputs and lsm9ds1.py). Both bodies stay level, so gravity is along -z and a body at rest reads +g on z.

Kinematics (u: the head's forward speed; ' = d/dt):

    thetadot = A u + B phid,  A = -sin phi / D,  B = -l2 / D,  D = l1 cos phi + l2     (the tail's no-slip constraint)
    thetaddot = A u' + B phidd + phid (A_phi u + B_phi phid),
                A_phi = -(l1 + l2 cos phi) / D^2,  B_phi = -l1 l2 sin phi / D^2
    head CoM, head frame:  a1 = (u', u thetadot)                      (a centre over a no-slip axle)
    tail CoM, along e(theta) and n(theta):
                           h = (u' + l1 thetadot^2, u thetadot - l1 thetaddot)
    tail CoM, tail frame:  a2 = (h_x cos phi + h_y sin phi + l2 w2^2,  -h_x sin phi + h_y cos phi - l2 w2')
                           with w2 = thetadot + phid, the tail's yaw rate

The tail's lateral component equals v2 w2 (v2 = u cos phi - l1 thetadot sin phi, its speed along its heading), as a
no-slip centre's must. An IMU mounted at offset r = (r_x, r_y) from its body's centre of mass (body frame, m) adds
(-w' r_y - w^2 r_x, w' r_x - w^2 r_y). Specific force = acceleration - gravity = (a_x, a_y, g); angular rate =
(0, 0, w) with w = thetadot (head) or thetadot + phid (tail); field = Rz(psi)^T B_earth with psi = theta (head) or
theta + phi (tail): B_earth is given in the frame of a body heading +x.

The plant's state (x, y, theta, u, phi, phid) gives everything above except u' and phidd. BodyImus takes them from
the caller when it has them, else differentiates u and phid over the last three samples (second-order backward
differences on any spacing; first order after the second sample, zero at the first): the error is h^2/3 times the
third derivative, under 1e-4 m/s^2 at 1 ms steps for the reference gait, and a jump in phidd (a hard stop, a new PWM
duty) shows as a 1.5x overshoot for one sample.

Per-unit imperfections (imu_unit_errors): the LSM9DS1 datasheet (DocID025715 Rev 3, Table 3) gives typical offsets
of +-90 mg (LA_TyOff), +-30 dps (G_TyOff) and +-1 gauss (M_TyOff) before any calibration. This module draws smaller
residuals, of the kind the paper reports after its "standard calibration procedures": accelerometers biased at rest
in all three axes (the paper gives no figure; 0.05 to 0.2 m/s^2 here). The project found no noise density in that
datasheet, so the densities below are assumptions, to be replaced by a measured figure.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from hil_sim.errors import InputError
from hil_sim.params import Params
from hil_sim.plant.sensors.lsm9ds1 import G0_M_S2, misalignment

EARTH_FIELD_GAUSS = (0.20, 0.02, -0.43)  # about Europe's, in the frame of a level body heading +x (logger_rig's value)
FIRMWARE_AG_ODR_HZ = 238.0  # the logger firmware's accelerometer/gyroscope rate (firmware/lib/sensors/lsm9ds1.cpp)
# Noise: assumed (see the module docstring). White noise over a bandwidth of ODR / 2.
ACCEL_NOISE_UG_RTHZ = 200.0  # micro-g per sqrt(Hz): 2.2 mg RMS at 238 Hz
GYRO_NOISE_DPS_RTHZ = 0.015  # dps per sqrt(Hz): 0.16 dps RMS at 238 Hz
MAG_NOISE_MGAUSS = 3.0  # mgauss RMS per sample (the firmware reads the magnetometer at 80 Hz)
# Per-unit residuals after the bench calibration (magnitudes; signs and axes random, seeded).
ACCEL_BIAS_RANGE_M_S2 = (0.05, 0.2)  # |bias| per axis, uniform in this range
GYRO_BIAS_SIGMA_RAD_S = 0.01
MAG_BIAS_SIGMA_GAUSS = 0.05  # hard iron: the motor, the steel rods
MISALIGNMENT_SIGMA_DEG = 1.0  # roll, pitch and yaw of each board on its body, clipped at 3 sigma
UNITS = ("head", "tail")


@dataclasses.dataclass(frozen=True)
class ImuInputs:
    """One body's IMU inputs in its body frame: specific force (m/s^2), angular rate (rad/s), field (gauss)."""

    specific_force_m_s2: tuple[float, float, float]
    angular_rate_rad_s: tuple[float, float, float]
    field_gauss: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class SensorInputs:
    """What the sensors measure at one instant: the joint angle and both bodies' IMU inputs."""

    phi_rad: float
    head: ImuInputs
    tail: ImuInputs


def _constraint(params: Params, phi_rad: float) -> tuple[float, float, float, float]:
    """(A, B, dA/dphi, dB/dphi) of thetadot = A u + B phid (module docstring)."""
    l1, l2 = params.l1, params.l2
    s, c = math.sin(phi_rad), math.cos(phi_rad)
    d = l1 * c + l2
    return -s / d, -l2 / d, -(l1 + l2 * c) / d**2, -l1 * l2 * s / d**2


def heading_accel(
    params: Params, u_m_s: float, phi_rad: float, phid_rad_s: float, udot_m_s2: float, phidd_rad_s2: float
) -> float:
    """thetaddot (rad/s^2), the time derivative of the no-slip heading rate."""
    a, b, a_phi, b_phi = _constraint(params, phi_rad)
    return a * udot_m_s2 + b * phidd_rad_s2 + phid_rad_s * (a_phi * u_m_s + b_phi * phid_rad_s)


def body_accelerations(
    params: Params,
    u_m_s: float,
    phi_rad: float,
    phid_rad_s: float,
    udot_m_s2: float,
    phidd_rad_s2: float,
    head_offset_m=(0.0, 0.0),
    tail_offset_m=(0.0, 0.0),
) -> tuple:
    """Planar accelerations of the two IMU points, each in its own body frame, and the bodies' yaw rates.

    Returns ((head a_x, a_y), (tail a_x, a_y), (head w, tail w)) in m/s^2 and rad/s; offsets are each IMU's
    position from its body's centre of mass (body frame, m). Equations in the module docstring.
    """
    l1, l2 = params.l1, params.l2
    s, c = math.sin(phi_rad), math.cos(phi_rad)
    a, b, a_phi, b_phi = _constraint(params, phi_rad)
    w1 = a * u_m_s + b * phid_rad_s  # = generated_rhs.heading_rate
    w1d = a * udot_m_s2 + b * phidd_rad_s2 + phid_rad_s * (a_phi * u_m_s + b_phi * phid_rad_s)
    w2, w2d = w1 + phid_rad_s, w1d + phidd_rad_s2
    head = (udot_m_s2, u_m_s * w1)
    hx, hy = udot_m_s2 + l1 * w1 * w1, u_m_s * w1 - l1 * w1d
    tail = (hx * c + hy * s + l2 * w2 * w2, -hx * s + hy * c - l2 * w2d)
    return _at(head, w1, w1d, head_offset_m), _at(tail, w2, w2d, tail_offset_m), (w1, w2)


def _at(a, w, wd, offset) -> tuple[float, float]:
    """A rigid body's acceleration at a point offset from its centre (planar, body frame)."""
    rx, ry = offset
    return a[0] - wd * ry - w * w * rx, a[1] + wd * rx - w * w * ry


def field_in_body(field_gauss, heading_rad: float) -> tuple[float, float, float]:
    """The Earth's field (given for a body heading +x) as a level body heading heading_rad sees it."""
    bx, by, bz = field_gauss
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return (c * bx + s * by, -s * bx + c * by, float(bz))


def backward_derivative(t, f) -> float:
    """d f / dt at the last of up to three samples: second order on any spacing, first order with two, 0 with one."""
    if len(t) < 2:
        return 0.0
    if len(t) == 2:
        return (f[1] - f[0]) / (t[1] - t[0])
    h1, h2 = t[1] - t[0], t[2] - t[1]
    return f[0] * h2 / (h1 * (h1 + h2)) - f[1] * (h1 + h2) / (h1 * h2) + f[2] * (h1 + 2 * h2) / (h2 * (h1 + h2))


class BodyImus:
    """Both bodies' IMU inputs from the plant's state, once a slice: sample(t, x, y, theta, u, phi, phid).

    Parameters
    ----------
    params : Params
        The rig constants (l1, l2, g).
    head_offset_m, tail_offset_m : (2,) m
        Each IMU's position from its body's centre of mass, in the body frame (x forward, y left).
    field_gauss : (3,) gauss
        The Earth's field in the frame of a level body heading +x.
    gravity_m_s2 : float or None
        Gravity's magnitude (default params.g, the model's).

    Stateful: it keeps the last three (t, u, phid) to differentiate. A sample at the time of the last one replaces
    it (a repeated query does not count twice); one earlier than the last raises InputError.
    """

    def __init__(
        self,
        params: Params,
        head_offset_m=(0.0, 0.0),
        tail_offset_m=(0.0, 0.0),
        field_gauss=EARTH_FIELD_GAUSS,
        gravity_m_s2: float | None = None,
    ):
        self.params = params
        self.head_offset_m = _offset(head_offset_m, "head_offset_m")
        self.tail_offset_m = _offset(tail_offset_m, "tail_offset_m")
        self.field_gauss = tuple(float(v) for v in field_gauss)
        self.gravity_m_s2 = float(params.g if gravity_m_s2 is None else gravity_m_s2)
        self._history: collections.deque = collections.deque(maxlen=3)

    def sample(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        theta_rad: float,
        u_m_s: float,
        phi_rad: float,
        phid_rad_s: float,
        *,
        udot_m_s2: float | None = None,
        phidd_rad_s2: float | None = None,
    ) -> SensorInputs:
        """The sensors' inputs at t_s for the plant's state (x, y unused: level ground is the same everywhere).

        udot_m_s2 and phidd_rad_s2, when given, replace the finite differences.
        """
        t_s = float(t_s)
        h = self._history
        if h and t_s < h[-1][0]:
            raise InputError(f"BodyImus.sample at {t_s} s, before the last sample at {h[-1][0]} s")
        if h and t_s == h[-1][0]:
            h.pop()
        h.append((t_s, float(u_m_s), float(phid_rad_s)))
        t = [row[0] for row in h]
        if udot_m_s2 is None:
            udot_m_s2 = backward_derivative(t, [row[1] for row in h])
        if phidd_rad_s2 is None:
            phidd_rad_s2 = backward_derivative(t, [row[2] for row in h])
        head_a, tail_a, (w1, w2) = body_accelerations(
            self.params, u_m_s, phi_rad, phid_rad_s, udot_m_s2, phidd_rad_s2, self.head_offset_m, self.tail_offset_m
        )
        g = self.gravity_m_s2
        head = ImuInputs((head_a[0], head_a[1], g), (0.0, 0.0, w1), field_in_body(self.field_gauss, theta_rad))
        tail = ImuInputs((tail_a[0], tail_a[1], g), (0.0, 0.0, w2), field_in_body(self.field_gauss, theta_rad + phi_rad))
        return SensorInputs(float(phi_rad), head, tail)


def _offset(value, name: str) -> tuple[float, float]:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be two finite numbers (x forward, y left, m), not {value!r}")
    return float(v[0]), float(v[1])


def noise_sigmas(ag_odr_hz: float = FIRMWARE_AG_ODR_HZ) -> tuple[float, float]:
    """Per-sample white-noise standard deviations (accel m/s^2, gyro rad/s) at an output rate, bandwidth ODR / 2."""
    if not (math.isfinite(ag_odr_hz) and ag_odr_hz > 0):
        raise InputError(f"the output data rate must be > 0 Hz, not {ag_odr_hz!r}")
    root_bw = math.sqrt(ag_odr_hz / 2.0)
    return ACCEL_NOISE_UG_RTHZ * 1e-6 * G0_M_S2 * root_bw, math.radians(GYRO_NOISE_DPS_RTHZ) * root_bw


def imu_unit_errors(seed: int, ag_odr_hz: float = FIRMWARE_AG_ODR_HZ) -> dict[str, dict]:
    """Reproducible per-unit imperfections: {"head": kwargs, "tail": kwargs} for Lsm9ds1(ag_addr, m_addr, **kwargs).

    Each unit's kwargs: mounting (3 x 3, a misalignment of about 1 deg per axis), seed (its noise streams),
    accel_bias_m_s2 (3,), accel_noise_m_s2, gyro_bias_rad_s (3,), gyro_noise_rad_s, mag_bias_gauss (3,),
    mag_noise_gauss. Magnitudes are the module's constants; the same seed gives the same units.
    """
    accel_sigma, gyro_sigma = noise_sigmas(ag_odr_hz)
    units = {}
    for name, child in zip(UNITS, np.random.SeedSequence(int(seed)).spawn(len(UNITS))):
        rng = np.random.default_rng(child)
        lo, hi = ACCEL_BIAS_RANGE_M_S2
        limit = 3.0 * MISALIGNMENT_SIGMA_DEG
        angles = np.radians(np.clip(rng.normal(0.0, MISALIGNMENT_SIGMA_DEG, 3), -limit, limit))
        units[name] = {
            "mounting": misalignment(*angles),
            "seed": int(child.generate_state(1)[0]),
            "accel_bias_m_s2": rng.uniform(lo, hi, 3) * rng.choice((-1.0, 1.0), 3),
            "accel_noise_m_s2": accel_sigma,
            "gyro_bias_rad_s": rng.normal(0.0, GYRO_BIAS_SIGMA_RAD_S, 3),
            "gyro_noise_rad_s": gyro_sigma,
            "mag_bias_gauss": rng.normal(0.0, MAG_BIAS_SIGMA_GAUSS, 3),
            "mag_noise_gauss": MAG_NOISE_MGAUSS * 1e-3,
        }
    return units


def rest_offsets(unit: dict, gravity_m_s2: float) -> tuple[np.ndarray, np.ndarray]:
    """What a unit (one imu_unit_errors entry) reads at rest on level ground, less the ideal (0, 0, g) and 0.

    Returns (accel m/s^2, gyro rad/s) per sensor axis: the accelerometer's bias plus gravity seen through the
    misaligned mounting (about 0.17 m/s^2 on x or y per degree of tilt), and the gyro's bias. This is what the
    analysis's bias at rest (host/analysis/imu.py) should find, up to noise.
    """
    gravity = np.array([0.0, 0.0, float(gravity_m_s2)])
    mounting = np.asarray(unit.get("mounting", np.eye(3)), dtype=np.float64)
    accel = mounting @ gravity + np.asarray(unit.get("accel_bias_m_s2", 0.0)) - gravity
    return np.broadcast_to(accel, (3,)).copy(), np.broadcast_to(np.asarray(unit.get("gyro_bias_rad_s", 0.0)), (3,)).copy()
