"""The I2C sensor register models (hil_sim.plant.sensors), without the emulator: conversions, ranges, noise, clock."""

import datetime as dt
import math

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.plant.sensors import G0_M_S2, As5600, Lsm9ds1, Lsm9ds1AccelGyro, Lsm9ds1Magnetometer, Pcf8523, misalignment
from hil_sim.plant.sensors.pcf8523 import unix_s_of

DEG = math.pi / 180


def s16(lo: int, hi: int) -> int:
    v = lo | hi << 8
    return v - 65536 if v >= 32768 else v


def xyz(regs: bytes, first: int) -> tuple[int, int, int]:
    return tuple(s16(regs[first + 2 * i], regs[first + 2 * i + 1]) for i in range(3))


def configured_ag(ctrl6_xl=0x90, ctrl1_g=0x88, **kw) -> Lsm9ds1AccelGyro:
    """An AG die the 'firmware' set to 238 Hz, +-4 g, 500 dps with BDU (the driver's default bytes)."""
    ag = Lsm9ds1AccelGyro(**kw)
    ag.firmware_write(0x22, [0x44])
    ag.firmware_write(0x20, [ctrl6_xl])
    ag.firmware_write(0x10, [ctrl1_g])
    return ag


def configured_mag(ctrl2_m=0x00, **kw) -> Lsm9ds1Magnetometer:
    mag = Lsm9ds1Magnetometer(**kw)
    mag.firmware_write(0x20, [0x7C, ctrl2_m, 0x00, 0x0C, 0x40])
    return mag


# ---- AS5600 -------------------------------------------------------------------------------------------------------


def test_as5600_angle_to_counts_and_wrap_at_4096():
    enc = As5600()
    cases = [
        (0.0, 0),
        (math.pi / 2, 1024),
        (math.pi, 2048),
        (2 * math.pi - 1e-9, 4095),
        (2 * math.pi, 0),
        (-1e-9, 4095),
        (-math.pi / 2, 3072),
        (5 * math.pi, 2048),
        (2 * math.pi / 4096 * 1.5, 1),
    ]
    for angle, counts in cases:
        assert enc.update(0.0, angle) == counts, angle
        regs = enc.registers()
        assert (regs[0x0C] & 0x0F) << 8 | regs[0x0D] == counts
        assert regs[0x0C] >> 4 == 0  # only 12 bits
        assert (regs[0x0E] & 0x0F) << 8 | regs[0x0F] == counts  # ZPOS 0: ANGLE = RAW ANGLE
    assert As5600.counts_of(math.pi / 2) == 1024


def test_as5600_offset_direction_and_zpos_written_by_the_firmware():
    enc = As5600(offset_rad=math.pi / 2, direction=-1)
    assert enc.update(0.0, 0.0) == 1024
    assert enc.update(0.0, math.pi / 2) == 0
    assert enc.update(0.0, math.pi) == 3072
    enc.firmware_write(0x01, [0x0C, 0x00])  # ZPOS = 3072
    enc.update(0.0, math.pi)
    assert enc.zpos_counts == 3072 and enc.raw_angle_counts == 3072 and enc.angle_counts == 0
    enc.update(0.0, 0.0)
    assert enc.angle_counts == (1024 - 3072) % 4096 == 2048
    regs = enc.registers()
    assert (regs[0x0E], regs[0x0F]) == (0x08, 0x00) and (regs[0x0C], regs[0x0D]) == (0x04, 0x00)
    enc.firmware_write(0x03, [0x01, 0x00])  # MPOS: a reduced range the model does not cover
    with pytest.raises(InputError):
        enc.update(0.0, 0.0)


def test_as5600_status_md_and_agc_limits():
    regs = As5600(agc_raw=100, magnitude_raw=1800).registers()
    assert regs[0x0B] == 0x20 and regs[0x1A] == 100 and (regs[0x1B] << 8 | regs[0x1C]) == 1800
    assert As5600(agc_raw=255).registers()[0x0B] == 0x20 | 0x10  # magnet too weak: gain at its maximum
    assert As5600(agc_raw=0).registers()[0x0B] == 0x20 | 0x08  # too strong: gain at its minimum
    assert As5600(agc_raw=128, agc_max=128).status_raw == 0x30  # 3.3 V mode's range
    assert As5600(magnet_detected=False).registers()[0x0B] == 0x00
    with pytest.raises(InputError):
        As5600(agc_raw=300)
    with pytest.raises(InputError):
        As5600(direction=2)


