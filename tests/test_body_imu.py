"""The bodies' IMU inputs (hil_sim.plant.body_imu): rest, a steady turn, the tail's rate, the field, the model's path."""

import math

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.model.generated_rhs import heading_rate, imposed_accel, tail_wheel_speed
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.params import load_params
from hil_sim.plant.body_imu import (
    EARTH_FIELD_GAUSS,
    BodyImus,
    ImuInputs,
    SensorInputs,
    body_accelerations,
    field_in_body,
    imu_unit_errors,
    noise_sigmas,
    rest_offsets,
)
from hil_sim.plant.sensors import Lsm9ds1

PARAMS = load_params()
P = PARAMS.model_vector()
G = PARAMS.g


def _steady_turn(imus, u, phi, theta0=0.3, n=5, dt=1e-3):
    """Samples of a robot turning steadily (phi held, phid = 0); the last one."""
    w = heading_rate(u, phi, 0.0, P)
    for k in range(n):
        out = imus.sample(k * dt, 0.0, 0.0, theta0 + w * k * dt, u, phi, 0.0)
    return out, w


def test_a_body_at_rest_reads_plus_g_on_z_and_no_rate():
    imus = BodyImus(PARAMS)
    for k in range(4):
        out = imus.sample(k * 1e-3, 1.0, -2.0, 0.7, 0.0, math.radians(-20), 0.0)
    assert isinstance(out, SensorInputs) and isinstance(out.head, ImuInputs)
    for imu in (out.head, out.tail):
        assert imu.specific_force_m_s2 == pytest.approx((0.0, 0.0, G), abs=1e-12)
        assert imu.angular_rate_rad_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert out.phi_rad == pytest.approx(math.radians(-20))


def test_a_steady_turn_reads_its_centripetal_acceleration_and_rate():
    u, phi = 0.3, math.radians(-15)  # the tail's heading turned clockwise: the head turns left
    out, w = _steady_turn(BodyImus(PARAMS), u, phi)
    radius = u / w
    assert w > 0 and radius == pytest.approx(-(PARAMS.l1 * math.cos(phi) + PARAMS.l2) / math.sin(phi))
    fx, fy, fz = out.head.specific_force_m_s2
    assert (fx, fy, fz) == pytest.approx((0.0, u**2 / radius, G), abs=1e-12)  # toward the centre: +y, the left
    assert out.head.angular_rate_rad_s[2] == pytest.approx(u / radius)
    # The tail circles the same centre at the same rate: purely lateral, v2 w, for a centre over a no-slip wheel.
    v2 = tail_wheel_speed(u, phi, 0.0, P)
    assert out.tail.specific_force_m_s2 == pytest.approx((0.0, v2 * w, G), abs=1e-12)


def test_an_offset_imu_adds_the_rotation_of_its_mounting_point():
    u, phi, r = 0.3, math.radians(10), 0.05
    out, w = _steady_turn(BodyImus(PARAMS, head_offset_m=(r, 0.0), tail_offset_m=(0.0, r)), u, phi)
    centred, _ = _steady_turn(BodyImus(PARAMS), u, phi)
    hx, hy, _ = out.head.specific_force_m_s2
    assert (hx, hy) == pytest.approx((-w * w * r, centred.head.specific_force_m_s2[1]), abs=1e-12)
    tx, ty, _ = out.tail.specific_force_m_s2
    cx, cy, _ = centred.tail.specific_force_m_s2
    assert (tx, ty) == pytest.approx((cx, cy - w * w * r), abs=1e-12)


def test_the_tail_rate_is_thetadot_plus_phid():
    rng = np.random.default_rng(3)
    for _ in range(20):
        u, phi, phid = rng.uniform(-0.5, 0.5), rng.uniform(-0.7, 0.7), rng.uniform(-8, 8)
        out = BodyImus(PARAMS).sample(0.0, 0.0, 0.0, 0.0, u, phi, phid)
        thetadot = heading_rate(u, phi, phid, P)
        assert out.head.angular_rate_rad_s == pytest.approx((0.0, 0.0, thetadot), abs=1e-12)
        assert out.tail.angular_rate_rad_s == pytest.approx((0.0, 0.0, thetadot + phid), abs=1e-12)


