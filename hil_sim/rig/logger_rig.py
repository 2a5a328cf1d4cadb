"""The emulated logger: the real Mega 2560 ELF in simavr, in lock step with its wheels, sensors, SD card and RUN line.

Each slice (default 1 ms of emulated time) applies the faults that are due, queues the three wheel
encoders' edges (port K: front left PK0/PK1, front right PK2/PK3, rear PK4/PK5) and the RUN line's
(PK6) at the exact cycles they occur, gives the I2C sensors (AS5600 0x36, LSM9DS1 head 0x6B/0x1E
and tail 0x6A/0x1C, PCF8523 0x68) their values for the slice, and runs the chip to the slice's end. The
SD card is the C model (hil_sim/emu/sd_card.c) on SPI with chip select PB4 (D10), over a FAT32
image made with mkfs.fat, so tests can read the card with mtools and fsck.fat. Every pin is
logger_hw.h's (read by hil_sim/board_pins.py). UART0 (1,000,000 baud) is a pseudo-terminal; with
serial faults set, a relay in the rig thread carries the bytes between the UART and a
pseudo-terminal of its own, flipping and dropping them with a seeded RNG.

Truth is kept in rig time (seconds since the rig was built): the counts the wheels really turned at
any instant (analytic, from the wheel scripts) and what every sensor's registers held in each slice.
A power cut freezes the chip and the card; on power-up the chip resets and rig time runs on, so
firmware time = rig time - time_off_s().
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import shutil
import struct
import subprocess
import tempfile
import tty
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from hil_sim.board_pins import LOGGER_PINS
from hil_sim.emu import Chip
from hil_sim.emu import sd_card_model as sd
from hil_sim.emu.ls7366r_model import Ls7366rModel
from hil_sim.errors import LandfishError, ParameterError
from hil_sim.params import load_params
from hil_sim.plant.body_imu import ImuInputs, SensorInputs  # defined beside BodyImus; re-exported here
from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet
from hil_sim.rig.background import BackgroundRig
from hil_sim.settings import SettingsTable, choice, flag, number, text, times, whole

F_CPU_HZ = 16_000_000
DEFAULT_SLICE_S = 1e-3
REPO_ROOT = Path(__file__).resolve().parents[2]
FIRMWARE_ENV = "mega_offline"
# The pins, from logger_hw.h (hil_sim/board_pins.py).
SD_CS = LOGGER_PINS["SD_CS"]  # PB4, D10 on the Adalogger shield
COUNTER_CS = tuple(LOGGER_PINS[f"CNT_{w}_CS"] for w in ("FL", "FR", "R"))  # PC0-PC2: the LS7366R counters, WHEEL_NAMES order
COUNTER_INDEX = LOGGER_PINS["CNT_INDEX"]  # PC3, D34: INDEX/ of all three counters
RUN_PIN = LOGGER_PINS["RUN"]  # PK6, A14: high while the drive's gait runs
G0_M_S2 = 9.80665
TWSR = 0xB9  # ATmega2560 TWI status register (data space)
MAX_SENSOR_WAITS = 5  # slices a sensor update waits for the I2C bus to be idle before it happens anyway
VOLUME_ID = "1A2B3C4D"
EARTH_FIELD_GAUSS = (0.20, 0.02, -0.43)  # about Europe's, in a level body frame (x forward, z up)


def find_logger_firmware() -> Path:
    """The Mega ELF: $LANDFISH_LOGGER_ELF, else the offline build in this checkout."""
    path = Path(os.environ.get("LANDFISH_LOGGER_ELF", REPO_ROOT / ".pio" / "build" / FIRMWARE_ENV / "firmware.elf"))
    if not path.is_file():
        raise LandfishError(f"logger firmware not found at {path}: build it with `make firmware`")
    return path


# ---- the card image


def make_card_image(path: str | Path, size_mb: int = 64, files: Mapping[str, bytes] | None = None, cluster_kib: int = 0) -> Path:
    """A sparse FAT32 card image made with mkfs.fat (no partition table), with files copied in by mtools.

    cluster_kib: the cluster size (0: mkfs.fat's choice, 512 bytes on 64 MiB). A real SDHC card of 4 GiB or more has
    32 KiB clusters; FAT32 needs at least 65,525 of them.
    """
    path = Path(path)
    for tool in ("mkfs.fat", "mcopy"):
        if shutil.which(tool) is None:
            raise LandfishError(f"{tool} is not installed: run tools/setup_debian.sh (dosfstools, mtools)")
    if path.exists():
        path.unlink()
    cluster = ["-s", str(int(cluster_kib) * 2)] if cluster_kib else []
    made = subprocess.run(
        ["mkfs.fat", "-F", "32", "-C", "-i", VOLUME_ID, "-n", "LANDFISH", *cluster, str(path), str(int(size_mb) * 1024)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if made.returncode != 0:
        raise LandfishError(f"mkfs.fat could not make a {size_mb} MiB FAT32 image: {made.stderr.strip()}")
    for name, data in (files or {}).items():
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".card-") as tmp:
            tmp.write(data)
            tmp.flush()
            mtools(["mcopy", "-o", tmp.name, f"::{name}"], path)
    return path


def mtools(args: list[str], image: str | Path, binary: bool = False):
    """Run an mtools command on an image (`mcopy -i image ...`); its stdout. LandfishError when it fails."""
    command = [args[0], "-i", str(image), *args[1:]]
    result = subprocess.run(command, capture_output=True, timeout=120, env={**os.environ, "MTOOLS_SKIP_CHECK": "1"})
    if result.returncode != 0:
        raise LandfishError(f"{' '.join(command)} failed: {result.stderr.decode(errors='replace').strip()}")
    return result.stdout if binary else result.stdout.decode(errors="replace")


@dataclasses.dataclass(frozen=True)
class CardLayout:
    """Where a superfloppy FAT32 volume keeps things, in 512-byte blocks."""

    fat_block: int
    fat_blocks: int
    fat_count: int
    data_block: int
    cluster_blocks: int
    root_cluster: int

    def cluster_block(self, cluster: int) -> int:
        return self.data_block + (cluster - 2) * self.cluster_blocks


def card_layout(image: str | Path) -> CardLayout:
    """The FAT32 layout from an image's boot sector."""
    with open(image, "rb") as f:
        boot = f.read(512)
    cluster_blocks, reserved, fats = boot[13], struct.unpack_from("<H", boot, 14)[0], boot[16]
    fat_blocks, root = struct.unpack_from("<I", boot, 36)[0], struct.unpack_from("<I", boot, 44)[0]
    return CardLayout(reserved, fat_blocks, fats, reserved + fats * fat_blocks, cluster_blocks, root)


# ---- options for --rig-set

INF = math.inf
IMU_ABSENT = ("", "head", "tail", "both")
SERIAL_DIRECTIONS = ("to_host", "to_logger", "both")
WHEEL_COUNTERS = ("ls7366r", "none")


@dataclasses.dataclass(frozen=True)
class LoggerRigOptions:
    """Everything `--rig-set NAME=VALUE` can change on the emulated logger (times in rig seconds; inf = never).

    card_full: the card refuses writes at and beyond this block (its real capacity ends there); -1 = never.
    imu_absent: "head", "tail" or "both": that LSM9DS1 does not answer. serial_*: byte faults on the link,
    per byte, in the directions serial_faults names ("to_host", "to_logger" or "both"). card_image: keep the
    card in this file (made if missing, reused if present), so the card outlives one command. wheel_counters:
    "ls7366r" puts the three wheel encoders on LS7366R counters (SPI, docs/wiring.md), "none" on port K, where
    the firmware decodes them in its pin-change interrupt. card_stall_ms: a data block write's busy lasts this long
    (the SD spec allows 250 ms on SDHC; SdFat users report 500 ms) for the blocks a pattern picks: every
    card_stall_every-th block the card takes, each block with probability card_stall_chance (seeded by
    card_stall_seed: the same blocks each run), and the first block after each of the rig times card_stall_at_s
    (one time, or several as "1.5,3,4.2"). Checked on construction (LOGGER_RIG_SETTINGS).
    """

    card_mb: int = whole(64, "MiB", ge=1, doc="size of a new card image")
    card_cluster_kib: int = whole(0, "KiB", ge=0, doc="cluster size of a new card image (0: mkfs.fat's choice)")
    card_image: str = text("", doc="keep the card in this file (made if missing), so it outlives one command")
    card_busy_us: float = number(250.0, "us", ge=0, doc="how long the card is busy after each block written")
    card_removed_at_s: float = number(INF, "s", ge=0, never=INF, doc="the card is pulled out")
    card_reinserted_at_s: float = number(INF, "s", ge=0, never=INF, doc="the card is put back")
    card_full: int = whole(-1, "blocks", ge=0, never=-1, doc="the card refuses writes at and beyond this block")
    write_error_at_s: float = number(INF, "s", ge=0, never=INF, doc="the card starts failing writes")
    power_cut_at_s: float = number(INF, "s", ge=0, never=INF, doc="the logger loses power")
    power_restore_at_s: float = number(INF, "s", ge=0, never=INF, doc="power comes back (the chip resets)")
    imu_absent: str = choice("", IMU_ABSENT, doc="that LSM9DS1 does not answer")
    joint_absent: bool = flag(False, doc="the AS5600 joint encoder does not answer")
    rtc_absent: bool = flag(False, doc="the PCF8523 RTC does not answer")
    rtc_unix_s: float = number(0.0, "s", ge=0, doc="the RTC's time at power-up (0: stopped, never set)")
    serial_corrupt_rate: float = number(0.0, "per byte", ge=0, lt=1, doc="probability a byte has one bit flipped")
    serial_drop_rate: float = number(0.0, "per byte", ge=0, lt=1, doc="probability a byte is lost")
    serial_seed: int = whole(1, "", ge=0, doc="seed of the serial faults")
    serial_faults: str = choice("both", SERIAL_DIRECTIONS, doc="which directions the serial faults hit")
    run_at_s: float = number(INF, "s", ge=0, never=INF, doc="the RUN line goes high")
    run_off_s: float = number(INF, "s", ge=0, never=INF, doc="the RUN line goes low")
    wheel_fl_rad_s: float = number(0.0, "rad/s", doc="front-left wheel speed")
    wheel_fr_rad_s: float = number(0.0, "rad/s", doc="front-right wheel speed")
    wheel_r_rad_s: float = number(0.0, "rad/s", doc="rear wheel speed")
    joint_amp_deg: float = number(25.0, "deg", doc="amplitude of the tail's wag the sensors see")
    joint_freq_hz: float = number(1.5, "Hz", ge=0, doc="frequency of that wag")
    joint_offset_deg: float = number(0.0, "deg", doc="offset of that wag")
    slice_ms: float = number(1.0, "ms", gt=0, doc="emulated time the chip runs between the rig's updates")
    wheel_counters: str = choice("ls7366r", WHEEL_COUNTERS, doc="ls7366r: the wheels on LS7366R counters; none: on port K")
    card_stall_ms: float = number(0.0, "ms", ge=0, doc="how long a stalled block write keeps the card busy")
    card_stall_every: int = whole(0, "blocks", ge=0, doc="stall every Nth block written (0: none)")
    card_stall_chance: float = number(0.0, "per block", ge=0, le=1, doc="probability a block write stalls")
    card_stall_seed: int = whole(1, "", ge=0, doc="seed of card_stall_chance")
    card_stall_at_s: tuple[float, ...] = times((), "s", doc="stall the first block written after each of these times")

    def __post_init__(self):
        LOGGER_RIG_SETTINGS.check_fields(self)
        patterned = self.card_stall_every or self.card_stall_chance or self.card_stall_at_s
        if patterned and not self.card_stall_ms:
            raise ParameterError(
                "card_stall_every, card_stall_chance and card_stall_at_s need card_stall_ms > 0 (how long a stall lasts)"
            )
        if self.card_stall_ms and not patterned:
            raise ParameterError(
                "card_stall_ms needs a pattern: card_stall_every (every Nth block), "
                "card_stall_chance (a share of the blocks) or card_stall_at_s (rig times)"
            )

    def with_overrides(self, values: Mapping[str, object]) -> LoggerRigOptions:
        """A copy with some values changed; unknown names and bad values raise ParameterError."""
        return LOGGER_RIG_SETTINGS.replace(self, values)

    @property
    def serial_faulty(self) -> bool:
        return self.serial_corrupt_rate > 0 or self.serial_drop_rate > 0


LOGGER_RIG_SETTINGS = SettingsTable.of("logger rig setting", LoggerRigOptions)


# ---- sensors


def wagging_inputs(amp_deg: float = 25.0, freq_hz: float = 1.5, offset_deg: float = 0.0) -> Callable[[float], SensorInputs]:
    """A tail wagging phi = amp sin(2 pi f t) on a head that sways with it; gravity along +z, the Earth's field."""
    amp, w, offset = math.radians(amp_deg), 2 * math.pi * freq_hz, math.radians(offset_deg)

    def inputs(t_s: float) -> SensorInputs:
        s, c = math.sin(w * t_s), math.cos(w * t_s)
        phi, phid = offset + amp * s, amp * w * c
        yaw_rate = -0.3 * phid  # the head counter-sways
        head = ImuInputs((0.8 * c, -1.5 * s, G0_M_S2 + 0.2 * s), (0.02 * s, -0.03 * c, yaw_rate), EARTH_FIELD_GAUSS)
        cp, sp = math.cos(phi), math.sin(phi)
        bx, by, bz = EARTH_FIELD_GAUSS
        tail_field = (cp * bx + sp * by, -sp * bx + cp * by, bz)
        tail = ImuInputs((-2.0 * c, 3.0 * s, G0_M_S2 - 0.3 * s), (-0.01 * c, 0.04 * s, yaw_rate + phid), tail_field)
        return SensorInputs(phi, head, tail)

    return inputs


class RigSensors:
    """The logger's I2C parts on the chip's bus, updated once a slice, with a history of what each reported.

    History rows (one per slice, at the slice's start time, the values the registers held during it):
    joint_raw; head/tail accel, gyro, mag counts (3 each); rtc_unix_s. keep_history False keeps only the last row
    (a long soak: an hour of 1 ms slices would hold 3.6 million).
    """

    COLUMNS = (
        "t_s",
        "joint_raw",
        *(f"{body}_{kind}_{axis}" for body in ("head", "tail") for kind in ("accel", "gyro", "mag") for axis in "xyz"),
        "rtc_unix_s",
    )

    def __init__(self, parts: dict, absent: set[str]):
        self.parts = parts
        self.absent = absent
        self.rows: list[tuple] = []
        self.keep_history = True

    def update(self, t_s: float, inputs: SensorInputs) -> None:
        """Give every part its inputs for the slice starting at t_s and record what their registers now hold."""
        parts = self.parts
        joint = parts["joint"].update(t_s, inputs.phi_rad)
        head, tail, rtc = parts["head"], parts["tail"], parts["rtc"]
        h, tl = inputs.head, inputs.tail
        head.update(t_s, h.specific_force_m_s2, h.angular_rate_rad_s, h.field_gauss)
        tail.update(t_s, tl.specific_force_m_s2, tl.angular_rate_rad_s, tl.field_gauss)
        rtc.update(t_s)
        if not self.keep_history:
            self.rows.clear()
        self.rows.append(
            (
                t_s,
                joint,
                *head.ag.accel_counts,
                *head.ag.gyro_counts,
                *head.mag.mag_counts,
                *tail.ag.accel_counts,
                *tail.ag.gyro_counts,
                *tail.mag.mag_counts,
                rtc.unix_s(t_s),
            )
        )

    def power_on(self) -> None:
        """After a power cut: both IMUs lose their configuration (the RTC keeps time on its battery)."""
        from hil_sim.plant.sensors.lsm9ds1 import AG_POWER_ON, M_POWER_ON

        for body in ("head", "tail"):
            imu = self.parts[body]
            imu.ag.reset_registers(AG_POWER_ON)
            imu.mag.reset_registers(M_POWER_ON)

    def history(self) -> dict[str, np.ndarray]:
        """The rows as arrays by column name (see COLUMNS)."""
        arr = np.array(self.rows, dtype=np.float64).reshape(-1, len(self.COLUMNS))
        return {name: (arr[:, i] if name == "t_s" else arr[:, i].astype(np.int64)) for i, name in enumerate(self.COLUMNS)}


def attach_sensors(chip: Chip, options: LoggerRigOptions, imu_errors: Mapping[str, dict] | None = None) -> RigSensors:
    """Put the joint encoder, both IMUs and the RTC on the chip's I2C bus (the one place that knows their API).

    imu_errors: per unit ("head", "tail"), keyword arguments for Lsm9ds1 (bias, noise, mounting, seed).
    """
    import datetime as dt

    from hil_sim.plant.sensors import (
        AG_ADDR_HIGH,
        AG_ADDR_LOW,
        AS5600_ADDR,
        M_ADDR_HIGH,
        M_ADDR_LOW,
        PCF8523_ADDR,
        As5600,
        Lsm9ds1,
        Pcf8523,
    )

    if options.rtc_unix_s:
        rtc = Pcf8523(
            PCF8523_ADDR, start=dt.datetime(1970, 1, 1) + dt.timedelta(seconds=int(options.rtc_unix_s)), oscillator_stopped=False
        )
    else:
        rtc = Pcf8523(PCF8523_ADDR)
    errors = {"head": {"seed": 1}, "tail": {"seed": 2}, **(imu_errors or {})}
    parts = {
        "joint": As5600(AS5600_ADDR),
        "head": Lsm9ds1(AG_ADDR_HIGH, M_ADDR_HIGH, **errors["head"]),
        "tail": Lsm9ds1(AG_ADDR_LOW, M_ADDR_LOW, **errors["tail"]),
        "rtc": rtc,
    }
    absent = {"head", "tail"} if options.imu_absent == "both" else {options.imu_absent} - {""}
    if options.joint_absent:
        absent.add("joint")
    if options.rtc_absent:
        absent.add("rtc")
    for name, part in parts.items():
        devices = part.attach(chip)
        for device in devices if isinstance(devices, tuple) else (devices,):
            device.set_present(name not in absent)
    return RigSensors(parts, absent)


# ---- the serial relay


class ByteFaults:
    """Byte faults on a serial link: each byte is dropped with probability drop_rate, else has one random bit flipped
    with probability corrupt_rate, in the directions asked for ("to_host", "to_logger" or "both"). The RNG is
    seeded, so a run repeats exactly for the same bytes."""

    def __init__(self, corrupt_rate: float, drop_rate: float, seed: int, directions: str = "both"):
        self.corrupt_rate = corrupt_rate
        self.drop_rate = drop_rate
        self.rng = np.random.default_rng(seed)
        self.to_host_faults = directions in ("both", "to_host")
        self.to_logger_faults = directions in ("both", "to_logger")
        self.counts = collections.Counter()

    def to_host(self, data: bytes) -> bytes:
        return self._mangle(data, "to_host") if self.to_host_faults and data else data

    def to_logger(self, data: bytes) -> bytes:
        return self._mangle(data, "to_logger") if self.to_logger_faults and data else data

    def _mangle(self, data: bytes, direction: str) -> bytes:
        n = len(data)
        self.counts[f"{direction}_bytes"] += n
        arr = np.frombuffer(data, dtype=np.uint8).copy()
        flip = self.rng.random(n) < self.corrupt_rate
        arr[flip] ^= (1 << self.rng.integers(0, 8, int(flip.sum()))).astype(np.uint8)
        keep = self.rng.random(n) >= self.drop_rate
        self.counts[f"{direction}_flipped"] += int(flip.sum())
        self.counts[f"{direction}_dropped"] += int(n - keep.sum())
        return arr[keep].tobytes()


class SerialRelay:
    """A pseudo-terminal of the rig's own between the host and the chip's UART, through ByteFaults."""

    MAX_PENDING = 1 << 20  # bytes kept for a host that is not reading (a USB bridge's buffer), the rest dropped

    def __init__(self, faults: ByteFaults):
        self.faults = faults
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self._pending = bytearray()

    def pump(self, chip: Chip) -> None:
        """Move bytes both ways once."""
        out = chip.uart_read()
        if out:
            self._pending += self.faults.to_host(out)
            del self._pending[: max(0, len(self._pending) - self.MAX_PENDING)]
        while self._pending:
            try:
                n = os.write(self.master, self._pending)
            except (BlockingIOError, OSError):
                break
            del self._pending[:n]
        try:
            data = os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            data = b""
        if data:
            chip.uart_write(self.faults.to_logger(data))

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


# ---- the rig


def _wheels_of(options: LoggerRigOptions, counts_per_rev: int) -> WheelSet:
    speeds = (options.wheel_fl_rad_s, options.wheel_fr_rad_s, options.wheel_r_rad_s)
    return WheelSet([WheelEncoder(SpeedProfile.constant(w), counts_per_rev) for w in speeds])


class LoggerRig(BackgroundRig):
    """One emulated Mega 2560 logger with its wheels, sensors, card and RUN line. step_to() or start()/stop().

    Parameters
    ----------
    options : LoggerRigOptions or None
        Faults, card and the default (constant-speed) wheels and wagging sensors.
    wheels : WheelSet or None
        The three wheel encoders' scripts (default: options' constant speeds).
    sensor_inputs : callable t_s -> SensorInputs, or None
        What the joint encoder and the IMUs measure (default: wagging_inputs with options' joint figures).
    image : path or None
        An existing card image to use instead of a fresh one (options.card_image does the same by name).
    elf, eeprom : the firmware (default find_logger_firmware()) and an EEPROM image to start with.
    imu_errors : per-unit LSM9DS1 imperfections (see attach_sensors), or None for the default seeded units.
    """

    thread_name = "logger-rig"

    def __init__(
        self,
        options: LoggerRigOptions | None = None,
        wheels: WheelSet | None = None,
        sensor_inputs: Callable[[float], SensorInputs] | None = None,
        image: str | Path | None = None,
        elf: Path | None = None,
        eeprom: bytes | None = None,
        imu_errors: Mapping[str, dict] | None = None,
    ):
        self.options = options or LoggerRigOptions()
        o = self.options
        self.counts_per_rev = int(load_params().wheel_counts_per_rev)
        self.wheels = wheels or _wheels_of(o, self.counts_per_rev)
        self.sensor_inputs = sensor_inputs or wagging_inputs(o.joint_amp_deg, o.joint_freq_hz, o.joint_offset_deg)
        self.slice_cycles = max(1, round(o.slice_ms * 1e-3 * F_CPU_HZ))
        self._tmpdir = None
        if image is None and o.card_image:
            image = Path(o.card_image)
            if not image.exists():
                make_card_image(image, o.card_mb, cluster_kib=o.card_cluster_kib)
        if image is None:
            self._tmpdir = tempfile.TemporaryDirectory(prefix="landfish-card-")
            image = make_card_image(Path(self._tmpdir.name) / "card.img", o.card_mb, cluster_kib=o.card_cluster_kib)
        self.image_path = Path(image)
        self.chip = Chip("atmega2560", F_CPU_HZ, elf or find_logger_firmware())
        try:
            if eeprom is not None:
                self.chip.eeprom_write(eeprom)
            self.card = sd.SdCardModel(self.image_path)
            self.card.set_busy_cycles(round(o.card_busy_us * 1e-6 * F_CPU_HZ))
            if o.card_full >= 0:
                self.card.set_limit_block(o.card_full)
                self.card.set_fault(sd.FAULT_FULL)
            self.stall_cycles = round(o.card_stall_ms * 1e-3 * F_CPU_HZ)
            self.card.set_stall(self.stall_cycles, o.card_stall_every, o.card_stall_chance, o.card_stall_seed)
            self.sd_slave = self.card.attach_to(self.chip, *SD_CS)  # the chip calls the C model directly
            self.counters: list[Ls7366rModel] = []
            self._attach_counters()
            self.sensors = attach_sensors(self.chip, o, imu_errors)
        except BaseException:
            self.chip.close()
            raise
        self.relay: SerialRelay | None = None
        self.faults = (
            ByteFaults(o.serial_corrupt_rate, o.serial_drop_rate, o.serial_seed, o.serial_faults) if o.serial_faulty else None
        )
        self._sensor_waits = 0
        self._cycle = 0  # rig time in cycles
        self._off_cycles = 0  # rig cycles during which the chip was off (rig time - chip time)
        self.powered = True
        self.run_level = 0
        self._run_changes = collections.deque(
            sorted((round(t * F_CPU_HZ), level) for t, level in ((o.run_at_s, 1), (o.run_off_s, 0)) if math.isfinite(t))
        )
        self._events = sorted(
            (t, name)
            for name, t in (
                ("card_removed", o.card_removed_at_s),
                ("card_reinserted", o.card_reinserted_at_s),
                ("write_error", o.write_error_at_s),
                ("power_cut", o.power_cut_at_s),
                ("power_restore", o.power_restore_at_s),
            )
            if math.isfinite(t)
        )
        self._events = sorted([*self._events, *((t, "card_stall") for t in o.card_stall_at_s)])
        self.events_done: list[tuple[float, str]] = []  # (rig time, what) of every fault applied
        self.stalls_done: list[float] = []  # rig time each card stall began (the card's data response)
        self._set_input_pins(0.0)
        super().__init__()

    def _attach_counters(self) -> None:
        """Fresh LS7366R counters (power-up state) on the chip's SPI bus, when the options fit them."""
        for counter in self.counters:
            counter.close()
        self.counters = []
        if self.options.wheel_counters == "ls7366r":
            for cs in COUNTER_CS:
                counter = Ls7366rModel()
                counter.attach_to(self.chip, cs, COUNTER_INDEX)
                self.counters.append(counter)

    # ---- lock step
    def _set_input_pins(self, t_s: float) -> None:
        levels = self.wheels.levels_at(t_s)
        if self.counters:
            for counter, (a, b) in zip(self.counters, zip(levels[0::2], levels[1::2])):
                counter.set_inputs(a[2], b[2])
        else:
            for port, pin, level in levels:
                self.chip.set_pin(port, pin, level)
        self.chip.set_pin(*RUN_PIN, self.run_level)

    def _queue_wheel_edges(self, cycles, pins, levels) -> tuple:
        """Give the wheel edges to the counters when fitted (returning none for the chip's pins), else return them."""
        if not self.counters or cycles.size == 0:
            return cycles, pins, levels
        for counter, (_, pin_a, pin_b) in zip(self.counters, self.wheels.pins):
            mine = (pins == pin_a) | (pins == pin_b)
            if mine.any():
                counter.push_edges(cycles[mine] - self._off_cycles, (pins[mine] == pin_b).astype(np.uint8), levels[mine])
        empty = cycles[:0]
        return empty, pins[:0], levels[:0]

    def _apply_events(self, t_s: float) -> None:
        while self._events and self._events[0][0] <= t_s:
            _, what = self._events.pop(0)
            self.apply(what)

    def apply(self, what: str) -> None:
        """Apply a fault now: card_removed, card_reinserted, write_error, write_ok, power_cut, power_restore or
        card_stall (the next data block the card takes stalls for card_stall_ms)."""
        with self._lock:
            if what == "card_stall":
                self.card.stall_next(self.stall_cycles)
            elif what == "card_removed":
                self.card.set_fault(sd.FAULT_REMOVED)
            elif what == "card_reinserted":
                self.card.set_fault(sd.FAULT_NONE)
            elif what == "write_error":
                self.card.set_fault(sd.FAULT_WRITE_ERROR)
            elif what == "write_ok":
                self.card.set_fault(sd.FAULT_NONE)
            elif what == "power_cut":
                if self.powered:
                    self.card.power_off()
                    self.powered = False
            elif what == "power_restore":
                if not self.powered:
                    self.powered = True
                    self._off_cycles = self._cycle - self.chip.cycle
                    self.card.power_on()
                    self._attach_counters()  # they lost power too: every register back to 0
                    self.chip.reset()
                    self.sensors.power_on()
                    self._set_input_pins(self.time_s)
            else:
                raise ParameterError(f"unknown rig fault {what!r}")
            self.events_done.append((self.time_s, what))

    def _twi_idle(self) -> bool:
        """No I2C transaction in progress: TWSR reads "no relevant state" (0xF8) between a STOP and a START."""
        return self.chip.read_reg(TWSR) & 0xF8 == 0xF8

    def step(self) -> None:
        """Advance one slice: faults due, edges queued at their cycles, sensors updated, then the chip runs."""
        with self._lock:
            c0, c1 = self._cycle, self._cycle + self.slice_cycles
            t0 = c0 / F_CPU_HZ
            self._apply_events(t0)
            cycles, _, pins, levels = self.wheels.edges(c0, c1, F_CPU_HZ)
            if self.powered:
                cycles, pins, levels = self._queue_wheel_edges(cycles, pins, levels)
            if self._run_changes and self._run_changes[0][0] <= c1:
                extra = []
                while self._run_changes and self._run_changes[0][0] <= c1:
                    cycle, level = self._run_changes.popleft()
                    extra.append((max(cycle, c0 + 1), level))
                    self.run_level = level
                cycles = np.concatenate([cycles, [c for c, _ in extra]])
                pins = np.concatenate([pins, [RUN_PIN[1]] * len(extra)])
                levels = np.concatenate([levels, [lv for _, lv in extra]])
                order = np.argsort(cycles, kind="stable")
                cycles, pins, levels = cycles[order], pins[order], levels[order]
            if self.powered:
                self.chip.schedule_edges(cycles - self._off_cycles, RUN_PIN.port, pins, levels)  # the wheels' port too
                # A part's registers change only between I2C transactions, as the chips' own read latches do it
                # (LSM9DS1 BDU, the AS5600's angle pairs, the PCF8523's frozen time): never in the middle of a read.
                if self._twi_idle() or self._sensor_waits >= MAX_SENSOR_WAITS:
                    self.sensors.update(t0, self.sensor_inputs(t0))
                    self._sensor_waits = 0
                else:
                    self._sensor_waits += 1
                self.chip.run_until(c1 - self._off_cycles)
                if self.stall_cycles and self.card.stalls != len(self.stalls_done):
                    self.stalls_done.append((self.card.last_stall_cycle + self._off_cycles) / F_CPU_HZ)
                if self.relay is not None:
                    self.relay.pump(self.chip)
            elif self.relay is not None:  # the chip is off: what the host sends meanwhile is lost at power-up (reset)
                self.relay.pump(self.chip)
            else:
                self.chip.pump()
            self._cycle = c1

    def step_to(self, time_s: float) -> None:
        """Advance whole slices until rig time reaches time_s."""
        target = round(time_s * F_CPU_HZ)
        while self._cycle + self.slice_cycles <= target:
            self.step()

    @property
    def time_s(self) -> float:
        """Rig time: emulated seconds since the rig was built (power cuts included)."""
        return self._cycle / F_CPU_HZ

    def time_off_s(self) -> float:
        """Rig time the chip spent without power: firmware time (since its last reset) = rig time - this."""
        return self._off_cycles / F_CPU_HZ

    def set_run(self, level: int, at_s: float | None = None) -> None:
        """Drive the RUN line high (1) or low (0) at rig time at_s (default: the next slice)."""
        with self._lock:
            cycle = self._cycle + 1 if at_s is None else max(self._cycle + 1, round(at_s * F_CPU_HZ))
            changes = sorted([*self._run_changes, (cycle, 1 if level else 0)])
            self._run_changes = collections.deque(changes)

    def schedule(self, what: str, at_s: float) -> None:
        """Apply a fault (see apply) at rig time at_s."""
        with self._lock:
            self._events = sorted([*self._events, (float(at_s), what)])

    # ---- background running, for a host that talks to the pseudo-terminal
    def open_port(self) -> str:
        """The logger's UART as a pseudo-terminal (through the fault relay when serial faults are set)."""
        o = self.options
        if o.serial_faulty:
            if self.relay is None:
                self.relay = SerialRelay(self.faults)
            return self.relay.path
        return self.chip.open_pty()

    # ---- the link, for a host in this process (host.transport.RigLine)
    def uart_read(self, uart: int = 0) -> bytes:
        """What the firmware sent on its USB UART since the last read, through the serial faults when set."""
        data = self.chip.uart_read(uart)
        return self.faults.to_host(data) if self.faults is not None else data

    def uart_write(self, data: bytes, uart: int = 0) -> None:
        """Bytes for the firmware's USB UART, through the serial faults when set (lost while the chip is off)."""
        if self.faults is not None:
            data = self.faults.to_logger(data)
        if self.powered and data:
            self.chip.uart_write(data, uart)

    # ---- truth
    def wheel_counts_at(self, t_s) -> np.ndarray:
        """The counts the wheels really turned at rig time(s) t_s: shape (3,) or (n, 3), in WHEEL_NAMES order."""
        return np.stack(self.wheels.counts_at(t_s), axis=-1)

    def sensor_history(self) -> dict[str, np.ndarray]:
        """What each sensor reported, slice by slice (RigSensors.COLUMNS; t_s in rig time)."""
        with self._lock:
            return self.sensors.history()

    def truth(self) -> dict:
        """The rig's ground truth now: wheel counts, joint angle, the RUN line, power and card faults."""
        with self._lock:
            t = self.time_s
            rows = self.sensors.rows[-1:] if self.sensors.rows else []
            truth = {
                "t_s": t,
                "firmware_t_s": t - self.time_off_s(),
                "powered": self.powered,
                "run": self.run_level,
                "wheel_counts": [int(c) for c in self.wheel_counts_at(t)],
                "events": [{"t_s": at, "what": what} for at, what in self.events_done],
                "card_stalls_s": list(self.stalls_done),
            }
            if rows:
                truth.update(zip(RigSensors.COLUMNS[1:], (int(v) for v in rows[0][1:])))
            truth["phi_rad"] = self.sensor_inputs(t).phi_rad
            if self.faults is not None:
                truth["serial"] = dict(self.faults.counts)
            return truth

    def flush_card(self) -> None:
        """Write what the card has finished programming to the image (for reading it while the rig lives)."""
        with self._lock:
            self.card.flush()

    def read_card_file(self, name: str) -> bytes:
        """A file's bytes as the card holds them now (its FAT32 read by mtools from the flushed image)."""
        self.flush_card()
        return mtools(["mtype", f"::{name}"], self.image_path, binary=True)

    def close(self) -> None:
        """Stop, free the chip, commit the card to its image (which stays, unless it was a temporary one)."""
        self.stop()
        with self._lock:
            if self.chip is not None:
                for counter in self.counters:
                    counter.close()
                self.chip.close()
                self.chip = None
                self.card.close()
            if self.relay is not None:
                self.relay.close()
                self.relay = None

    def remove_image(self) -> None:
        """Delete a temporary card image (close() keeps it for reading; this ends it)."""
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None
