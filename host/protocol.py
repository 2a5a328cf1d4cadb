"""The boards' serial protocols, pure: bytes <-> messages. No serial ports (that is host.transport).

Everything protocol-specific comes from the spec files, firmware/protocol/drive_protocol.toml and
logger_protocol.toml (both include common_protocol.toml), read at import: the firmware's
firmware/lib/proto/proto_defs_<name>.h are generated from the same files (host/protocol_gen.py), and
firmware/protocol/vectors.json is run by both codecs' tests. docs/protocol.md (the drive, and the rules
both share) and docs/logger-protocol.md are the specifications in prose. `Protocol` is one board's codec;
DRIVE and LOGGER are the two, and the module-level functions are DRIVE's.

Line formats (see the doc for the rules):
    plain request   status\\n                  reply   ok status state=READY ...\\n
    framed request  $07 status*CCCC\\n         reply   $07 ok status state=READY ...*CCCC\\n
    asynchronous    $!! tlm 12345 2500 2480 512 3*CCCC\\n   (always framed)
CCCC is the CRC-16/CCITT-FALSE of the characters between '$' and '*', in upper-case hex.
"""

from __future__ import annotations

import dataclasses
import math
import re
import struct
import tomllib
from pathlib import Path

from hil_sim.errors import LandfishError

SPEC_DIR = Path(__file__).resolve().parents[1] / "firmware" / "protocol"
SPEC_PATH = SPEC_DIR / "drive_protocol.toml"
LOGGER_SPEC_PATH = SPEC_DIR / "logger_protocol.toml"

SEQ_ASYNC = "!!"
SEQ_UNKNOWN = "??"
FRAME_OVERHEAD = 9  # "$SS " + "*CCCC"
FLT_MAX = 3.4028234663852886e38


class ProtocolError(LandfishError):
    """A line that cannot be decoded, or a request the drive would refuse.

    `error` is the protocol's error name (BAD_CRC, OUT_OF_RANGE, ...) when the drive would answer
    with one, else None; `seq` is the sequence field a reply would carry (None for plain lines).
    """

    def __init__(self, message: str, error: str | None = None, seq: int | str | None = None):
        super().__init__(message)
        self.error = error
        self.seq = seq


class ProtocolVersionError(ProtocolError):
    """The drive speaks another protocol version than this host."""


class SpecError(ProtocolError):
    """The protocol spec file is malformed or inconsistent."""


# ---------------------------------------------------------------------------------------------
# The spec