def test_the_field_turns_with_each_bodys_heading_and_keeps_its_norm():
    norm = math.hypot(*EARTH_FIELD_GAUSS)
    for theta, phi in ((0.0, 0.0), (0.4, -0.5), (2.0, 0.6), (-3.0, 0.3)):
        out = BodyImus(PARAMS).sample(0.0, 0.0, 0.0, theta, 0.0, phi, 0.0)
        assert out.head.field_gauss == pytest.approx(field_in_body(EARTH_FIELD_GAUSS, theta))
        assert out.tail.field_gauss == pytest.approx(field_in_body(EARTH_FIELD_GAUSS, theta + phi))
        for field in (out.head.field_gauss, out.tail.field_gauss):
            assert math.hypot(*field) == pytest.approx(norm)
            assert field[2] == pytest.approx(EARTH_FIELD_GAUSS[2])
    # Facing +y (theta = 90 deg), a field along the world's +x points to the body's right (-y).
    assert field_in_body((1.0, 0.0, 0.0), math.pi / 2) == pytest.approx((0.0, -1.0, 0.0), abs=1e-15)


@pytest.fixture(scope="module")
def gait():
    """The reference gait (25 deg, 1.5 Hz, 1 s ramp) from the model at 1 kHz, with its exact udot and phidd."""
    phi_input = SinePhi(math.radians(25), 1.5, 0.0, 1.0)
    traj = simulate(PARAMS, phi_input, 6.0, rate_hz=1000.0)
    phi, phid, phidd = phi_input.evaluate(traj.t_s)
    udot = np.array([imposed_accel(*row, P)[0] for row in zip(traj.theta_rad, traj.u_m_s, phi, phid, phidd)])
    exact = [body_accelerations(PARAMS, *row) for row in zip(traj.u_m_s, phi, phid, udot, phidd)]
    head = np.array([e[0] for e in exact])
    tail = np.array([e[1] for e in exact])
    return traj, phi, phid, phidd, udot, head, tail


def _harmonic_scale(freq_hz=1.5):
    # The gait's motion is the tail frequency and its harmonics; up to the 3rd, each time derivative is at most
    # (2 pi 3 f) times the one before.
    return (2 * math.pi * 3 * freq_hz) ** 2


def test_the_equations_match_the_model_paths_second_differences(gait):
    traj, phi, _, _, _, head, tail = gait
    h = traj.t_s[1] - traj.t_s[0]

    def second_difference(z):
        return (z[2:] - 2 * z[1:-1] + z[:-2]) / h**2

    def in_frame(ax, ay, heading):
        c, s = np.cos(heading), np.sin(heading)
        return np.column_stack((c * ax + s * ay, -s * ax + c * ay))

    inner = slice(1, -1)
    head_fd = in_frame(second_difference(traj.x_m), second_difference(traj.y_m), traj.theta_rad[inner])
    tail_fd = in_frame(second_difference(traj.x2_m), second_difference(traj.y2_m), (traj.theta_rad + phi)[inner])
    # Central differences err by h^2/12 times the 4th derivative, at most max|a| (2 pi 3f)^2 over the gait's first
    # three harmonics (about 5e-5 m/s^2 here); round-off adds 4 eps |x| / h^2 (1e-9).
    for fd, exact in ((head_fd, head[inner]), (tail_fd, tail[inner])):
        tol = np.abs(exact).max() * _harmonic_scale() * h**2 / 12 + 1e-8
        assert np.abs(fd - exact).max() < tol
    assert np.abs(head).max() > 0.2 and np.abs(tail).max() > 0.2  # the check is not of zeros