def test_as5600_noise_is_seeded_and_has_its_standard_deviation():
    angle = (1000.5 / 4096) * 2 * math.pi  # mid-count
    runs = []
    for _ in range(2):
        enc = As5600(noise_counts=3.0, rng=7)
        runs.append(np.array([enc.update(0.0, angle) for _ in range(4000)]))
    assert np.array_equal(runs[0], runs[1])
    assert abs(runs[0].mean() - 1000.0) < 0.3  # floor of (1000.5 + noise): mean 1000.0
    assert runs[0].std() == pytest.approx(math.sqrt(9 + 1 / 12), rel=0.05)  # noise plus quantisation
    other = As5600(noise_counts=3.0, rng=8)
    assert not np.array_equal(runs[0], [other.update(0.0, angle) for _ in range(4000)])


# ---- LSM9DS1 ------------------------------------------------------------------------------------------------------


def test_lsm9ds1_power_on_registers_and_no_output_until_configured():
    ag, mag = Lsm9ds1AccelGyro(), Lsm9ds1Magnetometer()
    regs = ag.registers()
    assert regs[0x0F] == 0x68 and regs[0x22] == 0x04 and regs[0x1E] == 0x38 and regs[0x1F] == 0x38
    assert mag.registers()[0x0F] == 0x3D and mag.registers()[0x22] == 0x03
    assert ag.autoinc == "ctrl_bit" and mag.autoinc == "msb_flag" and As5600().autoinc == "always"
    assert ag.odr_hz == 0.0 and mag.mode == "power-down"
    assert not ag.update(0.0, [0, 0, G0_M_S2], [1, 0, 0])
    assert not mag.update(0.0, [0.3, 0, 0])
    assert xyz(ag.registers(), 0x28) == (0, 0, 0) and xyz(mag.registers(), 0x28) == (0, 0, 0)


def test_lsm9ds1_one_g_on_z_reads_8197_counts_at_4g():
    ag = configured_ag()
    assert ag.accel_range_g == 4 and ag.odr_hz == 238.0
    assert ag.update(0.0, [0.0, 0.0, G0_M_S2], [0.0, 0.0, 0.0])
    assert ag.accel_counts == (0, 0, 8197)  # 1 / 0.122 mg = 8196.7
    regs = ag.registers()
    assert xyz(regs, 0x28) == (0, 0, 8197)
    assert regs[0x27] & 0x01 and regs[0x17] & 0x02


def test_lsm9ds1_90_dps_on_x_reads_5143_counts_at_500dps():
    ag = configured_ag()
    ag.update(0.0, [0.0, 0.0, 0.0], [90 * DEG, -45 * DEG, 0.0])
    assert ag.gyro_counts == (5143, -2571, 0)  # 90 / 17.5 mdps = 5142.9; -45 / 17.5 m = -2571.4
    assert xyz(ag.registers(), 0x18) == (5143, -2571, 0)


@pytest.mark.parametrize("fs_xl, g_counts", [(0, 16393), (2, 8197), (3, 4098), (1, 1366)])
@pytest.mark.parametrize("fs_g, dps_counts", [(0, 10286), (1, 5143), (3, 1286)])
def test_lsm9ds1_scale_follows_the_range_the_firmware_wrote(fs_xl, g_counts, fs_g, dps_counts):
    ag = configured_ag(ctrl6_xl=0x80 | fs_xl << 3, ctrl1_g=0x80 | fs_g << 3)
    ag.update(0.0, [0.0, 0.0, G0_M_S2], [90 * DEG, 0.0, 0.0])
    assert ag.accel_counts[2] == g_counts and ag.gyro_counts[0] == dps_counts