@dataclasses.dataclass(frozen=True)
class Param:
    """One drive parameter: its wire name, type ("float" or "int"), unit, range and default."""

    name: str
    code: int
    type: str
    unit: str
    min: float
    max: float
    default: float
    description: str
    live: bool = False

    def check(self, value: float) -> float | int:
        """The value as the drive would store it (float32, or int); ProtocolError if it would refuse it."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProtocolError(f"{self.name}: expected a number, got {value!r}", error="BAD_ARG")
        if self.type == "int":
            if isinstance(value, float) and not value.is_integer():
                raise ProtocolError(f"{self.name} takes an integer, not {value!r}", error="BAD_ARG")
            value = max(-(2**31), min(2**31 - 1, int(value)))  # the drive saturates at int32
        elif abs(value) > FLT_MAX or not math.isfinite(value):
            raise ProtocolError(f"{self.name}: {value!r} is not a finite float32", error="BAD_ARG")
        stored = _f32(float(value))
        if not _f32(self.min) <= stored <= _f32(self.max):
            raise ProtocolError(f"{self.name} = {value} is outside {self.min:g}..{self.max:g} {self.unit}", error="OUT_OF_RANGE")
        return int(value) if self.type == "int" else stored


@dataclasses.dataclass(frozen=True)
class Command:
    """One command: wire name and code, argument shape, accepted states, documented reply and errors."""

    name: str
    code: int
    args: tuple[str, ...]
    optional: int
    param: str | None
    states: frozenset[str]
    reply: str
    errors: tuple[str, ...]
    description: str
    labels: tuple[str, ...] = ()  # what the usage calls each argument (FILE OFFSET LENGTH); default its kind

    @property
    def usage(self) -> str:
        """'set NAME VALUE', 'get [NAME]', 'read FILE OFFSET LENGTH': the text the board prints after 'usage:'."""
        required = len(self.args) - self.optional
        words = [a if i < required else f"[{a}]" for i, a in enumerate(self.labels or self.args)]
        return " ".join([self.name, *words])


@dataclasses.dataclass(frozen=True)
class Code:
    """One entry of the error, fault or state tables."""

    name: str
    code: int
    description: str
    phase: str = ""


@dataclasses.dataclass(frozen=True)
class Field:
    """One field of a message: wire name and type, decimals (float), scale and host-side name (scaled ints)."""

    name: str
    type: str
    description: str
    decimals: int = 0
    scale: float | None = None
    as_name: str | None = None

    @property
    def host_name(self) -> str:
        """The name of the decoded value: `as` if given, else the wire name."""
        return self.as_name or self.name


@dataclasses.dataclass(frozen=True)
class Message:
    """A message the drive builds from a struct: a reply ('ok NAME k=v ...') or async ('NAME v v ...')."""

    name: str
    style: str
    description: str
    fields: tuple[Field, ...]


@dataclasses.dataclass(frozen=True)
class Spec:
    """The whole protocol spec, validated."""

    name: str
    board: str
    version: int
    baud: int
    line_max: int
    reply_max: int
    float_decimals: int
    commands: dict[str, Command]
    errors: dict[str, Code]
    faults: dict[str, Code]
    states: dict[str, Code]
    params: dict[str, Param]
    messages: dict[str, Message]
    path: Path
    word_max: int = 0  # longest WORD argument (0: the protocol has none)
    chunk_max: int = 0  # largest binary `read` (0: the protocol has none)
    rx_window: int = 0  # bytes of requests a sender may have unanswered (0: one request at a time)


FIELD_TYPES = ("u8", "u16", "u32", "i16", "i32", "float", "str", "state", "fault", "state_code", "version", "board")
ARG_KINDS = ("NAME", "VALUE", "WORD", "UINT")
# The argument lists a command may have (the firmware's ProtoArgs shapes).
ARG_SHAPES = ((), ("NAME",), ("NAME", "VALUE"), ("VALUE",), ("WORD",), ("UINT",), ("WORD", "UINT", "UINT"))
_WORD = re.compile(r"[A-Za-z0-9._-]+")
_UINT = re.compile(r"\d+")
_UPPER = re.compile(r"[A-Z][A-Z0-9_]*")
_LOWER = re.compile(r"[a-z][a-z0-9_]*")


def _codes(entries: list[dict], table: str) -> dict[str, Code]:
    """Validates a code table: codes 0, 1, 2, ... in order, unique UPPER_SNAKE names."""
    result: dict[str, Code] = {}
    for i, entry in enumerate(entries):
        name = entry.get("name", "")
        if entry.get("code") != i:
            raise SpecError(f"spec: {table} {name!r} has code {entry.get('code')}, expected {i} (codes count up from 0)")
        if not _UPPER.fullmatch(name) or name in result:
            raise SpecError(f"spec: {table} name {name!r} is not a new UPPER_SNAKE name")
        result[name] = Code(name, i, entry.get("description", ""), entry.get("phase", ""))
    return result


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SpecError(f"cannot read protocol spec {path}: {exc}") from None


def load_spec(path: Path | str = SPEC_PATH) -> Spec:
    """Reads and checks a protocol spec file (TOML); SpecError if anything is inconsistent."""
    path = Path(path)
    raw = _read_toml(path)
    proto = raw["protocol"]
    if "include" in proto:
        # The shared part: its errors come first (codes 0..), its messages after the board's own.
        common = _read_toml(path.with_name(proto["include"]))
        raw["error"] = [*common.get("error", []), *raw.get("error", [])]
        raw["message"] = [*raw.get("message", []), *common.get("message", [])]
    errors = _codes(raw["error"], "error")
    faults = _codes(raw["fault"], "fault")
    states = _codes(raw["state"], "state")
    if "OK" not in errors or errors["OK"].code != 0 or faults.get("NONE", Code("", 1, "")).code != 0:
        raise SpecError("spec: error 0 must be OK and fault 0 must be NONE")

    params: dict[str, Param] = {}
    for i, p in enumerate(raw["param"]):
        name = p["name"]
        if not _LOWER.fullmatch(name) or name in params or p["type"] not in ("float", "int"):
            raise SpecError(f"spec: parameter {name!r}: needs a new lower_snake name and type float or int")
        lo, hi, default = float(p["min"]), float(p["max"]), float(p["default"])
        if not lo <= default <= hi:
            raise SpecError(f"spec: parameter {name} default {default} is outside {lo}..{hi}")
        if p["type"] == "int" and not all(v.is_integer() for v in (lo, hi, default)):
            raise SpecError(f"spec: int parameter {name} has a non-integer min, max or default")
        if p["type"] == "int" and not -(2**24) <= lo <= hi <= 2**24:
            # the firmware reads an int VALUE with its float parser: exact only within float32's 24-bit integers
            raise SpecError(f"spec: int parameter {name} has a range beyond +-2^24")
        params[name] = Param(name, i, p["type"], p["unit"], lo, hi, default, p["description"], bool(p.get("live", False)))

    commands: dict[str, Command] = {}
    for i, c in enumerate(raw["command"]):
        name = c["name"]
        args = tuple(c.get("args", ()))
        optional = int(c.get("optional", 0))
        param = c.get("param")
        state_list = c["states"]
        if state_list == "any":
            state_list = list(states)
        bad = [s for s in state_list if s not in states]
        bad += [e for e in c.get("errors", ()) if e not in errors]
        if not _LOWER.fullmatch(name) or name in commands or bad:
            raise SpecError(f"spec: command {name!r}: bad name or unknown states/errors {bad}")
        if args not in ARG_SHAPES or not 0 <= optional <= len(args):
            raise SpecError(f"spec: command {name}: args must be one of {[list(a) for a in ARG_SHAPES]}")
        if any(a == "WORD" for a in args) and int(proto.get("word_max", 0)) <= 0:
            raise SpecError(f"spec: command {name} takes a WORD but the protocol sets no word_max")
        if (args == ("VALUE",)) != (param is not None) or (param is not None and param not in params):
            raise SpecError(f"spec: command {name}: a lone VALUE needs `param`, a known parameter")
        labels = tuple(c.get("labels", ()))
        if labels and (len(labels) != len(args) or not all(re.fullmatch(r"[A-Z][A-Z_]*", w) for w in labels)):
            raise SpecError(f"spec: command {name}: labels are one UPPER_SNAKE word per argument")
        commands[name] = Command(
            name,
            i,
            args,
            optional,
            param,
            frozenset(state_list),
            c["reply"],
            tuple(c.get("errors", ())),
            c["description"],
            labels,
        )

    messages: dict[str, Message] = {}
    for m in raw["message"]:
        fields = []
        for f in m["fields"]:
            if f["type"] not in FIELD_TYPES or not _LOWER.fullmatch(f["name"]):
                raise SpecError(f"spec: message {m['name']} field {f['name']!r}: bad name or type {f['type']!r}")
            fields.append(
                Field(f["name"], f["type"], f.get("description", ""), int(f.get("decimals", 0)), f.get("scale"), f.get("as"))
            )
        if m["style"] not in ("reply", "async") or m["name"] in messages:
            raise SpecError(f"spec: message {m['name']}: style must be reply or async, names unique")
        if m["style"] == "reply" and m["name"] not in commands:
            raise SpecError(f"spec: reply message {m['name']} is not a command")
        messages[m["name"]] = Message(m["name"], m["style"], m.get("description", ""), tuple(fields))

    rx_window = int(proto.get("rx_window", 0))
    if rx_window and rx_window < int(proto["line_max"]) + 1:
        raise SpecError(f"spec: rx_window {rx_window} does not hold one whole request (line_max + its newline)")
    return Spec(
        proto["name"],
        proto["board"],
        int(proto["version"]),
        int(proto["baud"]),
        int(proto["line_max"]),
        int(proto["reply_max"]),
        int(proto["float_decimals"]),
        commands,
        errors,
        faults,
        states,
        params,
        messages,
        path,
        int(proto.get("word_max", 0)),
        int(proto.get("chunk_max", 0)),
        rx_window,
    )


SPEC = load_spec()
LOGGER_SPEC = load_spec(LOGGER_SPEC_PATH)
PROTO_VERSION = SPEC.version
BAUD = SPEC.baud
LINE_MAX = SPEC.line_max
REPLY_MAX = SPEC.reply_max
COMMANDS = SPEC.commands
PARAMS = SPEC.params
ERRORS = tuple(SPEC.errors)
FAULTS = tuple(SPEC.faults)
STATES = tuple(SPEC.states)


# ---------------------------------------------------------------------------------------------
# Numbers and CRC, as the firmware's proto_text and proto_crc16 do them


def _f32(value: float) -> float:
    """value rounded to float32, the drive's number type."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_INT = re.compile(r"[+-]?\d+")


