"""The pins the rigs drive are the firmware's: read from the board headers, and docs/wiring.md agrees with them."""

import re
from pathlib import Path

import pytest

from hil_sim.board_pins import (
    DRIVE_HW_H,
    DRIVE_PIN_PREFIX,
    DRIVE_PINS,
    LOGGER_HW_H,
    LOGGER_PIN_PATTERN,
    LOGGER_PINS,
    Pin,
    drive_pins,
    header_defines,
    logger_pins,
    redboard_pin,
)
from hil_sim.errors import LandfishError
from hil_sim.plant.wheels import WheelSet
from hil_sim.rig import drive_rig, landfish_rig, logger_rig

ROOT = Path(__file__).resolve().parents[1]
WIRING = ROOT / "docs" / "wiring.md"


def wiring_disagreements(doc: str, drive_h: Path, logger_h: Path) -> list[str]:
    """Where docs/wiring.md's pin tables, its code names and the two headers (and their comments) disagree."""
    drive, logger = header_defines(drive_h), header_defines(logger_h)
    pin_names = [n for n in drive if n.startswith(DRIVE_PIN_PREFIX)] + [n for n in logger if LOGGER_PIN_PATTERN.fullmatch(n)]
    problems, seen = [], set()
    for line in doc.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        names = re.findall(r"`([A-Z]+_HW_[A-Z0-9_]+)`", cells[3]) if line.startswith("|") and len(cells) == 5 else []
        if not names:
            continue
        board_pins, avr_pins = [t.strip() for t in cells[1].split(",")], [t.split()[0] for t in cells[2].split(",")]
        if not len(names) == len(board_pins) == len(avr_pins):
            problems.append(f"{', '.join(names)}: {len(board_pins)} board pins and {len(avr_pins)} AVR pins in the row")
            continue
        for name, board_pin, avr_pin in zip(names, board_pins, avr_pins):
            seen.add(name)
            if name in drive and name.startswith(DRIVE_PIN_PREFIX):
                number = drive[name].value
                pin, board = redboard_pin(number), f"D{number}" if number < 14 else f"A{number - 14}"
            elif name in logger and LOGGER_PIN_PATTERN.fullmatch(name):
                pin = Pin(LOGGER_PIN_PATTERN.fullmatch(name).group(1), logger[name].value)
                board = logger[name].comment.split(",")[0].strip()  # the header names the Mega pin first
            else:
                problems.append(f"{name}: no such pin constant in the headers")
                continue
            if (board_pin, avr_pin) != (board, str(pin)):
                problems.append(f"{name}: the doc says {board_pin} / {avr_pin}, the header {board} / {pin}")
    problems += [f"{name} is not in the doc's tables" for name in pin_names if name not in seen]
    for name in pin_names:
        if name in drive and drive[name].comment.split(",")[0].strip() != str(redboard_pin(drive[name].value)):
            problems.append(
                f"{name}: its comment says {drive[name].comment.split(',')[0]}, its value is {redboard_pin(drive[name].value)}"
            )
    headers = drive_h.read_text() + logger_h.read_text()
    for name in re.findall(r"`((?:drive|logger)_hw_\w+)(?:\(\))?`", doc):
        if name not in headers:
            problems.append(f"{name}: the doc names a function the headers do not declare")
    return problems


def _copy(src: Path, tmp_path: Path, old: str, new: str) -> Path:
    text = src.read_text()
    assert old in text
    copy = tmp_path / src.name
    copy.write_text(text.replace(old, new))
    return copy


def test_the_rigs_drive_the_pins_the_headers_define():
    assert DRIVE_PINS == drive_pins(DRIVE_HW_H) and LOGGER_PINS == logger_pins(LOGGER_HW_H)
    # The reference rig's wiring, as docs/wiring.md's tables give it.
    assert (drive_rig.PIN_ENC_A, drive_rig.PIN_ENC_B, drive_rig.PIN_INA, drive_rig.PIN_INB, drive_rig.PIN_RUN) == (
        ("D", 2),
        ("D", 3),
        ("D", 7),
        ("B", 0),
        ("D", 4),
    )
    assert landfish_rig.DRIVE_RUN_PIN == ("D", 4) and logger_rig.RUN_PIN == ("K", 6)
    assert logger_rig.SD_CS == ("B", 4) and logger_rig.COUNTER_INDEX == ("C", 3)
    assert logger_rig.COUNTER_CS == (("C", 0), ("C", 1), ("C", 2))
    assert WheelSet.PINS == (("K", 0, 1), ("K", 2, 3), ("K", 4, 5))