def test_lsm9ds1_range_change_mid_run_and_saturation():
    ag = configured_ag()
    ag.update(0.0, [5 * G0_M_S2, -5 * G0_M_S2, 0.0], [0.0, 0.0, 0.0])
    assert ag.accel_counts[:2] == (32767, -32768)  # beyond +-4 g
    ag.firmware_write(0x20, [0x98])  # +-8 g
    ag.update(0.01, [5 * G0_M_S2, -5 * G0_M_S2, 0.0], [0.0, 0.0, 0.0])
    assert ag.accel_range_g == 8 and ag.accel_counts[:2] == (20492, -20492)  # 5 / 0.244 mg
    ag.firmware_write(0x10, [0x90])  # FS_G = 10: "not available"
    with pytest.raises(InputError):
        ag.update(0.02, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_lsm9ds1_magnetometer_counts_axes_and_range():
    mag = configured_mag()
    assert mag.mode == "continuous" and mag.odr_hz == 80.0 and mag.range_gauss == 4
    assert mag.update(0.0, [0.5, 0.2, -0.4])
    assert mag.mag_counts == (-3571, 1429, -2857)  # 0.14 mgauss/LSB; the M die's X points opposite the AG die's
    assert xyz(mag.registers(), 0x28) == mag.mag_counts
    assert mag.registers()[0x27] & 0x08  # ZYXDA
    mag.firmware_write(0x21, [0x60])  # +-16 gauss
    mag.update(1.0, [0.5, 0.2, -0.4])
    assert mag.mag_counts == (-862, 345, -690)  # 0.58 mgauss/LSB


def test_lsm9ds1_samples_at_its_output_data_rates():
    imu = Lsm9ds1()
    for dev, data in ((imu.ag, {0x22: [0x44], 0x20: [0x90], 0x10: [0x88]}), (imu.mag, {0x20: [0x7C, 0, 0, 0x0C]})):
        for reg, value in data.items():
            dev.firmware_write(reg, value)
    for k in range(1000):  # 1 s in 1 ms slices
        imu.update(k * 1e-3, [0, 0, G0_M_S2], [0, 0, 0], [0.2, 0, 0.4])
    assert imu.ag.samples == 238 and imu.mag.samples == 80
    imu.ag.firmware_write(0x10, [0x00])  # gyroscope off: the accelerometer alone runs at ODR_XL
    imu.ag.firmware_write(0x20, [0x50])  # ODR_XL = 010: 50 Hz (59.5 Hz with the gyroscope on)
    n = imu.ag.samples
    for k in range(1000, 2000):
        imu.ag.update(k * 1e-3, [0, 0, G0_M_S2], [1, 1, 1])
    assert imu.ag.samples - n == 50 and imu.ag.gyro_counts == (0, 0, 0)
    assert imu.ag.registers()[0x27] == 0x01


def test_lsm9ds1_single_conversion_and_fast_odr():
    mag = configured_mag()
    mag.firmware_write(0x22, [0x01])  # single conversion
    assert mag.update(0.0, [0.1, 0, 0]) and mag.mode == "power-down"
    assert not mag.update(0.1, [0.2, 0, 0]) and mag.mag_counts[0] == -714
    mag.firmware_write(0x20, [0x62])  # FAST_ODR, ultra-high performance: 155 Hz
    mag.firmware_write(0x22, [0x00])
    assert mag.odr_hz == 155.0


def test_lsm9ds1_big_endian_outputs_when_ble_is_set():
    ag = configured_ag()
    ag.firmware_write(0x22, [0x46])  # BDU | IF_ADD_INC | BLE
    ag.update(0.0, [0, 0, G0_M_S2], [0, 0, 0])
    regs = ag.registers()
    assert (regs[0x2C], regs[0x2D]) == (8197 >> 8, 8197 & 0xFF)


def test_lsm9ds1_bias_and_white_noise_statistics():
    bias_a, noise_a = np.array([0.2, -0.1, 0.05]), 0.05  # m/s^2
    bias_g, noise_g = np.array([0.01, 0.0, -0.02]), 0.004  # rad/s
    ag = configured_ag(accel_bias_m_s2=bias_a, accel_noise_m_s2=noise_a, gyro_bias_rad_s=bias_g, gyro_noise_rad_s=noise_g, rng=3)
    accel, gyro = [], []
    for k in range(20000):
        assert ag.update(k / 238.0 + 1e-6, [0, 0, G0_M_S2], [0, 0, 0])
        accel.append(ag.accel_counts)
        gyro.append(ag.gyro_counts)
    accel, gyro = np.array(accel, float), np.array(gyro, float)
    a_lsb = G0_M_S2 * 0.122e-3
    g_lsb = 17.5e-3 * DEG
    expect_a = (bias_a + [0, 0, G0_M_S2]) / a_lsb
    # Means within 5 standard errors (0.30 and 0.09 counts), standard deviations within 3 % (their error: 0.5 %).
    assert np.allclose(accel.mean(axis=0), expect_a, atol=1.5)
    assert np.allclose(accel.std(axis=0), noise_a / a_lsb, rtol=0.03)  # 41.8 counts
    assert np.allclose(gyro.mean(axis=0), bias_g / g_lsb, atol=0.5)
    assert np.allclose(gyro.std(axis=0), noise_g / g_lsb, rtol=0.03)  # 13.1 counts
    assert abs(np.corrcoef(accel[:, 0], accel[:, 1])[0, 1]) < 0.05  # independent axes
    assert abs(np.corrcoef(accel[1:, 2], accel[:-1, 2])[0, 1]) < 0.05  # white: no correlation sample to sample


def test_lsm9ds1_noise_is_reproducible_per_seed():
    def run(seed):
        imu = Lsm9ds1(seed=seed, accel_noise_m_s2=0.1, gyro_noise_rad_s=0.01, mag_noise_gauss=0.002)
        imu.ag.firmware_write(0x20, [0x90])
        imu.ag.firmware_write(0x10, [0x88])
        imu.mag.firmware_write(0x20, [0x7C, 0, 0, 0x0C])
        out = []
        for k in range(200):
            imu.update(k * 5e-3, [0, 0, G0_M_S2], [0, 0, 0], [0.2, 0, 0.4])
            out.append(imu.ag.accel_counts + imu.ag.gyro_counts + imu.mag.mag_counts)
        return out

    assert run(11) == run(11)
    assert run(11) != run(12)


def test_lsm9ds1_misalignment_rotates_into_the_sensor_axes():
    m = misalignment(yaw_rad=90 * DEG)
    assert np.allclose(m @ [1, 0, 0], [0, -1, 0])  # the body's +x is the sensor's -y
    ag = configured_ag(mounting=m)
    ag.update(0.0, [G0_M_S2, 0, 0], [0, 0, 90 * DEG])
    assert ag.accel_counts == (0, -8197, 0) and ag.gyro_counts == (0, 0, 5143)
    tilt = configured_ag(mounting=misalignment(roll_rad=2 * DEG))
    tilt.update(0.0, [0, 0, G0_M_S2], [0, 0, 0])
    assert tilt.accel_counts == (0, round(math.sin(2 * DEG) / 0.122e-3), round(math.cos(2 * DEG) / 0.122e-3))
    for angles in ((0.1, -0.2, 0.3), (1.0, 0.5, -2.0)):
        r = misalignment(*angles)
        assert np.allclose(r @ r.T, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    mag = configured_mag(mounting=m)
    mag.update(0.0, [0.5, 0, 0])
    assert mag.mag_counts == (0, -3571, 0)  # rotated into the AG axes, then the M die's X flip (x is 0 here)
    with pytest.raises(InputError):
        Lsm9ds1AccelGyro(mounting=np.diag([1.0, 1.0, -1.0]))  # a reflection is no mounting
    with pytest.raises(InputError):
        configured_ag().update(0.0, [0, 0], [0, 0, 0])


# ---- PCF8523 ------------------------------------------------------------------------------------------------------


def time_regs(rtc: Pcf8523) -> bytes:
    return rtc.registers()[3:10]


def bcd(v: int) -> int:
    return (v // 10) << 4 | v % 10


def firmware_set_time(rtc: Pcf8523, t: dt.datetime, weekday: int | None = None) -> None:
    """What pcf8523_set_time does on the bus: STOP, the 7 time registers with OS clear, STOP released."""
    wd = (t.weekday() + 1) % 7 if weekday is None else weekday
    rtc.firmware_write(0x00, [0x20])
    rtc.firmware_write(0x03, [bcd(t.second), bcd(t.minute), bcd(t.hour), bcd(t.day), wd, bcd(t.month), bcd(t.year - 2000)])
    rtc.firmware_write(0x00, [0x00])


def test_pcf8523_power_on_registers():
    rtc = Pcf8523()
    regs = rtc.registers()
    assert regs[0:10] == bytes([0x00, 0x00, 0xE0, 0x80, 0x00, 0x00, 0x01, 0x06, 0x01, 0x00])
    assert rtc.os_flag and rtc.autoinc == "always"
    assert rtc.update(0.999) == dt.datetime(2000, 1, 1)
    assert rtc.update(1.0) == dt.datetime(2000, 1, 1, 0, 0, 1)
    assert rtc.registers()[3] == 0x81  # OS stays set while the clock runs


@pytest.mark.parametrize(
    "start, after, weekday",
    [
        (dt.datetime(2024, 1, 1, 23, 59, 59), dt.datetime(2024, 1, 2), 2),  # midnight
        (dt.datetime(2024, 4, 30, 23, 59, 59), dt.datetime(2024, 5, 1), 3),  # 30-day month
        (dt.datetime(2024, 2, 28, 23, 59, 59), dt.datetime(2024, 2, 29), 4),  # leap day
        (dt.datetime(2024, 2, 29, 23, 59, 59), dt.datetime(2024, 3, 1), 5),
        (dt.datetime(2023, 2, 28, 23, 59, 59), dt.datetime(2023, 3, 1), 3),  # no leap day
        (dt.datetime(2000, 2, 28, 23, 59, 59), dt.datetime(2000, 2, 29), 2),  # 2000 is a leap year
        (dt.datetime(2099, 12, 31, 23, 59, 58), dt.datetime(2099, 12, 31, 23, 59, 59), 4),
        (dt.datetime(2029, 12, 31, 23, 59, 59), dt.datetime(2030, 1, 1), 2),  # new year
    ],
)
def test_pcf8523_rollover_in_bcd(start, after, weekday):
    rtc = Pcf8523(start=start, oscillator_stopped=False, t0_s=10.0)
    assert rtc.update(10.5) == start
    assert rtc.update(11.0) == after
    r = time_regs(rtc)
    assert r == bytes(
        [bcd(after.second), bcd(after.minute), bcd(after.hour), bcd(after.day), weekday, bcd(after.month), bcd(after.year - 2000)]
    )


def test_pcf8523_runs_from_emulated_time_and_counts_days():
    rtc = Pcf8523(start=dt.datetime(2024, 2, 27, 12, 0, 0), oscillator_stopped=False)
    assert rtc.update(3 * 86400 + 0.2) == dt.datetime(2024, 3, 1, 12, 0, 0)
    assert rtc.unix_s(3 * 86400 + 0.2) == unix_s_of(dt.datetime(2024, 3, 1, 12))
    assert time_regs(rtc)[4] == 5  # Friday
    fast = Pcf8523(start=dt.datetime(2024, 1, 1), oscillator_stopped=False, drift_ppm=100.0)
    assert fast.update(10000.0) == dt.datetime(2024, 1, 1, 2, 46, 41)  # 1 s fast after 10^4 s


def test_pcf8523_set_by_the_firmware_clears_os_and_restarts_half_a_second_later():
    rtc = Pcf8523()  # power-on: OS set
    rtc.update(3.3)
    firmware_set_time(rtc, dt.datetime(2024, 2, 29, 23, 59, 59))
    assert rtc.update(5.25) == dt.datetime(2024, 2, 29, 23, 59, 59)
    assert not rtc.os_flag and time_regs(rtc)[0] == 0x59
    assert rtc.update(5.74) == dt.datetime(2024, 2, 29, 23, 59, 59)
    assert rtc.update(5.75) == dt.datetime(2024, 3, 1)  # first tick 0.5 s after the STOP release
    assert rtc.update(6.75) == dt.datetime(2024, 3, 1, 0, 0, 1)
    assert time_regs(rtc) == bytes([0x01, 0x00, 0x00, 0x01, 5, 0x03, 0x24])


def test_pcf8523_time_written_without_stop_keeps_the_phase_and_the_firmwares_weekday():
    rtc = Pcf8523(start=dt.datetime(2024, 1, 1), oscillator_stopped=False, t0_s=0.3)
    rtc.update(2.0)
    rtc.firmware_write(0x04, [0x30])  # minutes only; the other registers hold the time as read
    assert rtc.update(2.2) == dt.datetime(2024, 1, 1, 0, 30, 1)
    assert rtc.update(2.29) == dt.datetime(2024, 1, 1, 0, 30, 1)
    assert rtc.update(2.31) == dt.datetime(2024, 1, 1, 0, 30, 2)  # ticks stay at 0.3 s past the second
    rtc.firmware_write(0x07, [0])  # the firmware numbers Monday 0
    rtc.update(2.4)
    assert rtc.update(86400 + 3.0).day == 2
    assert time_regs(rtc)[4] == 1


def test_pcf8523_stop_freezes_the_clock_until_released():
    rtc = Pcf8523(start=dt.datetime(2024, 6, 1, 8, 0, 0), oscillator_stopped=False)
    rtc.firmware_write(0x00, [0x20])
    assert rtc.update(0.7) == dt.datetime(2024, 6, 1, 8, 0, 0) and rtc.stopped
    assert rtc.update(100.0) == dt.datetime(2024, 6, 1, 8, 0, 0)
    rtc.firmware_write(0x00, [0x00])
    assert rtc.update(200.0) == dt.datetime(2024, 6, 1, 8, 0, 0)
    assert rtc.update(200.5) == dt.datetime(2024, 6, 1, 8, 0, 1)


def test_pcf8523_twelve_hour_mode_os_and_battery_flags():
    rtc = Pcf8523(start=dt.datetime(2024, 6, 1, 13, 5, 0), oscillator_stopped=False, battery_low=True)
    assert rtc.registers()[2] & 0x04
    rtc.firmware_write(0x00, [0x08])  # 12-hour mode
    rtc.update(0.0)
    assert rtc.registers()[5] == 0x20 | 0x01  # PM, 1 o'clock
    rtc.firmware_write(0x00, [0x00])
    rtc.update(0.1)
    assert rtc.registers()[5] == 0x13
    rtc.interrupt_oscillator()
    assert rtc.registers()[3] & 0x80
    rtc.update(0.2)
    assert rtc.registers()[3] & 0x80  # stays until the firmware clears it
    rtc.firmware_write(0x03, [0x00])
    rtc.update(0.3)
    assert not rtc.os_flag and rtc.registers()[3] == 0x00


def test_pcf8523_rejects_what_it_cannot_hold():
    with pytest.raises(InputError):
        Pcf8523(start=dt.datetime(1999, 12, 31))
    rtc = Pcf8523(oscillator_stopped=False)
    rtc.firmware_write(0x03, [0x7A])  # not BCD
    with pytest.raises(InputError):
        rtc.update(0.0)
    rtc = Pcf8523(oscillator_stopped=False)
    rtc.firmware_write(0x06, [0x30])  # January has 31 days, but it is February
    rtc.firmware_write(0x08, [0x02])
    with pytest.raises(InputError):
        rtc.update(0.0)


# ---- per-slice cost: the bus is touched only when something changed -----------------------------------------------


class FakeI2cDevice:
    """hil_sim.emu.I2cDevice's host side, counting calls; bus_write() plays the firmware."""

    def __init__(self, regs: bytes):
        self.regs = bytearray(256)
        self.regs[: len(regs)] = regs
        self.pending: dict[int, int] = {}
        self.reads = self.writes = 0

    def write_regs(self, offset: int, data: bytes) -> None:
        self.writes += 1
        self.regs[offset : offset + len(data)] = data

    def read_regs(self, offset: int = 0, n: int = 256) -> bytes:
        self.reads += 1
        return bytes(self.regs[offset : offset + n])

    def written(self, clear: bool = True) -> dict[int, int]:
        out = self.pending
        if clear:
            self.pending = {}
        return dict(out)

    def bus_write(self, reg: int, data) -> None:
        for i, b in enumerate(data):
            self.regs[reg + i] = b
            self.pending[reg + i] = self.pending.get(reg + i, 0) + 1


class FakeChip:
    def i2c_add_device(self, addr, autoinc, regs):
        return FakeI2cDevice(regs)


def test_updates_read_back_only_after_firmware_writes_and_push_only_what_changed():
    imu, enc, rtc = Lsm9ds1(), As5600(), Pcf8523(start=dt.datetime(2024, 1, 1), oscillator_stopped=False)
    ag, mag = imu.attach(FakeChip())
    enc_dev, rtc_dev = enc.attach(FakeChip()), rtc.attach(FakeChip())
    ag.bus_write(0x20, [0x90])
    ag.bus_write(0x10, [0x88])
    mag.bus_write(0x20, [0x7C, 0x00, 0x00, 0x0C, 0x40])
    for k in range(100):
        imu.update(k * 1e-3, [0, 0, G0_M_S2], [0, 0, 0.1], [0.2, 0, 0.4])
        enc.update(k * 1e-3, 0.3)
        rtc.update(k * 1e-3)
    assert (ag.reads, mag.reads, enc_dev.reads, rtc_dev.reads) == (1, 1, 0, 0)  # the firmware wrote once
    assert ag.writes == 2 * imu.ag.samples and imu.ag.samples == 24  # status and outputs at 238 Hz only
    assert mag.writes == imu.mag.samples == 8
    assert enc_dev.writes == 1 and rtc_dev.writes == 1  # the angle and the time held still
    for dev, model in ((ag, imu.ag), (mag, imu.mag), (enc_dev, enc), (rtc_dev, rtc)):
        assert dev.regs == model.regs  # the model's image mirrors the device's
    ag.bus_write(0x10, [0x00])  # gyroscope off: takes effect at the next update
    ag.bus_write(0x20, [0x50])  # ODR_XL 50 Hz
    n = imu.ag.samples
    for k in range(100, 1100):
        imu.ag.update(k * 1e-3, [0, 0, G0_M_S2], [1, 1, 1])
    assert imu.ag.samples - n == 50 and ag.reads == 2


def test_reset_registers_is_a_power_on_that_the_next_update_decodes():
    imu = Lsm9ds1()
    ag, mag = imu.attach(FakeChip())
    ag.bus_write(0x20, [0x90])
    ag.bus_write(0x10, [0x88])
    assert imu.ag.update(0.0, [0, 0, G0_M_S2], [0, 0, 0])
    imu.ag.reset_registers({0x0F: 0x68, 0x22: 0x04})
    assert ag.regs[0x20] == 0 and ag.regs[0x28:0x2E] == bytes(6) and imu.ag.regs == ag.regs
    assert not imu.ag.update(1.0, [0, 0, G0_M_S2], [0, 0, 0])  # powered down until configured again
    ag.bus_write(0x20, [0x90])
    assert imu.ag.update(1.01, [0, 0, G0_M_S2], [0, 0, 0]) and imu.ag.accel_counts == (0, 0, 8197)


def test_sample_arithmetic_matches_a_numpy_reference_on_misaligned_mountings():
    """Python floats summed in the datasheet's order: the counts numpy gives (it may fuse multiply-adds)."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        m = misalignment(*rng.normal(0.0, 0.05, 3))
        bias_a, bias_g, bias_m = rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3), rng.normal(0, 0.02, 3)
        ag = configured_ag(mounting=m, accel_bias_m_s2=bias_a, gyro_bias_rad_s=bias_g)
        mag = configured_mag(mounting=m, bias_gauss=bias_m)
        ag.update(0.0, [0, 0, 0], [0, 0, 0])
        mag.update(0.0, [0, 0, 0])
        for v in rng.normal(0.0, 5.0, (2000, 3)):
            a = np.clip(np.rint((m @ v + bias_a) / G0_M_S2 / 0.122e-3), -32768, 32767)
            g = np.clip(np.rint(np.degrees(m @ v + bias_g) / 17.5e-3), -32768, 32767)
            b = np.clip(np.rint((np.diag([-1.0, 1, 1]) @ m @ v + bias_m) / 0.14e-3), -32768, 32767)
            assert ag.accel_counts_of(v) == tuple(a.astype(int))
            assert ag.gyro_counts_of(tuple(v)) == tuple(g.astype(int))
            assert mag.mag_counts_of(list(v)) == tuple(b.astype(int))


def test_inputs_are_checked_at_every_update_sample_due_or_not():
    ag = configured_ag()
    assert ag.update(0.0, (0.0, 0.0, G0_M_S2), (0.0, 0.0, 0.0))
    assert not ag.update(0.001, (0.0, 0.0, G0_M_S2), np.zeros(3))  # no tick yet
    for bad in ((0.0, math.nan, 0.0), [0.0, 0.0], "abc", [[1.0], [2.0], [3.0]], (0.0, math.inf, 1.0)):
        with pytest.raises(InputError):
            ag.update(0.002, bad, (0.0, 0.0, 0.0))
    mag = configured_mag()
    assert mag.update(0.0, 0.3) and mag.mag_counts == (-2143, 2143, 2143)  # a scalar is all axes
