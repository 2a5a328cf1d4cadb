"""The drive protocol: shared vectors through host/protocol.py and the C++ codec, the generated header, the AVR build."""

import binascii
import dataclasses
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from hil_sim.errors import LandfishError
from hil_sim.params import load_params
from host import protocol, protocol_gen
from host.protocol import (
    COMMANDS,
    LINE_MAX,
    PARAMS,
    PROTO_VERSION,
    REPLY_MAX,
    SPEC,
    Identify,
    LineAssembler,
    Notice,
    ProtocolError,
    ProtocolVersionError,
    Reply,
    SpecError,
    Telemetry,
    build_request,
    check_identify,
    crc16,
    encode_frame,
    encode_request,
    parse_float,
    parse_frame,
    parse_int,
    parse_line,
    parse_request,
    request_allowed,
)

ROOT = Path(__file__).resolve().parents[1]
PROTO_DIR = ROOT / "firmware" / "lib" / "proto"
TEST_CPP = ROOT / "firmware" / "tests_proto" / "test_proto.cpp"
AVR_SMOKE = ROOT / "firmware" / "tests_proto" / "avr_smoke.cpp"
VECTORS = json.loads((ROOT / "firmware" / "protocol" / "vectors.json").read_text())


def _bytes(text: str) -> bytes:
    """A vector string as bytes: one byte per character."""
    return text.encode("latin-1")


def _names(section):
    """pytest ids of a vector section."""
    return [v.get("name", v.get("text")) for v in VECTORS[section]]


# --- vectors through the Python codec ---------------------------------------------------------


@pytest.mark.parametrize("vec", VECTORS["crc"], ids=_names("crc"))
def test_crc_vectors(vec):
    data = _bytes(vec["text"])
    assert crc16(data) == int(vec["crc"], 16) == binascii.crc_hqx(data, 0xFFFF)


def test_undeclared_async_message_is_kept_not_dropped():
    notice = parse_line(encode_frame("!!", "hint mode=fast level=2 extra"))
    assert notice == Notice("hint", {"mode": "fast", "level": "2"}, ("extra",))


def test_warn_message_is_declared():
    notice = parse_line(encode_frame("!!", "warn defaults bad_crc"))
    assert notice.kind == "warn" and notice.fields == {"params": "defaults", "reason": "bad_crc"}


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1


@pytest.mark.parametrize("vec", VECTORS["lines"], ids=_names("lines"))
def test_line_vectors(vec):
    lines = LineAssembler(vec["line_max"]).feed(_bytes(vec["bytes"]))
    expected = [(_bytes(e["text"]), e["framed"], e["event"] == "too_long") for e in vec["events"]]
    assert [(line.data, line.framed, line.overlong) for line in lines] == expected


def test_line_assembler_byte_by_byte_equals_chunks():
    data = b"status\r\n" + b"z" * 100 + b"\n$01 id*ABCD\n\n\nstop\n"
    one = LineAssembler(LINE_MAX)
    by_byte = [line for b in data if (line := one.push(b)) is not None]
    assert by_byte == LineAssembler(LINE_MAX).feed(data)
    assert [line.overlong for line in by_byte] == [False, True, False, False]


def _one_line(vec) -> protocol.Line:
    lines = LineAssembler(LINE_MAX).feed(_bytes(vec["bytes"]))
    assert len(lines) == 1
    return lines[0]


@pytest.mark.parametrize("vec", VECTORS["requests"], ids=_names("requests"))
def test_request_vectors(vec):
    line = _one_line(vec)
    if vec["error"] not in ("OK", "BAD_STATE"):
        with pytest.raises(ProtocolError) as caught:
            parse_request(line.data, line.overlong)
        assert (caught.value.error, caught.value.seq) == (vec["error"], vec["seq"])
    else:
        request = parse_request(line.data, line.overlong)
        assert (request.command, request.seq) == (vec["command"], vec["seq"])
        if vec["state"] is not None:
            assert request_allowed(request, vec["state"]) == (vec["error"] == "OK")
        if vec["error"] == "OK":
            assert request.param == vec["param"]
            assert request.value == (None if vec["value"] is None else pytest.approx(vec["value"], rel=1e-6))
            if request.seq is not None and not re.search(rb"[a-f]", line.data[1:3] + line.data[-4:]):
                assert encode_request(request.seq, line.data[4:-5].decode()) == _bytes(vec["bytes"])
    if "reply" in vec:
        reply = parse_line(_bytes(vec["reply"]))
        assert isinstance(reply, Reply) and not reply.ok
        assert (reply.error, reply.seq) == (vec["error"], vec["seq"])


