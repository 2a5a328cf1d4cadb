"""The Adalogger shield's PCF8523 real-time clock: a calendar that runs from emulated time, in BCD registers.

Facts from the NXP PCF8523 data sheet (product data sheet, Rev. 7): I2C address 0x68, register pointer
auto-increments ("always"). Control_1 (0x00): STOP bit 5 (time circuits frozen, prescaler reset), 12_24 bit 3
(1: 12-hour mode); Control_3 (0x02): PM bits 7:5 (111 at power-on), BLF bit 2 (battery low, read-only). Time
registers 0x03..0x09 in BCD: Seconds (bit 7 OS: the oscillator stopped or power was lost since OS was last
cleared; set at power-on; cleared by writing it 0), Minutes, Hours (24-hour: bits 5:0; 12-hour: AMPM bit 5 and
1..12 in bits 4:0), Days, Weekdays (0..6, counted with the days), Months, Years (00..99; years divisible by 4,
00 included, are leap years). Power-on time: 2000-01-01 00:00:00, weekday 6, OS set. After STOP is released,
the first second ticks about 0.5 s later (the manual of the PCF8523-compatible RV-8523 module: 0.499878 to
0.500000 s).

Model: the clock counts whole seconds from emulated time, optionally fast or slow by drift_ppm. The firmware's
writes are taken at the next update(): a time written while the clock ran keeps the prescaler's phase; a time
written while it was stopped, or with Control_1 written in the same slice (STOP, write, release, as the landfish
driver does), restarts it so the first tick falls 0.5 s after that update. So the clock's phase is known to one
update slice (1 ms in the rig). Calendar arithmetic is Python's (proleptic Gregorian, UTC), which agrees with the
chip's leap-year rule for 2000..2099.
"""

from __future__ import annotations

import datetime as dt
import math

from hil_sim.errors import InputError
from hil_sim.plant.sensors._device import RegisterDevice

PCF8523_ADDR = 0x68
REG_CONTROL_1 = 0x00
REG_CONTROL_3 = 0x02
REG_SECONDS = 0x03
REG_HOURS = 0x05
REG_WEEKDAYS = 0x07
REG_YEARS = 0x09
CONTROL_1_STOP = 0x20
CONTROL_1_12_24 = 0x08
CONTROL_3_BLF = 0x04
SECONDS_OS = 0x80
STOP_RELEASE_FIRST_TICK_S = 0.5
UNIX_MIN_S = 946684800  # 2000-01-01 00:00:00
UNIX_MAX_S = 4102444799  # 2099-12-31 23:59:59
POWER_ON = {REG_CONTROL_3: 0xE0, REG_SECONDS: SECONDS_OS, 0x06: 0x01, REG_WEEKDAYS: 0x06, 0x08: 0x01}
_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
_TICK_EPS = 1e-9  # absorbs float rounding of t_s at exact second boundaries