def test_streamed_finite_differences_match_the_exact_derivatives(gait):
    traj, phi, phid, phidd, udot, head, tail = gait
    h = traj.t_s[1] - traj.t_s[0]
    imus = BodyImus(PARAMS)
    out = [imus.sample(*row) for row in zip(traj.t_s, traj.x_m, traj.y_m, traj.theta_rad, traj.u_m_s, phi, phid)]
    got_head = np.array([o.head.specific_force_m_s2[:2] for o in out])
    got_tail = np.array([o.tail.specific_force_m_s2[:2] for o in out])
    steady = slice(3, None)  # from the third sample the backward differences are second order
    # They err by h^2/3 times the third derivative of u and phid: bounded by (udot, l2 phidd) times the harmonic
    # scale; about 1e-4 m/s^2 on the head, 1e-3 on the tail (measured: 6e-5 and 5e-5).
    tol_head = np.abs(udot).max() * _harmonic_scale() * h**2 / 3
    tol_tail = (np.abs(udot).max() + PARAMS.l2 * np.abs(phidd).max()) * _harmonic_scale() * h**2 / 3
    assert np.abs(got_head[steady] - head[steady]).max() < tol_head
    assert np.abs(got_tail[steady] - tail[steady]).max() < tol_tail
    # Given the derivatives, the sample is exact.
    given = BodyImus(PARAMS).sample(
        traj.t_s[500],
        traj.x_m[500],
        traj.y_m[500],
        traj.theta_rad[500],
        traj.u_m_s[500],
        phi[500],
        phid[500],
        udot_m_s2=udot[500],
        phidd_rad_s2=phidd[500],
    )
    assert given.tail.specific_force_m_s2[:2] == pytest.approx(tuple(tail[500]), abs=1e-12)


def test_a_repeated_time_replaces_the_sample_and_time_must_not_go_back():
    imus = BodyImus(PARAMS)
    imus.sample(0.0, 0, 0, 0, 0.0, 0, 0)
    imus.sample(1e-3, 0, 0, 0, 0.001, 0, 0)
    first = imus.sample(2e-3, 0, 0, 0, 0.002, 0, 0)
    again = imus.sample(2e-3, 0, 0, 0, 0.002, 0, 0)
    assert again == first and first.head.specific_force_m_s2[0] == pytest.approx(1.0)
    with pytest.raises(InputError):
        imus.sample(1e-3, 0, 0, 0, 0.0, 0, 0)
    with pytest.raises(InputError):
        BodyImus(PARAMS, head_offset_m=(0.1,))


def test_unit_errors_are_reproducible_sized_and_fit_the_lsm9ds1():
    a, b = imu_unit_errors(7), imu_unit_errors(7)
    assert set(a) == {"head", "tail"}
    for unit in ("head", "tail"):
        for key, value in a[unit].items():
            assert np.array_equal(value, b[unit][key])
    assert not np.array_equal(a["head"]["accel_bias_m_s2"], a["tail"]["accel_bias_m_s2"])
    assert not np.array_equal(a["head"]["accel_bias_m_s2"], imu_unit_errors(8)["head"]["accel_bias_m_s2"])
    accel_sigma, gyro_sigma = noise_sigmas(238.0)
    for unit in a.values():
        assert np.all((np.abs(unit["accel_bias_m_s2"]) >= 0.05) & (np.abs(unit["accel_bias_m_s2"]) <= 0.2))
        assert np.all(np.abs(unit["gyro_bias_rad_s"]) < 0.05)
        tilt_deg = math.degrees(math.acos(min(1.0, (np.trace(unit["mounting"]) - 1) / 2)))
        assert 0 < tilt_deg < 5.3  # at most 3 sigma on each of three axes
        assert (unit["accel_noise_m_s2"], unit["gyro_noise_rad_s"]) == (accel_sigma, gyro_sigma)
        imu = Lsm9ds1(0x6B, 0x1E, **unit)
        assert np.allclose(imu.ag.accel_bias_m_s2, unit["accel_bias_m_s2"])
    assert accel_sigma == pytest.approx(200e-6 * 9.80665 * math.sqrt(119.0))


def test_a_unit_at_rest_reads_its_bias_plus_gravity_through_its_mounting():
    unit = imu_unit_errors(3)["head"]
    imu = Lsm9ds1(0x6B, 0x1E, **{**unit, "accel_noise_m_s2": 0.0})
    imu.ag.firmware_write(0x20, [0x90])  # 238 Hz, +-4 g
    accel, gyro = rest_offsets(unit, G)
    counts = np.array(imu.ag.accel_counts_of((0.0, 0.0, G)))
    lsb = 0.122e-3 * 9.80665
    assert counts * lsb == pytest.approx(np.array([0.0, 0.0, G]) + accel, abs=lsb)
    assert np.array_equal(gyro, unit["gyro_bias_rad_s"])
    tilt = np.hypot(*(unit["mounting"] @ (0, 0, 1))[:2])
    assert np.hypot(*(accel - unit["accel_bias_m_s2"])[:2]) == pytest.approx(G * tilt)