def parse_float(text: str) -> float:
    """A VALUE as proto_parse_float reads it ([+-]digits[.digits][e[+-]digits]); ValueError otherwise."""
    if not _FLOAT.fullmatch(text):
        raise ValueError(f"{text!r} is not a number")
    value = float(text)
    if abs(value) > FLT_MAX:
        raise ValueError(f"{text!r} is beyond float range")
    return _f32(value)


def parse_int(text: str) -> int:
    """An int VALUE as proto_parse_int reads it ([+-]digits, saturating at the int32 limits)."""
    if not _INT.fullmatch(text):
        raise ValueError(f"{text!r} is not an integer")
    return max(-(2**31), min(2**31 - 1, int(text)))


def format_value(param: Param, value: float) -> str:
    """A value as the host writes it in a request: integral values of int parameters plainly, else 7 significant digits."""
    if param.type == "int" and float(value).is_integer():
        return str(int(value))
    return format(float(value), ".7g")


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor): b'123456789' -> 0x29B1."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


# ---------------------------------------------------------------------------------------------
# Lines and frames


@dataclasses.dataclass(frozen=True)
class Line:
    """One line from a LineAssembler: its bytes (at most max_len, no CR/LF), framed ('$' first), overlong."""

    data: bytes
    framed: bool
    overlong: bool = False