def _check_message(vec, decoded):
    kind = vec["kind"]
    if kind == "msg":
        message = SPEC.messages[vec["message"]]
        expected = {}
        for field in message.fields:
            if field.type == "board":
                expected[field.host_name] = SPEC.board
            elif field.type == "version":
                expected[field.host_name] = PROTO_VERSION
            else:
                value = vec["fields"][field.name]
                expected[field.host_name] = value * field.scale if field.scale is not None else value
        if message.style == "reply":
            assert isinstance(decoded, Reply) and decoded.ok and decoded.command == message.name
            got = decoded.fields
        elif message.name == "tlm":
            assert isinstance(decoded, Telemetry)
            got = dataclasses.asdict(decoded)
        else:
            assert isinstance(decoded, Notice) and decoded.kind == message.name
            got = decoded.fields
        # The struct holds exact values; the text carries the field's decimals.
        tolerance = {f.host_name: 0.5 * 10.0**-f.decimals if f.type == "float" else 1e-9 for f in message.fields}
        assert got.keys() == expected.keys()
        for key, value in expected.items():
            assert got[key] == (pytest.approx(value, abs=tolerance[key]) if isinstance(value, float) else value), key
    elif kind == "params":
        assert decoded.ok and decoded.command == vec["command"]
        assert decoded.fields == pytest.approx(vec["params"])
        assert all(isinstance(decoded.fields[k], int) == (PARAMS[k].type == "int") for k in vec["params"])
    elif kind == "help":
        assert decoded.ok and decoded.args == tuple(COMMANDS)
    elif kind == "ok":
        assert decoded.ok and decoded.command == vec["command"] and not decoded.fields
    else:
        assert not decoded.ok and (decoded.error, decoded.message) == (vec["error"], vec["message"])


@pytest.mark.parametrize("vec", VECTORS["messages"], ids=_names("messages"))
def test_message_vectors(vec):
    data = _bytes(vec["bytes"])
    decoded = parse_line(data)
    if not isinstance(decoded, (Telemetry, Notice)):
        assert decoded.seq == vec["seq"]
    _check_message(vec, decoded)
    assert len(data) <= REPLY_MAX
    seq, payload = parse_frame(data)
    assert encode_frame(seq, payload) == data


@pytest.mark.parametrize("vec", VECTORS["frames"], ids=_names("frames"))
def test_frame_vectors(vec):
    data = _bytes(vec["bytes"])
    if vec["frame"] != "OK":
        with pytest.raises(ProtocolError) as caught:
            parse_frame(data)
        assert caught.value.error == {"BAD": "BAD_FRAME", "BAD_CRC": "BAD_CRC"}[vec["frame"]]
        assert caught.value.seq == vec["seq"]
        return
    assert parse_frame(data) == (vec["seq"], vec["payload"])
    if vec["decode"] == "error":
        with pytest.raises(ProtocolError):
            parse_line(data)
    else:
        parse_line(data)


@pytest.mark.parametrize("vec", VECTORS["floats"], ids=_names("floats"))
def test_float_vectors(vec):
    if vec["value"] is None:
        with pytest.raises(ValueError):
            parse_float(vec["text"])
    else:
        assert parse_float(vec["text"]) == pytest.approx(vec["value"], rel=1e-6)


@pytest.mark.parametrize("vec", VECTORS["ints"], ids=_names("ints"))
def test_int_vectors(vec):
    if vec["value"] is None:
        with pytest.raises(ValueError):
            parse_int(vec["text"])
    else:
        assert parse_int(vec["text"]) == vec["value"]


@pytest.mark.parametrize("vec", VECTORS["formats"], ids=[v["text"] for v in VECTORS["formats"]])
def test_format_vectors_read_back(vec):
    # The firmware writes these; each reads back to within half a last digit of the float32 value.
    value = float(vec["text"])
    if math.isinf(value):
        assert abs(vec["value"]) >= 2**32 - 256
    else:
        assert value == pytest.approx(protocol._f32(vec["value"]), abs=0.50001 * 10.0 ** -vec["decimals"])


