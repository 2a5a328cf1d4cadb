"""The log header: the text lines the logger writes from the firmware's schema table, parsed into dataclasses.

The parser has no table of its own: every stream, field, type, unit, scale, flag bit and enum name
comes from these lines (docs/log-format.md, "Header text").
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import re

import numpy as np

from host.logs.format import LogFormatError

# Field types by their header names: numpy little-endian dtypes.
TYPES = {"u8": "u1", "i8": "i1", "u16": "<u2", "i16": "<i2", "u32": "<u4", "i32": "<i4", "f32": "<f4"}
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z")
FORMAT_NAME = "landfish-log"
# The top-level lines the format defines (docs/log-format.md, "Lines"); other ones are kept in Header.extra.
TOP_KEYS = ("board", "fw", "build", "rtc", "t0_us", "rate_hz", "imu_decimation", "meta_invalid")
FLAG_TYPES = ("u8", "u16", "u32")  # a `b` line's field: flags are bits of an unsigned integer


class ExpressionError(ValueError):
    """A scale or offset expression that does not evaluate to a finite number."""


def evaluate(expr: str, names: dict[str, float]) -> float:
    """Value of a product/quotient of numbers, `pi` and names, left to right: "wheel_fl_sign*2*pi/wheel_counts_per_rev"."""
    parts = re.split(r"([*/])", expr)
    value = 1.0
    op = "*"
    for i, part in enumerate(parts):
        if i % 2:
            op = part
            continue
        if part == "pi":
            factor = math.pi
        elif NUMBER.match(part):
            factor = float(part)
        elif part in names:
            factor = names[part]
        elif NAME.match(part):
            raise ExpressionError(f"'{expr}' uses '{part}', which the header does not define as a number")
        else:
            raise ExpressionError(f"'{expr}' is not a product of numbers and names")
        if op == "*":
            value *= factor
        elif factor == 0.0:
            raise ExpressionError(f"'{expr}' divides by zero")
        else:
            value /= factor
    if not math.isfinite(value):
        raise ExpressionError(f"'{expr}' is not finite")
    return value


@dataclasses.dataclass(frozen=True)
class Field:
    """One record field: `name` holds the raw value (its unit in the name: _us, _counts, _raw),
    `si_name` the SI value si = ((raw - offset) wrapped into [-mod/2, mod/2)) * scale."""

    name: str
    type: str
    unit: str
    offset_bytes: int
    si_name: str | None = None
    si_unit: str | None = None
    scale_expr: str | None = None
    offset_expr: str | None = None
    mod: int | None = None
    clock: bool = False


@dataclasses.dataclass(frozen=True)
class StreamSchema:
    """One record stream as the header declares it: its tag, payload size, fields, flag bits and enum names."""

    id: int
    name: str
    size: int
    fields: tuple[Field, ...]
    bits: tuple[tuple[str, int, str], ...]  # (field, bit, name)
    enums: dict[str, dict[int, str]]  # field -> value -> name

    @property
    def dtype(self) -> np.dtype:
        """The packed record payload as a numpy structured dtype."""
        return np.dtype(
            {
                "names": [f.name for f in self.fields],
                "formats": [TYPES[f.type] for f in self.fields],
                "offsets": [f.offset_bytes for f in self.fields],
                "itemsize": self.size,
            }
        )

    @property
    def clock(self) -> Field:
        return self.fields[0]


@dataclasses.dataclass(frozen=True)
class Header:
    """Everything the header says: the logger, the trial, the calibration, the schema. Strings as written."""

    version: int
    board: str
    fw: str
    build: str
    rtc: datetime.datetime | None  # the RTC's time at the start; None when it had lost its time
    t0_us: int | None
    rate_hz: float | None
    imu_decimation: int | None
    cal: dict[str, str]
    meta: dict[str, str]
    streams: dict[str, StreamSchema]
    extra: dict[str, str]  # lines this reader does not know, by their first word (newer firmware)
    text: str
    problems: tuple[str, ...]  # what was odd but not fatal
    log_id: int = 0
    header_blocks: int = 0

    def numbers(self) -> dict[str, float]:
        """The names a scale or offset expression may use: numeric calibration constants and top-level keys."""
        names = {}
        for key, value in self.cal.items():
            if NUMBER.match(value):
                names[key] = float(value)
        for key, value in (("t0_us", self.t0_us), ("rate_hz", self.rate_hz), ("imu_decimation", self.imu_decimation)):
            if value is not None:
                names[key] = float(value)
        return names

    def _meta_float(self, key: str) -> float | None:
        value = self.meta.get(key)
        return float(value) if value is not None and NUMBER.match(value) else None

    @property
    def trial_id(self) -> str | None:
        return self.meta.get("trial_id")

    @property
    def amp_deg(self) -> float | None:
        return self._meta_float("amp_deg")

    @property
    def freq_hz(self) -> float | None:
        return self._meta_float("freq_hz")

    @property
    def phase_rad(self) -> float | None:
        return self._meta_float("phase_rad")

    def summary(self) -> dict:
        """JSON-ready description (without the schema's fields)."""
        return {
            "version": self.version,
            "board": self.board,
            "fw": self.fw,
            "build": self.build,
            "log_id": f"{self.log_id:08x}",
            "rtc": self.rtc.isoformat() if self.rtc else None,
            "t0_us": self.t0_us,
            "rate_hz": self.rate_hz,
            "imu_decimation": self.imu_decimation,
            "header_blocks": self.header_blocks,
            "cal": dict(self.cal),
            "meta": dict(self.meta),
            "streams": {
                s.name: {"id": s.id, "record_bytes": s.size, "fields": [f.name for f in s.fields]} for s in self.streams.values()
            },
        }


def _fail(line_no: int, message: str):
    raise LogFormatError(f"header line {line_no}: {message}")


def _int(text: str, line_no: int, what: str, lo: int = 0, hi: int = 2**32 - 1) -> int:
    if not re.fullmatch(r"[+-]?\d{1,12}", text) or not lo <= int(text) <= hi:
        _fail(line_no, f"{what} must be an integer in {lo}..{hi}, got '{text[:40]}'")
    return int(text)


def _field(words: list[str], line_no: int, offset: int) -> Field:
    """A field line's words after 'f': NAME TYPE UNIT [SI_NAME SI_UNIT SCALE [off=EXPR] [mod=N] [clock]]."""
    if len(words) != 3 and len(words) < 6:
        _fail(line_no, "a field line is: f NAME TYPE UNIT [SI_NAME SI_UNIT SCALE [off=EXPR] [mod=N] [clock]]")
    name, ftype, unit = words[:3]
    if not NAME.match(name):
        _fail(line_no, f"'{name[:40]}' is not a field name")
    if ftype not in TYPES:
        _fail(line_no, f"unknown field type '{ftype[:20]}' (known: {', '.join(TYPES)})")
    if len(words) == 3:
        return Field(name, ftype, unit, offset)
    si_name, si_unit, scale = words[3:6]
    if not NAME.match(si_name):
        _fail(line_no, f"'{si_name[:40]}' is not a field name")
    offset_expr, mod, clock = None, None, False
    for word in words[6:]:
        if word.startswith("off="):
            offset_expr = word[4:]
        elif word.startswith("mod="):
            mod = _int(word[4:], line_no, "mod", 1)
        elif word == "clock":
            clock = True
        else:
            _fail(line_no, f"unknown field attribute '{word[:40]}'")
    return Field(name, ftype, unit, offset, si_name, si_unit, scale, offset_expr, mod, clock)


class _StreamBuilder:
    def __init__(self, sid: int, name: str, size: int, line_no: int):
        self.id, self.name, self.size, self.line_no = sid, name, size, line_no
        self.fields: list[Field] = []
        self.bits: list[tuple[str, int, str]] = []
        self.enums: dict[str, dict[int, str]] = {}
        self.offset = 0

    def build(self) -> StreamSchema:
        where = f"stream {self.name} (line {self.line_no})"
        if not self.fields:
            raise LogFormatError(f"header: {where} has no fields")
        if self.offset != self.size:
            raise LogFormatError(f"header: {where} declares {self.size} bytes but its fields take {self.offset}")
        clock = self.fields[0]
        if not clock.clock or clock.type != "u32" or any(f.clock for f in self.fields[1:]):
            raise LogFormatError(f"header: {where} must start with its u32 clock field, and have only that one")
        names = [f.name for f in self.fields] + [f.si_name for f in self.fields if f.si_name]
        if len(set(names)) != len(names):
            raise LogFormatError(f"header: {where} uses a field name twice")
        return StreamSchema(self.id, self.name, self.size, tuple(self.fields), tuple(self.bits), self.enums)


def parse_header(text: str, log_id: int = 0, header_blocks: int = 0) -> Header:
    """The header text as a Header; LogFormatError for anything that would make the records unreadable."""
    lines = text.split("\n")
    if not lines or lines[-1] != "" or lines[-2:-1] != ["end"]:
        raise LogFormatError("header: the text does not end with its 'end' line (truncated or corrupt)")
    lines = lines[:-2]
    first = lines[0].split(" ") if lines else []
    if len(first) != 2 or first[0] != FORMAT_NAME:
        raise LogFormatError(f"header: not a {FORMAT_NAME} header (first line '{lines[0][:40] if lines else ''}')")
    version = _int(first[1], 1, "the format version", 0, 255)
    if version != 1:
        raise LogFormatError(f"header: format version {version}; this reader knows version 1")
    top: dict[str, str] = {}
    cal: dict[str, str] = {}
    meta: dict[str, str] = {}
    extra: dict[str, str] = {}
    problems: list[str] = []
    streams: list[_StreamBuilder] = []
    seen: set[str] = set()
    for line_no, line in enumerate(lines[1:], start=2):
        words = line.split(" ")
        key = words[0]
        if key in ("cal", "meta"):
            name, sep, value = line[len(key) + 1 :].partition("=")
            if not sep or not NAME.match(name):
                _fail(line_no, f"a {key} line is '{key} name=value'")
            target = cal if key == "cal" else meta
            if name in target:
                problems.append(f"header: {key} '{name}' is given twice; the last value counts")
            target[name] = value
        elif key == "stream":
            if len(words) != 4 or not NAME.match(words[2]):
                _fail(line_no, "a stream line is 'stream ID NAME BYTES'")
            streams.append(
                _StreamBuilder(
                    _int(words[1], line_no, "a stream id", 1, 255),
                    words[2],
                    _int(words[3], line_no, "a stream size", 4, 477),
                    line_no,
                )
            )
        elif key in ("f", "b", "e"):
            if not streams:
                _fail(line_no, f"'{key}' line before any stream line")
            s = streams[-1]
            if key == "f":
                field = _field(words[1:], line_no, s.offset)
                s.fields.append(field)
                s.offset += np.dtype(TYPES[field.type]).itemsize
            elif len(words) != 4 or not NAME.match(words[3]):
                _fail(line_no, f"a {'bit' if key == 'b' else 'enum'} line is '{key} FIELD VALUE NAME'")
            else:
                fields = {f.name: f for f in s.fields}
                target_field = fields.get(words[1])
                value = _int(words[2], line_no, "a value", -(2**31), 2**32 - 1)
                if target_field is None:
                    problems.append(f"header line {line_no}: '{key}' names '{words[1][:40]}', no field of {s.name}")
                elif key == "b":
                    bits = 8 * np.dtype(TYPES[target_field.type]).itemsize
                    if target_field.type not in FLAG_TYPES:
                        problems.append(
                            f"header line {line_no}: flag bits need an unsigned integer field; "
                            f"{target_field.name} is {target_field.type}"
                        )
                    elif not 0 <= value < bits:
                        problems.append(f"header line {line_no}: bit {value} is outside {target_field.name} (bits 0..{bits - 1})")
                    else:
                        s.bits.append((words[1], value, words[3]))
                elif target_field.type == "f32" or not _fits(value, target_field.type):
                    problems.append(
                        f"header line {line_no}: enum value {value} is not a value of {target_field.name} ({target_field.type})"
                    )
                else:
                    s.enums.setdefault(words[1], {})[value] = words[3]
        elif key in TOP_KEYS:
            seen.add(key)
            if key in top:
                problems.append(f"header line {line_no}: '{key}' is given twice; the first value counts")
            elif len(words) != 2 or not words[1]:
                problems.append(f"header line {line_no}: a {key} line is '{key} VALUE', one word")
            else:
                top[key] = words[1]
        elif len(words) == 2 and NAME.match(key) and key not in top:
            top[key] = words[1]
        else:
            extra[key[:40]] = line[len(key) + 1 :]
    built = [s.build() for s in streams]
    if not built:
        raise LogFormatError("header: no record streams declared")
    if len({s.id for s in built}) != len(built) or len({s.name for s in built}) != len(built):
        raise LogFormatError("header: two streams share an id or a name")
    for key in TOP_KEYS:
        if key not in seen and key != "meta_invalid":
            problems.append(f"header: no '{key}' line")
    invalid = _optional_int(top.get("meta_invalid"), "meta_invalid", problems, 1)
    if invalid is not None:
        problems.append(f"header: the logger left out {invalid} invalid metadata entries")
    extra.update({k: v for k, v in top.items() if k not in TOP_KEYS})
    t0_us = _optional_int(top.get("t0_us"), "t0_us", problems)
    decimation = _optional_int(top.get("imu_decimation"), "imu_decimation", problems, 1, 255)
    rate = _optional_int(top.get("rate_hz"), "rate_hz", problems, 1, 65535)
    for name, value in cal.items():
        if not NUMBER.match(value) or not math.isfinite(float(value)):
            problems.append(f"header: cal {name} '{value[:40]}' is not a finite number")
    rate_hz = None if rate is None else float(rate)
    return Header(
        version,
        top.get("board", "unknown"),
        top.get("fw", "unknown"),
        top.get("build", "unknown"),
        _rtc(top.get("rtc"), problems),
        t0_us,
        rate_hz,
        decimation,
        cal,
        meta,
        {s.name: s for s in built},
        extra,
        text,
        tuple(problems),
        log_id,
        header_blocks,
    )


def _optional_int(text: str | None, key: str, problems: list[str], lo: int = 0, hi: int = 2**32 - 1) -> int | None:
    """A top-level value the firmware writes as an unsigned integer in lo..hi (logfmt_header.h); None, with a
    problem noted, for anything else."""
    if text is None:
        return None
    if not re.fullmatch(r"\d{1,12}", text) or not lo <= int(text) <= hi:
        problems.append(f"header: {key} '{text[:40]}' is not a whole number in {lo}..{hi}")
        return None
    return int(text)


def _fits(value: int, ftype: str) -> bool:
    """Whether an integer is a value of an integer field type."""
    info = np.iinfo(np.dtype(TYPES[ftype]))
    return int(info.min) <= value <= int(info.max)


def _rtc(text: str | None, problems: list[str]) -> datetime.datetime | None:
    if text is None or text == "unknown":
        return None
    try:
        return datetime.datetime.strptime(text, "%Y-%m-%dT%H:%M:%S")
    except ValueError:
        problems.append(f"header: rtc '{text[:40]}' is not a YYYY-MM-DDTHH:MM:SS time")
        return None
