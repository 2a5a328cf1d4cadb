"""The boards' pins as the firmware's hardware headers define them, so the emulated rigs drive the very same pins.

The headers are the one place a pin is written (docs/wiring.md): firmware/redboard_drive/drive_hw.h names the
RedBoard's pins by Arduino number (DRIVE_HW_PIN_<NAME>), firmware/mega_logger/logger_hw.h the Mega's by port and
bit (LOGGER_HW_P<port>_<NAME>). This module reads their integer #define and constexpr lines.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

from hil_sim.errors import LandfishError

REPO_ROOT = Path(__file__).resolve().parents[1]
DRIVE_HW_H = REPO_ROOT / "firmware" / "redboard_drive" / "drive_hw.h"
LOGGER_HW_H = REPO_ROOT / "firmware" / "mega_logger" / "logger_hw.h"
DRIVE_PIN_PREFIX = "DRIVE_HW_PIN_"
LOGGER_PIN_PATTERN = re.compile(r"LOGGER_HW_P([A-L])_([A-Z0-9_]+)")

# The pins each rig drives or reads, which a header must define.
DRIVE_NEEDS = ("ENC_A", "ENC_B", "INA", "INB", "PWM", "RUN")
LOGGER_NEEDS = ("FL_A", "FL_B", "FR_A", "FR_B", "R_A", "R_B", "RUN", "SD_CS", "CNT_FL_CS", "CNT_FR_CS", "CNT_R_CS", "CNT_INDEX")
WHEEL_PIN_NAMES = (("FL_A", "FL_B"), ("FR_A", "FR_B"), ("R_A", "R_B"))  # front left, front right, rear

_NUMBER = r"(0[xX][0-9a-fA-F]+|\d+)[uUlL]*"
_DEFINE = re.compile(rf"^\s*#\s*define\s+([A-Za-z_]\w*)\s+\(?{_NUMBER}\)?\s*(?://\s*(.*))?$")
_CONSTEXPR = re.compile(rf"^\s*(?:static\s+)?constexpr\s+[\w:]+\s+([A-Za-z_]\w*)\s*=\s*{_NUMBER}\s*;\s*(?://\s*(.*))?$")


class Define(NamedTuple):
    """An integer constant of a header and the comment on its line."""

    value: int
    comment: str


class Pin(NamedTuple):
    """An AVR pin: its port letter and bit."""

    port: str
    bit: int

    def __str__(self) -> str:
        return f"P{self.port}{self.bit}"


def header_defines(path: str | Path) -> dict[str, Define]:
    """Every integer-valued #define and constexpr of a C/C++ header, by name, with the comment on its line."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise LandfishError(f"cannot read the board header {path}: {exc.strerror}") from None
    found = {}
    for line in lines:
        match = _DEFINE.match(line) or _CONSTEXPR.match(line)
        if match:
            name, number, comment = match.groups()
            found[name] = Define(int(number, 0), (comment or "").strip())
    return found


def redboard_pin(number: int) -> Pin:
    """The AVR pin of a RedBoard (Uno-layout ATmega328P) pin number: D0-D7 PD0-PD7, D8-D13 PB0-PB5, A0-A5 PC0-PC5."""
    if 0 <= number <= 7:
        return Pin("D", number)
    if 8 <= number <= 13:
        return Pin("B", number - 8)
    if 14 <= number <= 19:
        return Pin("C", number - 14)
    raise LandfishError(f"{number} is not a RedBoard pin (D0 to D13, A0 to A5 as 14 to 19)")


def _require(pins: dict[str, Pin], needs: tuple[str, ...], path: Path, prefix: str) -> None:
    missing = [name for name in needs if name not in pins]
    if missing:
        raise LandfishError(f"{path} defines no {', '.join(prefix + name for name in missing)}: the emulated rig needs it")


def drive_pins(path: str | Path = DRIVE_HW_H) -> dict[str, Pin]:
    """The RedBoard's pins by name (ENC_A, INA, PWM, ...) from drive_hw.h's DRIVE_HW_PIN_* lines."""
    path = Path(path)
    pins = {
        name[len(DRIVE_PIN_PREFIX) :]: redboard_pin(d.value)
        for name, d in header_defines(path).items()
        if name.startswith(DRIVE_PIN_PREFIX)
    }
    _require(pins, DRIVE_NEEDS, path, DRIVE_PIN_PREFIX)
    if pins["PWM"] != Pin("B", 1):
        raise LandfishError(f"{path} puts DRIVE_HW_PIN_PWM on {pins['PWM']}: the rig reads Timer1's OC1A, PB1 (D9)")
    return pins


def logger_pins(path: str | Path = LOGGER_HW_H) -> dict[str, Pin]:
    """The Mega's pins by name (FL_A, RUN, SD_CS, CNT_INDEX, ...) from logger_hw.h's LOGGER_HW_P<port>_* lines."""
    path = Path(path)
    pins = {}
    for name, d in header_defines(path).items():
        match = LOGGER_PIN_PATTERN.fullmatch(name)
        if match:
            if not 0 <= d.value <= 7:
                raise LandfishError(f"{path}: {name} is bit {d.value} of a port (0 to 7)")
            pins[match.group(2)] = Pin(match.group(1), d.value)
    _require(pins, LOGGER_NEEDS, path, "LOGGER_HW_P?_")
    ports = {pins[name].port for pair in WHEEL_PIN_NAMES for name in pair} | {pins["RUN"].port}
    if len(ports) != 1:
        raise LandfishError(
            f"{path} puts the wheel encoders and RUN on ports {', '.join(sorted(ports))}: "
            "the rig queues their edges on one port (the firmware's one pin-change interrupt)"
        )
    return pins


def wheel_pins(pins: dict[str, Pin]) -> tuple[tuple[str, int, int], ...]:
    """(port, pin A, pin B) of the three wheel encoders, front left, front right, rear (WheelSet's form)."""
    return tuple((pins[a].port, pins[a].bit, pins[b].bit) for a, b in WHEEL_PIN_NAMES)


DRIVE_PINS = drive_pins()
LOGGER_PINS = logger_pins()