# --- spec, parameters, identify ---------------------------------------------------------------


def test_spec_tables():
    assert protocol.ERRORS[0] == "OK" and protocol.FAULTS[0] == "NONE"
    assert set(protocol.STATES) == {"IDLE", "CALIBRATING", "READY", "RUNNING", "STOPPING", "FAULT"}
    assert set(protocol.FAULTS) == {
        "NONE",
        "ENCODER_DISCONNECTED",
        "STOP_NOT_FOUND_POS",
        "STOP_NOT_FOUND_NEG",
        "SPAN_TOO_SMALL",
        "SPAN_TOO_LARGE",
        "STALL_DURING_RUN",
        "CENTER_NOT_REACHED",
        "TRACKING_ERROR",
        "MOTOR_SEIZED",
    }
    assert list(COMMANDS) == ["help", "id", "status", "get", "set", "save", "calibrate", "run", "stop", "telemetry"]
    assert SPEC.baud == 250000
    assert (PARAMS["amp_deg"].default, PARAMS["amp_deg"].min, PARAMS["amp_deg"].max) == (25, 0, 38)
    assert (PARAMS["freq_hz"].default, PARAMS["freq_hz"].min, PARAMS["freq_hz"].max) == (1.5, 0.05, 2.5)
    assert (PARAMS["ramp_s"].default, PARAMS["freq_max_hz"].default, PARAMS["calib_duty"].default) == (1, 2, 0.25)
    assert (PARAMS["amp_margin_deg"].default, PARAMS["track_err_limit_deg"].default) == (2, 8)
    assert (PARAMS["track_err_time_ms"].default, PARAMS["telemetry_hz"].max) == (300, 200)
    assert issubclass(ProtocolError, LandfishError)


def test_host_dataclasses_match_the_spec():
    assert [f.name for f in dataclasses.fields(Telemetry)] == [f.host_name for f in SPEC.messages["tlm"].fields]
    # Every board's identify reply starts with the four fields Identify names; the rest are its rig constants.
    assert [f.name for f in dataclasses.fields(Identify)] == ["board", "fw", "proto", "build", "constants"]
    for spec in (SPEC, protocol.LOGGER_SPEC):
        assert [f.name for f in spec.messages["id"].fields][:4] == ["board", "fw", "proto", "build"]


def test_every_spec_message_has_a_c_encoder():
    # proto_msg declares and defines proto_out_msg_<name> for every entry of the generated PROTO_MESSAGES.
    header = (PROTO_DIR / "proto_msg.h").read_text()
    assert "PROTO_MESSAGES(PROTO_MSG_DECLARE)" in header
    assert "void proto_out_msg_##name(ProtoOut* out, const ProtoMsg##Pascal* m);" in header
    for spec in (SPEC, protocol.LOGGER_SPEC):
        generated = protocol_gen.header_path(spec).read_text()
        listed = generated.split("#define PROTO_MESSAGES(X) ", 1)[1].split("\n", 1)[0]
        for name in spec.messages:
            keyed = int(spec.messages[name].style == "reply")
            assert f"X({name.upper()}, {protocol_gen._pascal(name)}, {name}, {keyed})" in listed


@pytest.mark.parametrize("text", ["set amp_deg 38.5", "set freq_hz 0", "telemetry 500", "set telemetry_hz -1"])
def test_out_of_range_values_are_refused_before_sending(text):
    command, *args = text.split()
    with pytest.raises(ProtocolError) as caught:
        build_request(3, command, *args)
    assert caught.value.error == "OUT_OF_RANGE"


def test_parameter_checks():
    assert PARAMS["amp_deg"].check(30) == 30.0
    assert PARAMS["track_err_time_ms"].check(250.0) == 250
    for param, value, error in [
        ("amp_deg", 38.01, "OUT_OF_RANGE"),
        ("amp_deg", -0.1, "OUT_OF_RANGE"),
        ("track_err_time_ms", 2.5, "BAD_ARG"),
        ("kp", math.nan, "BAD_ARG"),
        ("kp", math.inf, "BAD_ARG"),
        ("kp", "3", "BAD_ARG"),
        ("kp", True, "BAD_ARG"),
    ]:
        with pytest.raises(ProtocolError) as caught:
            PARAMS[param].check(value)
        assert caught.value.error == error, (param, value)


