"""The sensors library end to end: its drivers, built for the ATmega2560, in the emulator against the register models.

The fixture tests/emu_fixtures/sensor_read.cpp runs the drivers of firmware/lib/sensors on a polled TWI master at
400 kHz; the AS5600, two LSM9DS1 and the PCF8523 of hil_sim.plant.sensors sit on its bus. Between commands the
models update once per 1 ms slice; while a command runs they hold still, so what the firmware reads must equal, in
raw counts, what the models last reported.
"""

import datetime as dt
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hil_sim.plant.sensors import G0_M_S2, As5600, Lsm9ds1, Pcf8523, misalignment

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).with_name("emu_fixtures")
SENSORS = ROOT / "firmware" / "lib" / "sensors"
SOURCES = sorted(SENSORS.glob("*.cpp"))
F_CPU_HZ = 16_000_000
MS = F_CPU_HZ // 1000
AVR_FLAGS = ["-mmcu=atmega2560", f"-DF_CPU={F_CPU_HZ}UL", "-Os", "-std=gnu++11", "-Wall", "-Wextra", "-Werror"]
SCL_CYCLES_400KHZ = 16 + 2 * 12
# Bytes on the bus for one full read (SLA+W, register, SLA+R, data per transfer): per IMU accel, gyro and mag at
# 3 + 6 each, then the AS5600's RAW ANGLE at 3 + 2.
FULL_READ_BYTES = 2 * 3 * (3 + 6) + (3 + 2)
SAMPLE_PERIOD_CYCLES = F_CPU_HZ // 200  # the logger's 200 Hz


def _run(cmd):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def elf(tmp_path_factory):
    if shutil.which("avr-g++") is None:
        pytest.fail("avr-g++ is missing: apt-get install gcc-avr avr-libc")
    out = tmp_path_factory.mktemp("sensor_fw") / "sensor_read.elf"
    build = _run(
        [
            "avr-g++",
            *AVR_FLAGS,
            "-DFIXTURE_BAUD=250000UL",
            f"-I{FIXTURES}",
            f"-I{SENSORS}",
            str(FIXTURES / "sensor_read.cpp"),
            *map(str, SOURCES),
            "-o",
            str(out),
        ]
    )
    assert build.returncode == 0, build.stderr
    return out


def motion(t_s: float):
    """Body-frame inputs that keep changing: (phi rad, specific force m/s^2, rate rad/s, field gauss)."""
    w = 2 * math.pi * 1.5
    phi = 0.4 * math.sin(w * t_s)
    force = [1.5 * math.sin(w * t_s), 0.3 * math.cos(w * t_s), G0_M_S2]
    rate = [0.1, -0.2 * math.cos(w * t_s), 0.4 * w * math.cos(w * t_s)]
    field = [0.22 * math.cos(phi), 0.22 * math.sin(phi), -0.41]
    return phi, force, rate, field