class LineAssembler:
    """Bytes in, lines out, as the firmware's proto_line does it: CR and LF end a line, empty lines are
    skipped, a line longer than max_len is cut to its first max_len bytes and reported overlong at its end."""

    def __init__(self, max_len: int = REPLY_MAX):
        self.max_len = max_len
        self._buf = bytearray()
        self._overflow = False

    def push(self, byte: int) -> Line | None:
        """Feeds one byte; returns a Line when one ends."""
        if byte in (0x0D, 0x0A):
            if not self._buf and not self._overflow:
                return None
            line = Line(bytes(self._buf), self._buf[:1] == b"$", self._overflow)
            self._buf.clear()
            self._overflow = False
            return line
        if len(self._buf) < self.max_len:
            self._buf.append(byte)
        else:
            self._overflow = True
        return None

    def feed(self, data: bytes) -> list[Line]:
        """Feeds bytes; returns the lines they completed."""
        lines = []
        for byte in data:
            line = self.push(byte)
            if line is not None:
                lines.append(line)
        return lines


def _seq_text(seq: int | str | None) -> str:
    """The two characters of a seq field."""
    if seq in (SEQ_ASYNC, SEQ_UNKNOWN):
        return seq
    if isinstance(seq, int) and not isinstance(seq, bool) and 0 <= seq <= 255:
        return f"{seq:02X}"
    raise ProtocolError(f"sequence number must be 0..255, '!!' or '??', not {seq!r}")