def test_the_wiring_doc_agrees_with_the_headers_and_links_only_inside_the_repo():
    doc = WIRING.read_text()
    assert wiring_disagreements(doc, DRIVE_HW_H, LOGGER_HW_H) == []
    for target in re.findall(r"\]\(([^)#]+)", doc):
        path = (WIRING.parent / target).resolve()
        assert path.is_relative_to(ROOT) and path.exists(), target
    assert "../shared" not in doc


def test_a_pin_moved_in_a_header_moves_the_rig_and_the_doc_check_says_where(tmp_path):
    doc = WIRING.read_text()
    moved = _copy(DRIVE_HW_H, tmp_path, "#define DRIVE_HW_PIN_INA 7 ", "#define DRIVE_HW_PIN_INA 6 ")
    assert drive_pins(moved)["INA"] == Pin("D", 6)
    problems = wiring_disagreements(doc, moved, LOGGER_HW_H)
    assert "DRIVE_HW_PIN_INA: the doc says D7 / PD7, the header D6 / PD6" in problems
    assert "DRIVE_HW_PIN_INA: its comment says PD7, its value is PD6" in problems
    moved = _copy(LOGGER_HW_H, tmp_path, "#define LOGGER_HW_PB_SD_CS 4  // D10", "#define LOGGER_HW_PB_SD_CS 5  // D11")
    assert logger_pins(moved)["SD_CS"] == Pin("B", 5)
    assert wiring_disagreements(doc, DRIVE_HW_H, moved) == ["LOGGER_HW_PB_SD_CS: the doc says D10 / PB4, the header D11 / PB5"]
    renamed = _copy(LOGGER_HW_H, tmp_path, "LOGGER_HW_PA_TICK", "LOGGER_HW_PA_TICKS")
    assert "LOGGER_HW_PA_TICKS is not in the doc's tables" in wiring_disagreements(doc, DRIVE_HW_H, renamed)
    assert "LOGGER_HW_PA_TICK: no such pin constant in the headers" in wiring_disagreements(doc, DRIVE_HW_H, renamed)
    stale = doc.replace("`logger_hw_micros()`", "`logger_hw_millis()`")
    assert wiring_disagreements(stale, DRIVE_HW_H, LOGGER_HW_H) == [
        "logger_hw_millis: the doc names a function the headers do not declare"
    ]


@pytest.mark.parametrize(
    "header, old, new, message",
    [
        (DRIVE_HW_H, "#define DRIVE_HW_PIN_PWM 9 ", "#define DRIVE_HW_PIN_PWM 10 ", "reads Timer1's OC1A, PB1 (D9)"),
        (DRIVE_HW_H, "#define DRIVE_HW_PIN_INB 8 ", "#define DRIVE_HW_LED_INB 8 ", "defines no DRIVE_HW_PIN_INB"),
        (DRIVE_HW_H, "#define DRIVE_HW_PIN_RUN 4 ", "#define DRIVE_HW_PIN_RUN 24 ", "24 is not a RedBoard pin"),
        (LOGGER_HW_H, "#define LOGGER_HW_PK_RUN 6", "#define LOGGER_HW_PJ_RUN 6", "on ports J, K: the rig queues"),
        (LOGGER_HW_H, "#define LOGGER_HW_PC_CNT_INDEX 3", "#define LOGGER_HW_PC_CNT_INDEX 9", "CNT_INDEX is bit 9 of a port"),
    ],
)
def test_a_header_the_rig_cannot_follow_is_one_clear_error(tmp_path, header, old, new, message):
    copy = _copy(header, tmp_path, old, new)
    read = drive_pins if header == DRIVE_HW_H else logger_pins
    with pytest.raises(LandfishError, match=re.escape(message)):
        read(copy)
    with pytest.raises(LandfishError, match="cannot read the board header"):
        read(tmp_path / "missing.h")


def test_header_defines_reads_integer_constants_and_their_comments(tmp_path):
    header = tmp_path / "board.h"
    header.write_text(
        "#pragma once\n#define A_PIN 3    // PD3, INT1\n#  define B_HZ 250000UL\n#define C_MASK 0x3F\n"
        '#define D_BIT(pin) ((uint8_t)(1u << (pin)))\n#define E_NAME "x"\n'
        "static constexpr uint8_t F_PIN = 5;  // PB5\nconstexpr int G = 7;\n"
    )
    assert header_defines(header) == {
        "A_PIN": (3, "PD3, INT1"),
        "B_HZ": (250000, ""),
        "C_MASK": (63, ""),
        "F_PIN": (5, "PB5"),
        "G": (7, ""),
    }