class SensorRig:
    """The fixture firmware on an ATmega2560 with the reference rig's I2C sensors on its bus."""

    def __init__(self, chip, rtc: Pcf8523 | None = None):
        self.chip = chip
        self.encoder = As5600(offset_rad=1.0, agc_raw=120, noise_counts=0.5, rng=5)
        self.imus = [
            Lsm9ds1(
                0x6B,
                0x1E,
                seed=1,
                accel_bias_m_s2=[0.05, -0.03, 0.1],
                accel_noise_m_s2=0.02,
                gyro_bias_rad_s=0.002,
                gyro_noise_rad_s=0.001,
                mag_bias_gauss=[0.02, -0.01, 0.03],
                mag_noise_gauss=0.001,
            ),
            Lsm9ds1(
                0x6A,
                0x1C,
                seed=2,
                mounting=misalignment(0.02, -0.01, math.pi),
                accel_noise_m_s2=0.02,
                gyro_noise_rad_s=0.001,
                mag_noise_gauss=0.001,
            ),
        ]
        self.rtc = rtc or Pcf8523(start=dt.datetime(2024, 6, 1, 12, 0, 0), oscillator_stopped=False)
        self.encoder.attach(chip)
        for imu in self.imus:
            imu.attach(chip)
        self.rtc.attach(chip)
        self.wait_for(b"ready\n", 20 * MS)

    def wait_for(self, needle: bytes, limit_cycles: int) -> bytes:
        out, end = b"", self.chip.cycle + limit_cycles
        while needle not in out:
            assert self.chip.cycle < end, f"no {needle!r}; got {out!r}"
            self.chip.run_until(self.chip.cycle + MS // 4)
            out += self.chip.uart_read()
        return out

    def command(self, data: bytes) -> list[str]:
        """One fixture command and its reply line, split into words (the models hold still meanwhile)."""
        self.chip.uart_write(data)
        words = self.wait_for(b"\n", 200 * MS).decode().split()
        assert words[0] == chr(data[0]), words
        return words

    def update(self) -> None:
        t = self.chip.time_s
        phi, force, rate, field = motion(t)
        self.encoder.update(t, phi)
        for imu in self.imus:
            imu.update(t, force, rate, field)
        self.rtc.update(t)

    def step(self, seconds: float) -> None:
        """Run in 1 ms slices, the models updated at the end of each."""
        end = self.chip.cycle + round(seconds * F_CPU_HZ)
        while self.chip.cycle < end:
            self.chip.run_until(min(end, self.chip.cycle + MS))
            self.update()


def parse_sample(words: list[str]) -> dict:
    """'S' reply -> statuses, cycles (IMU 0, IMU 1, AS5600, total), each IMU's 9 counts, the raw angle."""

    def s16(w):
        v = int(w, 16)
        return v - (1 << 16) if v >= 1 << 15 else v

    c = next(k for k, w in enumerate(words) if w.startswith("c="))
    a, b = words.index("a="), words.index("b=")
    return {
        "status": [int(w) for w in words[1:4]],
        "cycles": [int(words[c][2:]), *(int(w) for w in words[c + 1 : c + 4])],
        "imu": [tuple(map(s16, words[a + 1 : a + 10])), tuple(map(s16, words[b + 1 : b + 10]))],
        "raw": int(words[-1].removeprefix("r=")),
    }


def model_counts(imu: Lsm9ds1) -> tuple:
    return imu.ag.accel_counts + imu.ag.gyro_counts + imu.mag.mag_counts


def test_driver_object_sizes_for_the_atmega2560(tmp_path):
    """Each driver compiles alone for the logger's AVR; print its code size (avr-size) and keep it in budget."""
    assert shutil.which("avr-size"), "avr-size is missing: apt-get install binutils-avr"
    rows = []
    for src in SOURCES:
        obj = tmp_path / f"{src.stem}.o"
        build = _run(["avr-g++", *AVR_FLAGS, "-c", f"-I{SENSORS}", str(src), "-o", str(obj)])
        assert build.returncode == 0, build.stderr
        text, data, bss = (int(v) for v in _run(["avr-size", str(obj)]).stdout.splitlines()[1].split()[:3])
        rows.append((src.name, text, data, bss))
        assert data + bss == 0, f"{src.name} keeps {data + bss} bytes in SRAM"
        assert text < 2048, f"{src.name} is {text} bytes of flash"
    print("\nsensors library, avr-g++ -Os for the atmega2560 (text / data / bss bytes):")
    for name, text, data, bss in rows:
        print(f"  {name:12s} {text:5d} {data:3d} {bss:3d}")


@pytest.mark.emu
def test_firmware_identifies_the_parts_and_configures_the_ranges(elf):
    from hil_sim.emu import Chip

    with Chip("atmega2560", F_CPU_HZ, elf) as chip:
        rig = SensorRig(chip)
        rig.update()
        words = rig.command(b"I")
        assert words[1:5] == ["0", "0", "0", "0"], words  # AS5600, both IMUs, RTC (OS clear)
        assert words[words.index("sc=122") + 1 :][:2] == ["17500", "140"]
        assert f"st={0x20}" in words and "agc=120" in words
        for imu in rig.imus:
            ag, mag = imu.ag.device, imu.mag.device
            # The firmware's writes, as the models' registers received them.
            assert ag.written(clear=False) == {0x22: 1, 0x20: 1, 0x10: 1}
            assert ag.read_regs(0x22, 1) == b"\x44" and ag.read_regs(0x20, 1) == b"\x90"
            assert ag.read_regs(0x10, 1) == b"\x88"
            assert mag.written(clear=False) == {r: 1 for r in range(0x20, 0x25)}
            assert mag.read_regs(0x20, 5) == bytes([0x7C, 0x00, 0x00, 0x0C, 0x40])
        assert rig.encoder.device.written() == {} and rig.rtc.device.written(clear=False) == {0x02: 1}  # PM = 000
        rig.update()
        for imu in rig.imus:
            assert (imu.ag.accel_range_g, imu.ag.gyro_range_dps, imu.ag.odr_hz) == (4, 500, 238.0)
            assert (imu.mag.range_gauss, imu.mag.odr_hz, imu.mag.mode) == (4, 80.0, "continuous")


@pytest.mark.emu
def test_firmware_reads_exactly_what_the_models_report_and_the_read_time(elf):
    from hil_sim.emu import Chip

    with Chip("atmega2560", F_CPU_HZ, elf) as chip:
        rig = SensorRig(chip)
        assert rig.command(b"I")[1:5] == ["0", "0", "0", "0"]
        cycles = []
        for _ in range(12):
            rig.step(0.021)  # 21 ms: new accel/gyro and magnetometer samples every time, with noise
            s = parse_sample(rig.command(b"S"))
            assert s["status"] == [0, 0, 0]
            assert s["imu"][0] == model_counts(rig.imus[0])
            assert s["imu"][1] == model_counts(rig.imus[1])
            assert s["raw"] == rig.encoder.raw_angle_counts
            cycles.append(s["cycles"])
        seen = np.array([model_counts(imu) for imu in rig.imus])
        assert np.all(seen[:, 2] > 7000) and np.all(np.abs(seen[1, 6:9]) > 0)  # gravity on z, a field on M
        imu_cycles, _, enc_cycles, total = np.array(cycles).T
        bus_cycles = FULL_READ_BYTES * 9 * SCL_CYCLES_400KHZ
        print(
            f"\none full read at 400 kHz (2 x LSM9DS1 accel+gyro+mag, AS5600 RAW ANGLE), cycles: "
            f"IMU {imu_cycles.min()}-{imu_cycles.max()}, AS5600 {enc_cycles.min()}-{enc_cycles.max()}, "
            f"total {total.min()}-{total.max()} ({total.max() / F_CPU_HZ * 1e3:.3f} ms; the bytes alone "
            f"{bus_cycles}); {100 * total.max() / SAMPLE_PERIOD_CYCLES:.0f} % of a 200 Hz period"
        )
        assert bus_cycles <= total.min() and total.max() < 1.3 * bus_cycles
        assert total.max() < SAMPLE_PERIOD_CYCLES / 2


@pytest.mark.emu
def test_read_time_follows_the_bus_clock(elf):
    from hil_sim.emu import Chip

    with Chip("atmega2560", F_CPU_HZ, elf) as chip:
        rig = SensorRig(chip)
        rig.command(b"I")
        rig.step(0.005)
        fast = parse_sample(rig.command(b"S"))["cycles"][3]
        assert rig.command(bytes([ord("B"), 72])) == ["B"]  # 100 kHz: 16 + 2 * 72 = 160 cycles per SCL period
        rig.step(0.005)
        s = parse_sample(rig.command(b"S"))
        assert s["imu"][0] == model_counts(rig.imus[0])
        slow = s["cycles"][3]
        print(f"\none full read: {fast} cycles at 400 kHz, {slow} at 100 kHz")
        # Only the bytes' time scales with the clock (4 x the SCL period); the software's share stays.
        assert abs((slow - fast) - 3 * FULL_READ_BYTES * 9 * SCL_CYCLES_400KHZ) < 200


@pytest.mark.emu
def test_rtc_is_set_and_read_back_across_the_leap_day(elf):
    from hil_sim.emu import Chip

    with Chip("atmega2560", F_CPU_HZ, elf) as chip:
        rig = SensorRig(chip, rtc=Pcf8523())  # power-on: 2000-01-01, OS set
        rig.update()
        assert rig.command(b"I")[4] == "5"  # SENSOR_ERR_TIME_INVALID
        assert rig.command(b"R")[1:9] == ["5", "2000", "1", "1", "0", "0", "0", "6"]
        rig.update()  # the model takes init's Control_3 write
        assert rig.command(b"T" + bytes([24, 2, 29, 23, 59, 59])) == ["T", "0"]
        t_set = chip.time_s
        assert rig.rtc.device.written(clear=False).keys() == {0x00, *range(0x03, 0x0A)}
        rig.update()  # the model takes the new time: OS cleared, first tick 0.5 s on
        assert not rig.rtc.os_flag and not rig.rtc.stopped
        assert rig.rtc.now(chip.time_s) == dt.datetime(2024, 2, 29, 23, 59, 59)
        rig.step(1.6)
        words = rig.command(b"R")
        assert chip.time_s - t_set > 1.5
        assert words[1:9] == ["0", "2024", "3", "1", "0", "0", "1", "5"], words  # Friday, one tick after midnight
        assert int(words[9].removeprefix("u=")) == 1709251201 == rig.rtc.unix_s(chip.time_s)
        assert rig.command(b"T" + bytes([24, 2, 30, 0, 0, 0])) == ["T", "7"]  # SENSOR_ERR_RANGE, nothing written
        assert rig.rtc.device.written(clear=False) == {}


@pytest.mark.emu
def test_absent_parts_and_a_missing_magnet_are_reported(elf):
    from hil_sim.emu import Chip

    with Chip("atmega2560", F_CPU_HZ, elf) as chip:
        rig = SensorRig(chip)
        rig.update()
        rig.imus[1].ag.device.set_present(False)
        words = rig.command(b"I")
        assert words[1:5] == ["0", "0", "1", "0"]  # the tail IMU: SENSOR_ERR_NACK
        assert words[-2:] == ["e=0", str(0x6A)]
        assert rig.imus[1].ag.device.counts.nacks >= 1
        rig.step(0.01)
        s = parse_sample(rig.command(b"S"))
        assert s["status"] == [0, 1, 0] and s["imu"][0] == model_counts(rig.imus[0])
        rig.imus[1].ag.device.set_present(True)
        rig.imus[0].mag.device.set_present(False)
        rig.step(0.01)
        assert parse_sample(rig.command(b"S"))["status"] == [1, 0, 0]  # head IMU's magnetometer gone mid-run
        rig.imus[0].mag.device.set_present(True)
        rig.encoder.magnet_detected = False
        rig.step(0.002)
        assert rig.command(b"I")[1:5] == ["4", "0", "0", "0"]  # SENSOR_ERR_NO_MAGNET; both IMUs back
        rig.encoder.device.set_present(False)
        rig.rtc.device.set_present(False)
        assert rig.command(b"I")[1:5] == ["1", "0", "0", "1"]