def encode_frame(seq: int | str | None, payload: str) -> bytes:
    """One line: 'payload\\n' when seq is None, else '$SS payload*CCCC\\n'."""
    if not all(0x20 <= ord(c) <= 0x7E for c in payload):
        raise ProtocolError(f"a line can only hold printable ASCII: {payload!r}", error="BAD_CHAR")
    if seq is None:
        return payload.encode("ascii") + b"\n"
    body = f"{_seq_text(seq)} {payload}".encode("ascii")
    return b"$" + body + f"*{crc16(body):04X}\n".encode("ascii")


def encode_request(seq: int | None, text: str) -> bytes:
    """A request line: plain when seq is None, else framed with seq (0..255). Only printability is checked
    (build_request checks the command as the drive would)."""
    if seq in (SEQ_ASYNC, SEQ_UNKNOWN):
        raise ProtocolError("'!!' and '??' are device-side markers, not request sequence numbers")
    return encode_frame(seq, text)


def _strip(line: bytes) -> bytes:
    """The line without its trailing CR/LF."""
    return line.rstrip(b"\r\n")


def frame_seq(line: bytes) -> int | str | None:
    """The seq a reply to this line carries (proto_frame_seq): None if plain, the hex seq, else '??' (also for no bytes
    at all: a line the drive lost whole)."""
    if line and not line.startswith(b"$"):
        return None
    digits = line[1:3]
    if len(digits) == 2 and all(c in b"0123456789ABCDEFabcdef" for c in digits):
        return int(digits, 16)
    return SEQ_UNKNOWN


def parse_frame(line: bytes) -> tuple[int | str | None, str]:
    """(seq, payload) of a line (proto_frame_parse): seq None for plain lines, an int, '!!' or '??'.

    ProtocolError with error BAD_CHAR, BAD_FRAME or BAD_CRC (and the readable seq) otherwise.
    """
    line = _strip(line)
    seq = frame_seq(line)
    if not all(0x20 <= b <= 0x7E for b in line):
        raise ProtocolError(f"non-printable byte in line {line!r}", error="BAD_CHAR", seq=seq)
    text = line.decode("ascii")
    if seq is None:
        return None, text
    if text[1:3] == SEQ_ASYNC:
        seq = SEQ_ASYNC
    readable = seq != SEQ_UNKNOWN or text[1:3] == SEQ_UNKNOWN
    if not readable or len(text) < FRAME_OVERHEAD or text[3] != " " or text[-5] != "*":
        raise ProtocolError(f"not a frame ($SS text*CCCC): {text!r}", error="BAD_FRAME", seq=seq)
    carried = text[-4:]
    if not all(c in "0123456789ABCDEFabcdef" for c in carried):
        raise ProtocolError(f"CRC field is not 4 hex digits: {text!r}", error="BAD_FRAME", seq=seq)
    expected = crc16(line[1:-5])
    if int(carried, 16) != expected:
        raise ProtocolError(f"CRC mismatch in {text!r}: carries {carried}, text gives {expected:04X}", error="BAD_CRC", seq=seq)
    return seq, text[4:-5]


# ---------------------------------------------------------------------------------------------
# Requests (host -> board) and board lines (board -> host): one board's codec


@dataclasses.dataclass(frozen=True)
class Request:
    """A request as the board decodes it: command, its words, seq (None = plain), its parameter/value,
    and its WORD and UINT arguments."""

    command: str
    args: tuple[str, ...] = ()
    seq: int | None = None
    param: str | None = None
    value: float | int | None = None
    word: str | None = None
    uints: tuple[int, ...] = ()

    @property
    def text(self) -> str:
        """The command text: 'set amp_deg 30'."""
        return " ".join((self.command, *self.args))