def to_bcd(value: int) -> int:
    return (value // 10) << 4 | value % 10


def from_bcd(b: int) -> int:
    """A BCD byte's value; InputError when a digit is above 9."""
    if b & 0x0F > 9 or b >> 4 > 9:
        raise InputError(f"0x{b:02x} is not BCD")
    return (b >> 4) * 10 + (b & 0x0F)


def unix_s_of(t: dt.datetime) -> int:
    """Unix seconds of a datetime (naive ones are taken as UTC)."""
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return int((t - _EPOCH).total_seconds())


def datetime_of(unix_s: int) -> dt.datetime:
    """The UTC datetime (naive) of Unix seconds."""
    return dt.datetime(1970, 1, 1) + dt.timedelta(seconds=int(unix_s))


def _weekday(unix_s: int) -> int:
    """0 = Sunday .. 6 = Saturday."""
    return (datetime_of(unix_s).weekday() + 1) % 7


class Pcf8523(RegisterDevice):
    """PCF8523 register model.

    Parameters
    ----------
    start : datetime or None
        The clock's time at emulated time t0_s (naive: UTC); None gives the power-on 2000-01-01 00:00:00.
    oscillator_stopped : bool
        The OS flag at start: True as after a power-on without battery, False for a clock kept by its battery.
    battery_low : bool
        Control_3 BLF.
    drift_ppm : float
        The crystal's rate error: positive runs fast.
    t0_s : float
        Emulated time of start.
    """

    def __init__(
        self,
        addr: int = PCF8523_ADDR,
        start: dt.datetime | None = None,
        oscillator_stopped: bool = True,
        battery_low: bool = False,
        drift_ppm: float = 0.0,
        t0_s: float = 0.0,
    ):
        super().__init__(addr, "always", POWER_ON)
        count = UNIX_MIN_S if start is None else unix_s_of(start)
        if not UNIX_MIN_S <= count <= UNIX_MAX_S:
            raise InputError(f"the PCF8523 counts 2000..2099, not {start}")
        if not abs(drift_ppm) < 1e5:
            raise InputError(f"drift_ppm {drift_ppm} is not a crystal's")
        self.os_flag = bool(oscillator_stopped)
        self.battery_low = bool(battery_low)
        self.rate = 1.0 + drift_ppm * 1e-6
        self._count_s = count  # the time shown from the tick at _tick_t_s on
        self._tick_t_s = float(t0_s)
        self._stopped = False
        self._weekday_offset = 0  # the Weekdays register less the true weekday (the firmware may number them)
        self._shown = None  # (count, os_flag, battery_low) the registers show since the last update
        self._shown_time = None
        self._write_time(count)

    @property
    def stopped(self) -> bool:
        """Control_1 STOP as the firmware left it at the last update."""
        return self._stopped

    def unix_s(self, t_s: float) -> int:
        """The clock's time at emulated time t_s (not before the last update), Unix seconds."""
        if self._stopped:
            return self._count_s
        return self._count_s + math.floor((t_s - self._tick_t_s) * self.rate + _TICK_EPS)

    def now(self, t_s: float) -> dt.datetime:
        """The clock's time at t_s as a naive UTC datetime."""
        return datetime_of(self.unix_s(t_s))

    def interrupt_oscillator(self) -> None:
        """Set the OS flag, as a glitch or a stop of the crystal does (the time keeps its value)."""
        self.os_flag = True
        self.regs[REG_SECONDS] |= SECONDS_OS
        self._push(REG_SECONDS, REG_SECONDS)

    def _hours_reg(self, hour: int) -> int:
        if self.regs[REG_CONTROL_1] & CONTROL_1_12_24:
            return (0x20 if hour >= 12 else 0) | to_bcd(hour % 12 or 12)
        return to_bcd(hour)

    def _hour_of(self, reg: int) -> int:
        if self.regs[REG_CONTROL_1] & CONTROL_1_12_24:
            h12 = from_bcd(reg & 0x1F)
            if not 1 <= h12 <= 12:
                raise InputError(f"hour {h12} in 12-hour mode")
            return h12 % 12 + (12 if reg & 0x20 else 0)
        return from_bcd(reg & 0x3F)

    def _write_time(self, count: int) -> None:
        if count > UNIX_MAX_S:
            raise InputError("the PCF8523 model ends at 2099-12-31 23:59:59 (the chip's years wrap to 00)")
        t = datetime_of(count)
        r = self.regs
        r[REG_SECONDS] = to_bcd(t.second) | (SECONDS_OS if self.os_flag else 0)
        r[0x04] = to_bcd(t.minute)
        r[REG_HOURS] = self._hours_reg(t.hour)
        r[0x06] = to_bcd(t.day)
        r[REG_WEEKDAYS] = (_weekday(count) + self._weekday_offset) % 7
        r[0x08] = to_bcd(t.month)
        r[REG_YEARS] = to_bcd(t.year - 2000)
        r[REG_CONTROL_3] = (r[REG_CONTROL_3] & ~CONTROL_3_BLF) | (CONTROL_3_BLF if self.battery_low else 0)

    def _written_time(self) -> tuple[int, int]:
        """(Unix seconds, weekday register) of the time registers as the firmware wrote them."""
        r = self.regs
        try:
            t = dt.datetime(
                2000 + from_bcd(r[REG_YEARS]),
                from_bcd(r[0x08] & 0x1F),
                from_bcd(r[0x06] & 0x3F),
                self._hour_of(r[REG_HOURS]),
                from_bcd(r[0x04] & 0x7F),
                from_bcd(r[REG_SECONDS] & 0x7F),
            )
        except (InputError, ValueError) as e:
            raise InputError(f"the firmware wrote an invalid time {bytes(r[3:10]).hex()}: {e}") from e
        return unix_s_of(t), r[REG_WEEKDAYS] & 0x07

    def update(self, t_s: float) -> dt.datetime:
        """Take the firmware's writes, advance the clock to emulated time t_s and show it; returns the time shown.

        Pushes Control_3 (BLF) and the time registers to the chip when attached and changed.
        """
        written = self._pull()
        if not written:  # STOP as at the last update: only the count or the flags can change what is shown
            count = self.unix_s(t_s)
            if (count, self.os_flag, self.battery_low) == self._shown:
                return self._shown_time
            return self._show(count)
        stop = bool(self.regs[REG_CONTROL_1] & CONTROL_1_STOP)
        if any(REG_SECONDS <= reg <= REG_YEARS for reg in written):
            count, weekday = self._written_time()
            self.os_flag = bool(self.regs[REG_SECONDS] & SECONDS_OS)
            if REG_CONTROL_1 in written or self._stopped or stop:  # the prescaler was reset
                self._tick_t_s = t_s - (1.0 - STOP_RELEASE_FIRST_TICK_S) / self.rate
            else:  # the prescaler runs on: the next tick comes when it would have
                self._tick_t_s += math.floor((t_s - self._tick_t_s) * self.rate + _TICK_EPS) / self.rate
            self._count_s = count
            self._weekday_offset = (weekday - _weekday(count)) % 7
        elif stop and not self._stopped:
            self._count_s = self.unix_s(t_s)
        elif self._stopped and not stop:
            self._tick_t_s = t_s - (1.0 - STOP_RELEASE_FIRST_TICK_S) / self.rate
        self._stopped = stop
        return self._show(self.unix_s(t_s))

    def _show(self, count: int) -> dt.datetime:
        """Write the time registers for count and give Control_3..Years to the chip."""
        self._write_time(count)
        self._push(REG_CONTROL_3, REG_YEARS)
        self._shown = (count, self.os_flag, self.battery_low)
        self._shown_time = datetime_of(count)
        return self._shown_time