def test_build_request_formats_and_checks():
    assert build_request(7, "set", "amp_deg", 30.5) == encode_request(7, "set amp_deg 30.5")
    assert build_request(None, "telemetry", 50) == b"telemetry 50\n"
    assert build_request(1, "set", "beta_rad", 1e-5) == encode_request(1, "set beta_rad 1e-05")
    assert build_request(2, "get") == encode_request(2, "get")
    for args, error in [
        (("fly",), "UNKNOWN_COMMAND"),
        (("set", "ampdeg", 3), "UNKNOWN_PARAM"),
        (("set", "amp_deg"), "BAD_ARG"),
        (("set", "track_err_time_ms", 2.5), "BAD_ARG"),
        (("get", "x" * 60), "TOO_LONG"),
    ]:
        with pytest.raises(ProtocolError) as caught:
            build_request(4, *args)
        assert caught.value.error == error, args


def test_encode_refuses_what_a_line_cannot_carry():
    with pytest.raises(ProtocolError):
        encode_request(1, "status\n")
    with pytest.raises(ProtocolError):
        encode_request(256, "status")
    with pytest.raises(ProtocolError):
        encode_request("!!", "status")


def _identify(**changes) -> Identify:
    reply = parse_line(_bytes(next(v for v in VECTORS["messages"] if v["name"] == "id, framed")["bytes"]))
    return dataclasses.replace(Identify.from_reply(reply), **changes)


def test_identify_reply_and_matching_drive():
    ident = _identify()
    assert (ident.board, ident.proto, ident.motor_counts_per_rev) == ("redboard_drive", PROTO_VERSION, 3200)
    check_identify(ident, load_params())


def test_mismatched_protocol_version_is_refused_clearly():
    with pytest.raises(ProtocolVersionError, match=rf"protocol version {PROTO_VERSION + 1} .*speaks version {PROTO_VERSION}"):
        check_identify(_identify(proto=PROTO_VERSION + 1))


def test_other_board_or_rig_is_refused():
    with pytest.raises(ProtocolError, match="not a 'redboard_drive'"):
        check_identify(_identify(board="mega_logger"))
    with pytest.raises(ProtocolError, match="gear_tail_teeth: drive 95, rig file 96"):
        check_identify(_identify(), load_params().replace(gear_tail_teeth=96))
    with pytest.raises(ProtocolError):
        Identify.from_reply(parse_line(b"ok status state=IDLE fault=NONE t_ms=0 phi_deg=0 phi_ref_deg=0 duty=0 span_deg=0"))


def test_broken_spec_is_refused(tmp_path):
    common_path = protocol.SPEC_DIR / "common_protocol.toml"
    files = {
        "drive": protocol.SPEC_PATH.read_text(),
        "common": common_path.read_text(),
        "logger": protocol.LOGGER_SPEC_PATH.read_text(),
    }
    cases = [
        ("drive", "default = 25.0", "default = 40.0"),
        ("common", 'code = 2\nname = "BAD_FRAME"', 'code = 7\nname = "BAD_FRAME"'),
        ("drive", 'states = ["READY"]', 'states = ["READY", "NAPPING"]'),
        ("drive", 'type = "u32"', 'type = "u64"'),
        ("logger", 'args = ["WORD", "UINT", "UINT"]', 'args = ["UINT", "WORD"]'),
        ("logger", "word_max = 15", "word_max = 0"),
        ("logger", 'labels = ["FILE", "OFFSET", "LENGTH"]', 'labels = ["FILE", "OFFSET"]'),
        ("logger", 'labels = ["FILE"]', 'labels = ["file"]'),
        ("logger", 'code = 11\nname = "NO_CARD"', 'code = 12\nname = "NO_CARD"'),
    ]
    for which, old, new in cases:
        assert old in files[which], (which, old)
        texts = dict(files, **{which: files[which].replace(old, new, 1)})
        (tmp_path / "common_protocol.toml").write_text(texts["common"])
        board = "logger" if which == "logger" else "drive"
        path = tmp_path / f"{board}.toml"
        path.write_text(texts[board])
        with pytest.raises(SpecError):
            protocol.load_spec(path)


# --- sizes and bandwidth ----------------------------------------------------------------------