ARGV_MAX = 4  # words the firmware's tokenizer keeps (command + 3)
UINT_MAX = 2**32 - 1


def _find(name: str, table) -> str | None:
    """The table key equal to name ignoring ASCII case, like proto_text_equal."""
    lowered = name.lower()
    return next((key for key in table if key.lower() == lowered), None)


@dataclasses.dataclass(frozen=True)
class Reply:
    """'ok COMMAND k=v ... words' or 'err ERROR message'. fields are typed by the spec; seq None = plain."""

    seq: int | str | None
    ok: bool
    command: str | None = None
    fields: dict = dataclasses.field(default_factory=dict)
    args: tuple[str, ...] = ()
    error: str | None = None
    message: str = ""
    code: int | None = None  # the numeric error code (0 for ok)


@dataclasses.dataclass(frozen=True)
class Telemetry:
    """One telemetry sample, scaled to host units (deg, duty -1..1); state by name."""

    t_ms: int
    phi_ref_deg: float
    phi_deg: float
    duty: float
    state: str


@dataclasses.dataclass(frozen=True)
class Notice:
    """Another asynchronous message: boot and state with typed fields; a kind the spec does not
    declare keeps its key=value words in fields (as text) and its other words in args."""

    kind: str
    fields: dict
    args: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Identify:
    """A board's identify reply: who it is; `constants` holds the rig constants its firmware reports
    (the drive's gear teeth and encoder counts), every other field of the reply."""

    board: str
    fw: str
    proto: int
    build: str
    constants: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def from_reply(cls, reply: Reply) -> Identify:
        """Reads an 'ok id ...' reply; ProtocolError if it is not one or lacks a field."""
        names = ("board", "fw", "proto", "build")
        if not reply.ok or reply.command != "id" or any(n not in reply.fields for n in names):
            raise ProtocolError(f"not a complete identify reply: {reply}")
        rest = {k: v for k, v in reply.fields.items() if k not in names}
        return cls(*(reply.fields[n] for n in names), rest)

    def __getattr__(self, name):
        constants = self.__dict__.get("constants", {})
        if name in constants:
            return constants[name]
        raise AttributeError(name)


class Protocol:
    """One board's codec, built from its spec: requests the board would accept, and its lines decoded."""

    def __init__(self, spec: Spec):
        self.spec = spec
        self.commands = spec.commands
        self.params = spec.params

    # ---- requests
    def parse_request(self, line: bytes, overlong: bool = False) -> Request:
        """Decodes one request line exactly as proto_request_parse does, including its checks.

        Raises ProtocolError whose `error` is the code the board would answer with and `seq` the seq it
        would echo. `overlong`: the line was cut by the LineAssembler (TOO_LONG).
        """
        spec = self.spec
        line = _strip(line)
        seq = frame_seq(line)
        if overlong:
            raise ProtocolError(f"request longer than {spec.line_max} bytes", error="TOO_LONG", seq=seq)
        if not all(0x20 <= b <= 0x7E for b in line):
            raise ProtocolError(f"non-printable byte in request {line!r}", error="BAD_CHAR", seq=seq)
        if seq == SEQ_UNKNOWN:
            raise ProtocolError(f"request seq must be two hex digits: {line!r}", error="BAD_FRAME", seq=seq)
        _, payload = parse_frame(line)
        words = [w for w in payload.split(" ") if w]
        if not words:
            raise ProtocolError("empty request", error="UNKNOWN_COMMAND", seq=seq)
        name = _find(words[0], self.commands)
        if name is None:
            raise ProtocolError(f"unknown command {words[0]!r}", error="UNKNOWN_COMMAND", seq=seq)
        command = self.commands[name]
        args = tuple(words[1:])
        if not len(command.args) - command.optional <= len(args) <= len(command.args) or len(words) > ARGV_MAX:
            raise ProtocolError(f"usage: {command.usage}", error="BAD_ARG", seq=seq)
        param_name, value, word, uints = command.param, None, None, []
        for kind, text in zip(command.args, args):
            if kind == "NAME":
                param_name = _find(text, self.params)
                if param_name is None:
                    raise ProtocolError(f"unknown parameter {text!r}", error="UNKNOWN_PARAM", seq=seq)
            elif kind == "VALUE":
                param = self.params[param_name]
                try:
                    number = parse_int(text) if param.type == "int" else parse_float(text)
                except ValueError as exc:
                    raise ProtocolError(f"{param.name}: {exc}", error="BAD_ARG", seq=seq) from None
                try:
                    value = param.check(number)
                except ProtocolError as exc:
                    raise ProtocolError(str(exc), error=exc.error, seq=seq) from None
            elif kind == "WORD":
                if not _WORD.fullmatch(text) or len(text) > spec.word_max:
                    raise ProtocolError(f"{text!r}: a name is 1..{spec.word_max} of A-Z a-z 0-9 . _ -", error="BAD_ARG", seq=seq)
                word = text
            else:
                if not _UINT.fullmatch(text) or int(text) > UINT_MAX:
                    raise ProtocolError(f"{text!r} is not a whole number 0..{UINT_MAX}", error="BAD_ARG", seq=seq)
                uints.append(int(text))
        return Request(name, args, seq, param_name, value, word, tuple(uints))

    def request_allowed(self, request: Request, state: str) -> bool:
        """Whether the board accepts the request in `state` (else BAD_STATE), as proto_request_allowed."""
        command = self.commands[request.command]
        if state in command.states:
            return True
        return command.args[-1:] == ("VALUE",) and self.params[request.param].live

    def build_request(self, seq: int | None, command: str, *args: str | float) -> bytes:
        """The request line for command and args, refused with ProtocolError if the board would refuse it.

        Numbers are formatted for their parameter: build_request(7, 'set', 'amp_deg', 30.5); UINT
        arguments are ints: build_request(3, 'read', 'LOG00001.BIN', 0, 4096).
        """
        spec = self.commands.get(command)
        words = []
        param = self.params.get(spec.param) if spec and spec.param else None
        kinds = spec.args if spec else ()
        for i, arg in enumerate(args):
            kind = kinds[i] if i < len(kinds) else None
            if isinstance(arg, str):
                words.append(arg)
                param = self.params.get(arg, param)
            elif kind == "UINT" and isinstance(arg, int) and not isinstance(arg, bool):
                words.append(str(arg))
            elif param is not None:
                words.append(format_value(param, arg))
            else:
                words.append(format(arg, ".7g"))
        text = " ".join([command, *words])
        limit = self.spec.line_max
        if len(text) + (FRAME_OVERHEAD if seq is not None else 0) > limit:
            raise ProtocolError(f"request {text!r} is longer than the {self.spec.name}'s {limit}-byte line", error="TOO_LONG")
        line = encode_request(seq, text)
        self.parse_request(line)
        return line

    # ---- board lines
    def check_identify(self, identify: Identify, params=None) -> None:
        """Refuses a board this host cannot talk to, or whose rig constants differ from params.

        ProtocolVersionError on another protocol version, ProtocolError on another board or (when a
        hil_sim Params is given) a rig constant the board reports that differs from the rig file.
        """
        spec = self.spec
        if identify.proto != spec.version:
            raise ProtocolVersionError(
                f"the {spec.name} speaks protocol version {identify.proto} (firmware {identify.fw}, build "
                f"{identify.build}) but this host speaks version {spec.version}: flash the firmware from this "
                f"checkout or use the matching host software"
            )
        if identify.board != spec.board:
            raise ProtocolError(f"this port has a {identify.board!r}, not a {spec.board!r}")
        if params is not None:
            wrong = [
                f"{name}: {spec.name} {value}, rig file {getattr(params, name)}"
                for name, value in identify.constants.items()
                if hasattr(params, name) and getattr(params, name) != value
            ]
            if wrong:
                raise ProtocolError(f"the {spec.name}'s rig constants differ from the rig file: " + "; ".join(wrong))

    def _decode(self, field: Field, text: str):
        """A field's value from its text, by its spec type."""
        try:
            if field.type in ("str", "board"):
                return text
            if field.type in ("state", "fault"):
                table = self.spec.states if field.type == "state" else self.spec.faults
                if text not in table:
                    raise ValueError(f"unknown {field.type} {text!r}")
                return text
            if field.type == "float":
                return float(text)
            number = int(text)
            if field.type == "state_code":
                return tuple(self.spec.states)[number]
            return number * field.scale if field.scale is not None else number
        except (ValueError, IndexError) as exc:
            raise ProtocolError(f"field {field.name}: cannot read {text!r}: {exc}") from None

    def _decode_ok(self, seq, words: list[str]) -> Reply:
        """'ok COMMAND k=v ... words' with typed fields."""
        if len(words) < 2:
            raise ProtocolError("'ok' without a command name")
        command = words[1]
        message = self.spec.messages.get(command)
        schema = {f.name: f for f in message.fields} if message else {}
        fields, args = {}, []
        for word in words[2:]:
            key, sep, text = word.partition("=")
            if not sep:
                args.append(word)
            elif key in schema:
                fields[key] = self._decode(schema[key], text)
            elif key in self.params:
                fields[key] = _param_value(self.params[key], text)
            else:
                fields[key] = text
        if message:
            missing = [f.name for f in message.fields if f.name not in fields]
            if missing:
                raise ProtocolError(f"'ok {command}' reply lacks {', '.join(missing)}")
        return Reply(seq, True, command, fields, tuple(args), code=0)

    def _decode_async(self, words: list[str]) -> Telemetry | Notice:
        """'KIND v v ...' positional fields by the spec's message."""
        if not words:
            raise ProtocolError("empty asynchronous message")
        message = self.spec.messages.get(words[0])
        if message is None or message.style != "async":
            pairs = [w.partition("=") for w in words[1:]]
            return Notice(words[0], {k: v for k, sep, v in pairs if sep}, tuple(k for k, sep, _ in pairs if not sep))
        if len(words) - 1 != len(message.fields):
            raise ProtocolError(f"'{message.name}' needs {len(message.fields)} fields, got {len(words) - 1}")
        values = {f.host_name: self._decode(f, w) for f, w in zip(message.fields, words[1:])}
        if message.name == "tlm":
            return Telemetry(**values)
        return Notice(message.name, values)

    def parse_line(self, line: bytes) -> Reply | Telemetry | Notice:
        """Decodes one line from the board: a Reply (plain or framed), a Telemetry sample or a Notice.

        ProtocolError for anything else: bad CRC or frame (with `error` set), a line that is no reply,
        a field that does not read as its type.
        """
        seq, payload = parse_frame(line)
        words = [w for w in payload.split(" ") if w]
        if seq == SEQ_ASYNC:
            return self._decode_async(words)
        if words[:1] == ["ok"]:
            return self._decode_ok(seq, words)
        if words[:1] == ["err"]:
            if len(words) < 2 or words[1] not in self.spec.errors:
                raise ProtocolError(f"'err' with an unknown error name: {payload!r}")
            return Reply(
                seq,
                False,
                error=words[1],
                message=payload.split(" ", 2)[2] if len(words) > 2 else "",
                code=self.spec.errors[words[1]].code,
            )
        raise ProtocolError(f"not a {self.spec.name} reply: {payload!r}")


def _param_value(param: Param, text: str) -> float | int:
    """A parameter value from a reply."""
    try:
        return int(text) if param.type == "int" else float(text)
    except ValueError:
        raise ProtocolError(f"parameter {param.name}: cannot read {text!r}") from None


DRIVE = Protocol(SPEC)
LOGGER = Protocol(LOGGER_SPEC)
parse_request = DRIVE.parse_request
request_allowed = DRIVE.request_allowed
build_request = DRIVE.build_request
parse_line = DRIVE.parse_line
check_identify = DRIVE.check_identify