def test_longest_get_reply_fits_reply_max():
    # Widest value of each parameter: sign, integer digits of its largest magnitude, '.' and the decimals.
    def width(p):
        digits = len(str(int(max(abs(p.min), abs(p.max)))))
        return (p.min < 0) + digits + (0 if p.type == "int" else 1 + SPEC.float_decimals)

    longest = len("$SS ok get") + sum(2 + len(p.name) + width(p) for p in PARAMS.values()) + len("*CCCC\n")
    assert longest <= REPLY_MAX


def test_telemetry_fits_the_link_at_200_hz():
    widest = max(len(_bytes(v["bytes"])) for v in VECTORS["messages"] if v.get("message") == "tlm")
    bytes_per_s = widest * int(PARAMS["telemetry_hz"].max)
    assert bytes_per_s < 0.5 * SPEC.baud / 10
    doc = protocol_gen.DOC_PATH.read_text()
    assert f"{widest} bytes" in doc and f"{bytes_per_s:,} bytes/s" in doc


# --- generated files --------------------------------------------------------------------------


def test_generated_header_is_fresh():
    text = protocol_gen.HEADER_PATH.read_text()
    assert text.splitlines()[0].startswith("// GENERATED by host/protocol_gen.py")
    assert "do not edit" in text.splitlines()[0]
    assert text == protocol_gen.generate_header(), "run: python -m host.protocol_gen"


def test_doc_tables_are_fresh():
    doc = protocol_gen.DOC_PATH.read_text()
    assert doc == protocol_gen.update_doc(doc, protocol_gen.generate_doc_tables()), "run: python -m host.protocol_gen"
    assert protocol_gen.main(["--check"]) == 0


def test_doc_examples_carry_valid_crcs():
    doc = protocol_gen.DOC_PATH.read_text()
    frames = re.findall(r"^    (\$(?:[0-9A-F]{2}|!!|\?\?) .*?\*[0-9A-F]{4})(?=\s|$)", doc, re.M)
    assert len(frames) >= 15
    for frame in frames:
        seq, payload = parse_frame(frame.encode())  # the CRC checks
        if seq == "!!" or payload.split(" ")[0] in ("ok", "err"):
            parse_line(frame.encode())  # and a drive line decodes


def test_doc_names_every_code():
    doc = protocol_gen.DOC_PATH.read_text()
    names = [*COMMANDS, *protocol.ERRORS, *protocol.FAULTS, *protocol.STATES, *PARAMS]
    assert [n for n in names if f"`{n}" not in doc] == []


# --- the C++ codec ----------------------------------------------------------------------------


def _c_string(text: str) -> str:
    """A C string literal of the bytes of text (octal escapes, no trigraphs)."""
    out = []
    for ch in text:
        code = ord(ch)
        if ch in '"\\?' or not 0x20 <= code <= 0x7E:
            out.append(f"\\{code:03o}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _c_seq(seq) -> str:
    return {None: "PROTO_SEQ_PLAIN", "!!": "PROTO_SEQ_ASYNC", "??": "PROTO_SEQ_UNKNOWN"}.get(seq, str(seq))


def _c_float(value) -> str:
    return f"{float(value)!r}f"


def _c_field(field, value) -> str:
    if field.type == "str":
        return _c_string(value)
    if field.type in ("state", "state_code"):
        return f"PROTO_STATE_{value}"
    if field.type == "fault":
        return f"PROTO_FAULT_{value}"
    if field.type == "float":
        return _c_float(value)
    return f"static_cast<{protocol_gen.C_TYPES[field.type]}>({value}LL)"


def _c_build(i: int, vec) -> str:
    """A function writing the payload of message vector i through the encoders."""
    body = []
    kind = vec["kind"]
    if kind == "msg":
        message = SPEC.messages[vec["message"]]
        struct = f"ProtoMsg{protocol_gen._pascal(message.name)}"
        body.append(f"{struct} m;")
        body.append("memset(&m, 0, sizeof m);")
        body += [f"m.{f.name} = {_c_field(f, vec['fields'][f.name])};" for f in message.fields if f.type in protocol_gen.C_TYPES]
        body.append(f"proto_out_msg_{message.name}(o, &m);")
    elif kind == "params":
        body.append(f"proto_out_ok(o, PROTO_CMD_{vec['command'].upper()});")
        body += [f"proto_out_param(o, PROTO_PARAM_{k.upper()}, {_c_float(v)});" for k, v in vec["params"].items()]
    elif kind == "help":
        body.append("proto_out_help(o);")
    elif kind == "ok":
        body.append(f"proto_out_ok(o, PROTO_CMD_{vec['command'].upper()});")
    else:
        body.append(f"proto_out_error(o, PROTO_ERR_{vec['error']}, {_c_string(vec['message'])});")
    return f"static void vec_build_{i}(ProtoOut* o) {{\n    " + "\n    ".join(body) + "\n}"


def write_vectors_header(path: Path) -> None:
    """Writes the vectors as the C tables firmware/tests_proto/test_proto.cpp reads."""
    out = ["// Written by tests/test_protocol.py from firmware/protocol/vectors.json for one test run.", ""]

    def s(text):
        return f"{_c_string(text)}, {len(_bytes(text))}"

    out.append("static const VecCrc VEC_CRC[] = {")
    out += [f"    {{{s(v['text'])}, 0x{v['crc']}}}," for v in VECTORS["crc"]]
    out.append("};")
    for i, v in enumerate(VECTORS["lines"]):
        out.append(f"static const VecEvent VEC_LINE_EVENTS_{i}[] = {{")
        out += [
            f"    {{{'PROTO_LINE_TOO_LONG' if e['event'] == 'too_long' else 'PROTO_LINE_READY'}, {s(e['text'])}, "
            f"{'true' if e['framed'] else 'false'}}},"
            for e in v["events"]
        ]
        out.append("};")
    out.append("static const VecLine VEC_LINES[] = {")
    out += [
        f"    {{{_c_string(v['name'])}, {s(v['bytes'])}, {v['line_max']}, VEC_LINE_EVENTS_{i}, {len(v['events'])}}},"
        for i, v in enumerate(VECTORS["lines"])
    ]
    out.append("};")
    out.append("static const VecRequest VEC_REQUESTS[] = {")
    for v in VECTORS["requests"]:
        cmd = f"PROTO_CMD_{v['command'].upper()}" if v.get("command") else "PROTO_CMD_NONE"
        param = f"PROTO_PARAM_{v['param'].upper()}" if v.get("param") else "PROTO_PARAM_NONE"
        value = v.get("value")
        state = f"PROTO_STATE_{v['state']}" if v.get("state") else "-1"
        out.append(
            f"    {{{_c_string(v['name'])}, {s(v['bytes'])}, PROTO_ERR_{v['error']}, {_c_seq(v['seq'])}, {cmd}, {param}, "
            f"{'false' if value is None else 'true'}, {_c_float(value or 0)}, {state}, {s(v.get('reply', ''))}}},"
        )
    out.append("};")
    out += [_c_build(i, v) for i, v in enumerate(VECTORS["messages"])]
    out.append("static const VecMessage VEC_MESSAGES[] = {")
    out += [
        f"    {{{_c_string(v['name'])}, {_c_seq(v['seq'])}, vec_build_{i}, {s(v['bytes'])}}},"
        for i, v in enumerate(VECTORS["messages"])
    ]
    out.append("};")
    out.append("static const VecFrame VEC_FRAMES[] = {")
    results = {"OK": "PROTO_FRAME_OK", "BAD": "PROTO_FRAME_BAD", "BAD_CRC": "PROTO_FRAME_BAD_CRC"}
    out += [
        f"    {{{_c_string(v['name'])}, {s(v['bytes'])}, {results[v['frame']]}, {_c_seq(v['seq'])}, {s(v['payload'] or '')}}},"
        for v in VECTORS["frames"]
    ]
    out.append("};")
    out.append("static const VecFloat VEC_FLOATS[] = {")
    out += [
        f"    {{{_c_string(v['text'])}, {'false' if v['value'] is None else 'true'}, {_c_float(v['value'] or 0)}}},"
        for v in VECTORS["floats"]
    ]
    out.append("};")
    out.append("static const VecInt VEC_INTS[] = {")
    out += [
        f"    {{{_c_string(v['text'])}, {'false' if v['value'] is None else 'true'}, static_cast<int32_t>({v['value'] or 0}LL)}},"
        for v in VECTORS["ints"]
    ]
    out.append("};")
    out.append("static const VecFormat VEC_FORMATS[] = {")
    out += [f"    {{{_c_float(v['value'])}, {v['decimals']}, {_c_string(v['text'])}}}," for v in VECTORS["formats"]]
    out.append("};")
    path.write_text("\n".join(out) + "\n")


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    result = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert result.returncode == 0, f"{' '.join(map(str, cmd))}\n{result.stdout}\n{result.stderr}"
    return result


CPP_FLAGS = ["-std=c++11", "-Wall", "-Wextra", "-Werror"]


@pytest.fixture(scope="module")
def cpp_tests(tmp_path_factory):
    """The C++ codec and its doctest suite, built on the host against the vectors."""
    if shutil.which("g++") is None or not Path("/usr/include/doctest/doctest.h").exists():
        pytest.fail("missing toolchain (run tools/setup_debian.sh): needs g++ and doctest (Debian: g++ doctest-dev)")
    build = tmp_path_factory.mktemp("proto_cpp")
    write_vectors_header(build / "proto_vectors.h")
    exe = build / "test_proto"
    sanitize = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    _run(
        [
            "g++",
            *CPP_FLAGS,
            "-O1",
            "-g",
            *sanitize,
            f"-I{PROTO_DIR}",
            f"-I{build}",
            str(TEST_CPP),
            *map(str, sorted(PROTO_DIR.glob("*.cpp"))),
            "-o",
            str(exe),
        ]
    )
    return exe


def test_cpp_codec_passes_the_shared_vectors(cpp_tests):
    result = _run([str(cpp_tests)])
    assert "Status: SUCCESS" in result.stdout


@pytest.mark.parametrize("vec", VECTORS["logger_requests"], ids=_names("logger_requests"))
def test_logger_request_vectors(vec):
    line = _bytes(vec["bytes"])
    if vec["error"] != "OK":
        with pytest.raises(ProtocolError) as excinfo:
            protocol.LOGGER.parse_request(line)
        assert excinfo.value.error == vec["error"]
        if "reply" in vec:  # the board's words, as the host reads them; a usage is the spec's
            reply = protocol.LOGGER.parse_line(_bytes(vec["reply"]))
            assert isinstance(reply, Reply) and not reply.ok and reply.error == vec["error"]
            if reply.message.startswith("usage: "):
                assert reply.message == f"usage: {protocol.LOGGER.commands[vec['command']].usage}"
        return
    request = protocol.LOGGER.parse_request(line)
    assert (request.command, request.word, list(request.uints)) == (vec["command"], vec["word"], vec["uints"])


def test_logger_requests_build_and_read_back():
    line = protocol.LOGGER.build_request(9, "read", "LOG00012.BIN", 4096, 4096)
    assert line == protocol.encode_frame(9, "read LOG00012.BIN 4096 4096")
    assert protocol.LOGGER.parse_request(line).uints == (4096, 4096)
    with pytest.raises(ProtocolError, match="1..15"):
        protocol.LOGGER.build_request(1, "start", "x" * 16)
    with pytest.raises(ProtocolError) as excinfo:
        protocol.LOGGER.build_request(1, "calibrate")  # a drive command
    assert excinfo.value.error == "UNKNOWN_COMMAND"


def _write_logger_vectors_header(path: Path) -> None:
    out = [
        "// Written by tests/test_protocol.py from firmware/protocol/vectors.json for one test run.",
        "static const VecLoggerRequest VEC_LOGGER_REQUESTS[] = {",
    ]
    for v in VECTORS["logger_requests"]:
        cmd = f"PROTO_CMD_{v['command'].upper()}" if v.get("command") else "PROTO_CMD_NONE"
        word = _c_string(v["word"]) if v.get("word") else "NULL"
        uints = (v["uints"] + [0, 0])[:2]
        reply = _c_string(v["reply"]) if v.get("reply") else "NULL"
        out.append(
            f"    {{{_c_string(v['name'])}, {_c_string(v['bytes'])}, {len(_bytes(v['bytes']))}, PROTO_ERR_{v['error']}, "
            f"{cmd}, {word}, {len(v['uints'])}, {{{uints[0]}u, {uints[1]}u}}, {reply}}},"
        )
    out.append("};")
    path.write_text("\n".join(out) + "\n")


def test_cpp_codec_built_for_the_logger_passes_its_vectors(tmp_path):
    if shutil.which("g++") is None:
        pytest.fail("missing toolchain (run tools/setup_debian.sh): needs g++")
    _write_logger_vectors_header(tmp_path / "logger_vectors.h")
    exe = tmp_path / "test_logger_requests"
    _run(
        [
            "g++",
            *CPP_FLAGS,
            "-O1",
            "-g",
            "-fsanitize=address,undefined",
            "-fno-sanitize-recover=all",
            "-DPROTO_SPEC_LOGGER",
            f"-I{PROTO_DIR}",
            f"-I{tmp_path}",
            str(TEST_CPP.with_name("test_logger_requests.cpp")),
            *map(str, sorted(PROTO_DIR.glob("*.cpp"))),
            "-o",
            str(exe),
        ]
    )
    result = _run([str(exe)])
    assert "Status: SUCCESS" in result.stdout


def test_vectors_header_escapes_bytes(tmp_path):
    assert _c_string('a"\\?\x00\xff\n') == '"a\\042\\134\\077\\000\\377\\012"'


@pytest.mark.parametrize("mcu, spec_flags", [("atmega328p", []), ("atmega2560", []), ("atmega2560", ["-DPROTO_SPEC_LOGGER"])])
def test_codec_builds_for_the_avr_and_keeps_tables_in_flash(mcu, spec_flags, tmp_path):
    if shutil.which("avr-g++") is None:
        pytest.fail("missing toolchain (run tools/setup_debian.sh): needs avr-g++ (Debian: gcc-avr avr-libc)")
    ram = {}
    for source in sorted(PROTO_DIR.glob("*.cpp")):
        obj = tmp_path / (source.stem + ".o")
        _run(
            [
                "avr-g++",
                f"-mmcu={mcu}",
                "-Os",
                "-std=gnu++11",
                "-Wall",
                "-Wextra",
                "-Werror",
                *spec_flags,
                "-c",
                str(source),
                "-o",
                str(obj),
            ]
        )
        sizes = _run(["avr-size", "-A", str(obj)]).stdout
        # On the AVR .data, .bss and .rodata all take RAM; flash tables are in .progmem.*.
        ram[source.name] = sum(int(m.group(2)) for m in re.finditer(r"^(\.data|\.bss|\.rodata\S*)\s+(\d+)", sizes, re.M))
    assert sum(ram.values()) <= 32, f"RAM used by the codec's constants: {ram}"


def _vector_bytes(section: str, name: str) -> str:
    vec = next(v for v in VECTORS[section] if v["name"] == name)
    return vec["reply"] if section == "requests" else vec["bytes"]


def test_codec_on_the_emulated_atmega328p(tmp_path):
    # The flash tables are read with lpm only on the chip: run the real instructions under simavr.
    if shutil.which("avr-g++") is None or shutil.which("simavr") is None:
        pytest.fail("missing toolchain (run tools/setup_debian.sh): needs avr-g++ and simavr (Debian: gcc-avr avr-libc simavr)")
    elf = tmp_path / "avr_smoke.elf"
    _run(
        [
            "avr-g++",
            "-mmcu=atmega328p",
            "-Os",
            "-std=gnu++11",
            "-Wall",
            "-Wextra",
            "-Werror",
            f"-I{PROTO_DIR}",
            str(AVR_SMOKE),
            *map(str, sorted(PROTO_DIR.glob("*.cpp"))),
            "-o",
            str(elf),
        ]
    )
    result = subprocess.run(
        ["simavr", "-m", "atmega328p", "-f", "16000000", str(elf)], capture_output=True, text=True, timeout=60
    )
    # simavr prints each UART line in colour, with the newline shown as '.'.
    uart = [
        line.rstrip(".")
        for line in re.sub(r"\x1b\[[0-9;]*m", "", result.stdout + result.stderr).splitlines()
        if line.endswith(".")
    ]
    expected = [
        _vector_bytes("messages", "help"),
        _vector_bytes("requests", "above max"),
        _vector_bytes("requests", "bad CRC"),
        _vector_bytes("messages", "state change to FAULT (fault notice)"),
        _vector_bytes("messages", "telemetry"),
    ]
    assert uart == [e.rstrip("\n") for e in expected]
