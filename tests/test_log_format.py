"""The log format end to end: logs written by the firmware's own encoder (tools/logfmt_tool over firmware/lib/logfmt),
read back by host.logs. Every field round-trips exactly; damaged files (truncated, corrupted, shifted, shuffled,
random) give a report or a LogFormatError, never anything else, and every intact block is recovered."""

from __future__ import annotations

import binascii
import shutil
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from host.logs import LogFormatError, parse_log, read_log
from host.logs.export import export, table
from host.logs.format import BLOCK_SIZE, HEAD, HEAD_SIZE, MAGIC, PAYLOAD_SIZE, SPARSE_MAGICS, check_block
from host.logs.header import evaluate, parse_header

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # for tools/
from tools.logfmt_tool import sample_logs  # noqa: E402

DATA = ROOT / "tests" / "data"
# derandomize: the same examples on every run, so CI never flakes on a 1-in-65,536 case
HYPOTHESIS = settings(
    max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="session")
def tool(tmp_path_factory):
    assert shutil.which("g++") is not None, "g++ is not installed: run tools/setup_debian.sh"
    return sample_logs.build(tmp_path_factory.mktemp("logfmt_tool"))


def write(tool, script: str, tmp_path: Path, name: str = "log.bin") -> tuple[bytes, dict]:
    out = tmp_path / name
    printed = sample_logs.write(tool, script, out)
    return out.read_bytes(), printed


HEADER_LINES = [
    "log_id 0x00c0ffee",
    "board mega_logger",
    "fw 0.1.0",
    "build test",
    "rtc 2026 12 15 13 26 0 1",
    "rate_hz 500",
    "imu_decimation 5",
    "cal wheel_fl_sign -1",
    "cal joint_zero_raw 2047",
    "cal accel_range_g 16",
    "cal gyro_range_dps 245",
    "cal mag_range_gauss 12",
    "cal wheel_counts_per_rev 20000",
    "meta trial_id=T07",
    "meta amp_deg=25",
    "meta freq_hz=1.5",
    "meta phase_rad=0.5",
    "meta operator=Ada Lovelace",
]


def random_records(rng, n_enc: int, t0: int) -> dict[str, np.ndarray]:
    """Records at the ends of every type's range; the clock starts near 2^32 so that it wraps."""
    t = (t0 + 2000 * np.arange(n_enc, dtype=np.int64) + rng.integers(0, 50, n_enc)) % 2**32
    n_imu = n_enc // 5
    ti = t[::5][:n_imu]
    i32 = np.iinfo(np.int32)

    def ends(lo, hi, n):
        v = rng.integers(lo, hi, n, endpoint=True)
        v[:2] = [lo, hi]
        return v

    enc = np.column_stack(
        [
            t,
            ends(i32.min, i32.max, n_enc),
            ends(i32.min, i32.max, n_enc),
            ends(i32.min, i32.max, n_enc),
            ends(0, 4095, n_enc),
            ends(0, 255, n_enc),
        ]
    )
    imu = {
        name: np.column_stack([(ti + off) % 2**32, *(ends(-32768, 32767, n_imu) for _ in range(9)), ends(0, 255, n_imu)])
        for name, off in (("imu_head", 300), ("imu_tail", 800))
    }
    n_ev = max(2, n_enc // 40)
    ev = np.column_stack(
        [
            (t[:: max(1, n_enc // n_ev)][:n_ev] + 1000) % 2**32,
            ends(0, 255, n_ev),
            ends(0, 255, n_ev),
            ends(i32.min, i32.max, n_ev),
        ]
    )
    return {"enc": enc, **imu, "event": ev}


def script_for(records: dict[str, np.ndarray], t0: int, close: bool = True) -> str:
    """Records interleaved by time, as the logger appends them."""
    rows = [(int(r[0]) if r[0] >= t0 else int(r[0]) + 2**32, name, r) for name, arr in records.items() for r in arr]
    rows.sort(key=lambda x: x[0])
    lines = [*HEADER_LINES, f"t0_us {t0}"]
    lines += [f"{name} " + " ".join(str(int(v)) for v in r) for _, name, r in rows]
    if close:
        lines.append("close 0")
    return "\n".join(lines) + "\n"


FIELDS = {
    "enc": ["t_us", "wheel_fl_counts", "wheel_fr_counts", "wheel_r_counts", "joint_raw", "flags"],
    "imu_head": ["t_us", *(f"{q}_{a}_raw" for q in ("accel", "gyro", "mag") for a in "xyz"), "flags"],
    "event": ["t_us", "kind", "code", "value"],
}
FIELDS["imu_tail"] = FIELDS["imu_head"]


def test_every_field_round_trips_exactly(tool, tmp_path):
    rng = np.random.default_rng(7)
    t0 = 2**32 - 3_000_000  # wraps 3 s in
    records = random_records(rng, 4000, t0)
    data, printed = write(tool, script_for(records, t0), tmp_path)
    log = parse_log(data)
    for name, arr in records.items():
        s = log[name]
        assert len(s) == len(arr)
        for k, field in enumerate(FIELDS[name]):
            np.testing.assert_array_equal(s.raw[field], arr[:, k], err_msg=f"{name}.{field}")
    enc = log["enc"].si
    t = records["enc"][:, 0]
    t_unwrapped = np.where(t >= t0, t, t + 2**32)
    np.testing.assert_allclose(enc["t_s"], (t_unwrapped - t0) * 1e-6, rtol=0, atol=1e-12)
    assert enc["t_s"][-1] > 7.9  # past the wrap
    np.testing.assert_allclose(enc["wheel_fl_rad"], -records["enc"][:, 1] * 2 * np.pi / 20000, rtol=1e-15)
    np.testing.assert_allclose(enc["wheel_fr_rad"], records["enc"][:, 2] * 2 * np.pi / 20000, rtol=1e-15)
    d = (records["enc"][:, 4] - 2047 + 2048) % 4096 - 2048
    np.testing.assert_allclose(enc["phi_rad"], d * 2 * np.pi / 4096, rtol=0, atol=1e-15)
    assert np.abs(enc["phi_rad"]).max() <= np.pi
    imu = log["imu_tail"].si
    np.testing.assert_allclose(imu["accel_y_m_s2"], records["imu_tail"][:, 2] * 0.732 * 0.00980665, rtol=1e-15)
    np.testing.assert_allclose(imu["gyro_z_rad_s"], records["imu_tail"][:, 6] * 8.75e-3 * np.pi / 180, rtol=1e-14)
    np.testing.assert_allclose(imu["mag_x_tesla"], records["imu_tail"][:, 7] * 0.43e-7, rtol=1e-14)
    bits = log["enc"].bits
    np.testing.assert_array_equal(bits["run"], records["enc"][:, 5] & 1 == 1)
    np.testing.assert_array_equal(bits["joint_magnet_bad"], records["enc"][:, 5] & 4 == 4)
    np.testing.assert_array_equal(log["imu_head"].bits["read_err"], records["imu_head"][:, 10] & 4 == 4)
    assert [e.value for e in log.events] == records["event"][:, 3].tolist()

    r = log.report
    assert r.clean and r.checksum == "ok" and r.has_trailer and r.end_reason == "stop"
    assert r.trailer_records == sum(len(a) for a in records.values())
    assert r.file_crc32 == printed["crc32"] == zlib.crc32(data[: printed["blocks"] * BLOCK_SIZE])
    assert len(data) == (printed["blocks"] + 1) * BLOCK_SIZE
    assert r.verified_through_seq == printed["blocks"]
    assert r.duration_s == pytest.approx((t_unwrapped[-1] + 1000 - t0) * 1e-6, abs=0.01)


def test_header_round_trips(tool, tmp_path):
    data, printed = write(tool, "\n".join([*HEADER_LINES, "t0_us 123", "enc 200 1 2 3 4 5", "close 2"]) + "\n", tmp_path)
    log = parse_log(data)
    h = log.header
    assert (h.board, h.fw, h.build, h.log_id, h.t0_us, h.rate_hz, h.imu_decimation) == (
        "mega_logger",
        "0.1.0",
        "test",
        0xC0FFEE,
        123,
        500.0,
        5,
    )
    assert h.rtc.isoformat() == "2026-12-15T13:26:00"
    assert h.header_blocks == printed["header_blocks"] == log.report.header_blocks
    assert (h.trial_id, h.amp_deg, h.freq_hz, h.phase_rad) == ("T07", 25.0, 1.5, 0.5)
    assert h.meta["operator"] == "Ada Lovelace"
    assert h.cal["wheel_fl_sign"] == "-1" and h.cal["accel_lsb_mg"] == "0.732" and h.cal["gyro_lsb_mdps"] == "8.75"
    assert h.cal["wheel_diameter_um"] == "70000"
    assert list(h.streams) == ["enc", "imu_head", "imu_tail", "event"]
    joint = h.streams["enc"].fields[4]
    assert (joint.name, joint.type, joint.unit, joint.si_name, joint.si_unit, joint.mod) == (
        "joint_raw",
        "u16",
        "raw",
        "phi_rad",
        "rad",
        4096,
    )
    assert log.report.end_reason == "card_error"
    assert log["enc"].si["t_s"][0] == pytest.approx(77e-6)
    assert not h.problems


def test_drops_power_cut_and_a_flushed_block(tool, tmp_path):
    lines = [*HEADER_LINES, "t0_us 0"]
    lines += [f"enc {5000 * i} {i} 0 0 0 0" for i in range(30)]
    lines += ["flush", "drop 7"]
    lines += [f"enc {5000 * i} {i} 0 0 0 0" for i in range(37, 100)]  # the last block is never finished
    data, printed = write(tool, "\n".join(lines) + "\n", tmp_path)
    log = parse_log(data)
    r = log.report
    assert not r.has_trailer and r.checksum == "no_trailer" and not r.checksum_ok and not r.clean
    assert r.verified_through_seq == len(data) // BLOCK_SIZE - 1 and r.torn_tail_bytes == 0
    assert r.dropped_records == 7 and r.drops == [(printed["header_blocks"] + 2, pytest.approx(0.185), 7)]
    fl = log["enc"].raw["wheel_fl_counts"]
    assert fl[:30].tolist() == list(range(30)) and fl[30] == 37  # flushed at 30, then 7 lost
    assert len(fl) == 30 + 23 * (len(data) // BLOCK_SIZE - printed["header_blocks"] - 2)  # only finished blocks


def test_shared_block_vector():
    """The C++ test's vector (firmware/tests/test_logfmt/test_logfmt_block.cpp), built here from the spec alone."""
    head = b"LFLG" + bytes([ord("D"), 1]) + struct.pack("<HIIIIIHH", 20, 0x01020304, 5, 0xDEADBEEF, 123456, 3, 1, 0)
    record = bytes([1]) + struct.pack("<IiiiHB", 123456, -20480, 0, 0, 4095, 1)
    block = (head + record).ljust(510, b"\0")
    crc = binascii.crc_hqx(block, 0xFFFF)
    assert crc == 0xFCCD
    block += struct.pack("<H", crc)
    assert zlib.crc32(block, 0xDEADBEEF) == 0x372905CF
    parsed, why = check_block(block, 0)
    assert why == "" and (parsed.seq, parsed.word_a, parsed.word_b, parsed.count) == (5, 123456, 3, 1)


def test_expressions():
    names = {"cpr": 20480.0, "sign": -1.0}
    assert evaluate("sign*2*pi/cpr", names) == -2 * np.pi / 20480
    assert evaluate("1e-6", names) == 1e-6
    for bad in ("cpr/0", "2*nope", "2**3", "", "1e999", "import os"):
        with pytest.raises(ValueError):
            evaluate(bad, names)


# --- the golden sample --------------------------------------------------------------------------------------


def golden_records() -> dict[str, list[list[int]]]:
    out: dict[str, list[list[int]]] = {"enc": [], "imu_head": [], "imu_tail": [], "event": []}
    for line in (DATA / "log_small.txt").read_text().splitlines():
        words = line.split()
        if words and words[0] in out:
            out[words[0]].append([int(w) for w in words[1:]])
    return out


def test_golden_sample_parses_to_its_script():
    log = read_log(DATA / "log_small.bin")
    expected = golden_records()
    for name, rows in expected.items():
        for k, field in enumerate(FIELDS[name]):
            assert log[name].raw[field].tolist() == [r[k] for r in rows], f"{name}.{field}"
    enc = log["enc"]
    ticks = np.array([i for i in range(60) if not 35 <= i <= 37])
    np.testing.assert_allclose(enc.si["t_s"], 0.005 * ticks, atol=1e-12)  # across the u32 wrap at 0.1 s
    np.testing.assert_allclose(enc.si["phi_rad"], 13 * ticks * 2 * np.pi / 4096, atol=1e-15)  # across 4095 -> 0
    np.testing.assert_allclose(enc.si["wheel_fr_rad"], 40 * ticks * 2 * np.pi / 20480, rtol=1e-15)
    np.testing.assert_allclose(log["imu_head"].si["accel_z_m_s2"], 9.8070, atol=1e-3)  # 1 g at the 4 g range
    assert [(e.kind, e.code, e.value) for e in log.events] == [
        ("run_edge", "none", 1),
        ("error", "sample_late", 812),
        ("mark", "none", 40),
        ("run_edge", "none", 0),
    ]
    assert log.events[0].t_s == pytest.approx(0.051234)
    r = log.report
    assert r.clean and r.dropped_records == 5 and r.drops == [(10, pytest.approx(0.19), 5)]
    assert log.header.meta["note"] == "written by tools/logfmt_tool/sample_logs.py golden"


def test_the_spec_shows_the_golden_header_as_it_is():
    doc = (ROOT / "docs" / "log-format.md").read_text()
    shown = doc.split("<!-- BEGIN header of tests/data/log_small.bin")[1].split("-->\n", 1)[1].split("<!-- END header")[0]
    text = "".join(line[4:] + "\n" for line in shown.rstrip("\n").split("\n"))
    assert text == read_log(DATA / "log_small.bin").header.text, "docs/log-format.md shows a stale header"


def test_golden_sample_regenerates_identically(tmp_path):
    script, log = sample_logs.golden(tmp_path)
    assert script.read_text() == (DATA / "log_small.txt").read_text(), "stale: run sample_logs.py golden"
    assert log.read_bytes() == (DATA / "log_small.bin").read_bytes(), "stale: run sample_logs.py golden"


def test_export_csv_and_parquet(tmp_path):
    import pyarrow.parquet as pq

    from host.tables import read_csv_rows

    log = read_log(DATA / "log_small.bin")
    rows = read_csv_rows(export(log, tmp_path / "all.csv"))
    assert len(rows) == sum(log.report.records.values())
    assert [r["stream"] for r in rows[:3]] == ["enc", "imu_head", "imu_tail"]
    first_enc = next(r for r in rows if r["stream"] == "enc")
    assert first_enc["enc.wheel_r_counts"] == str(2**31 - 1) and first_enc["imu_head.accel_x_raw"] == ""
    enc_rows = read_csv_rows(export(log, tmp_path / "enc.csv", "enc"))
    assert [int(r["joint_raw"]) for r in enc_rows] == log["enc"].raw["joint_raw"].tolist()
    assert [float(r["phi_rad"]) for r in enc_rows] == log["enc"].si["phi_rad"].tolist()  # every digit kept
    assert enc_rows[11]["run"] == "true"
    tab = pq.read_table(export(log, tmp_path / "all.parquet"))
    assert tab.num_rows == len(rows)
    assert str(tab.schema.field("enc.wheel_fl_counts").type) == "int32"
    assert tab.column("enc.wheel_fl_counts").null_count == tab.num_rows - len(log["enc"])
    assert tab.schema.metadata[b"landfish.header"].decode() == log.header.text
    one = pq.read_table(export(log, tmp_path / "event.parquet", "event")).to_pydict()
    assert one["code_name"] == ["none", "sample_late", "none", "none"]
    assert list(table(log, "enc")) == list(log["enc"].columns())


# --- damaged files ------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def base(tool, tmp_path_factory):
    """A clean log with unique ids in each record, and which seq holds which ids."""
    rng = np.random.default_rng(3)
    t0 = 1_000_000
    records = random_records(rng, 400, t0)
    records["enc"][:, 1] = np.arange(len(records["enc"]))
    for k, name in enumerate(("imu_head", "imu_tail")):
        records[name][:, 1] = 10_000 * (k + 1) + np.arange(len(records[name]))
    records["event"][:, 3] = 100_000 + np.arange(len(records["event"]))
    data, printed = write(tool, script_for(records, t0), tmp_path_factory.mktemp("base"))
    log = parse_log(data)
    assert log.report.clean
    ids = {}
    for name, s in log.streams.items():
        field = {"enc": "wheel_fl_counts", "event": "value"}.get(name, "accel_x_raw")
        for seq, v in zip(s.block_seq, s.raw[field]):
            ids.setdefault(int(seq), set()).add((name, int(v)))
    return {"data": data, "ids": ids, "header_blocks": printed["header_blocks"], "blocks": len(data) // BLOCK_SIZE}


def recovered(log) -> set:
    out = set()
    for name, s in log.streams.items():
        field = {"enc": "wheel_fl_counts", "event": "value"}.get(name, "accel_x_raw")
        out |= {(name, int(v)) for v in s.raw[field]}
    return out


def ids_of(base, seqs) -> set:
    return set().union(*(base["ids"].get(s, set()) for s in seqs))


def parse_or_error(data: bytes):
    """The parse contract: a Log or a LogFormatError, and never the reader-bug safety net."""
    try:
        return parse_log(data)
    except LogFormatError as exc:
        assert "reader bug" not in str(exc), str(exc)
        assert "\n" not in str(exc)
        return None


@HYPOTHESIS
@given(st.data())
def test_truncated_at_any_length(base, data):
    full = base["data"]
    h = base["header_blocks"] * BLOCK_SIZE
    length = data.draw(
        st.one_of(
            st.integers(0, len(full)), st.sampled_from([0, 1, 31, 32, 511, 512, h - 1, h, h + 1, len(full) - 512, len(full) - 1])
        )
    )
    log = parse_or_error(full[:length])
    if length < h:
        assert log is None
        return
    whole = length // BLOCK_SIZE
    assert recovered(log) == ids_of(base, range(whole))
    r = log.report
    assert r.has_trailer == (length == len(full))
    assert r.torn_tail_bytes == (length % BLOCK_SIZE if length < len(full) else 0)
    assert r.skipped_bytes == 0 and r.missing_blocks == 0
    assert r.checksum == ("ok" if length == len(full) else "no_trailer")
    assert r.verified_through_seq == whole - 1


@HYPOTHESIS
@given(st.data())
def test_a_corrupted_block_is_skipped_and_the_rest_recovered(base, data):
    full = bytearray(base["data"])
    k = data.draw(st.integers(0, base["blocks"] - 1), label="block")
    positions = data.draw(st.lists(st.integers(0, BLOCK_SIZE - 1), min_size=1, max_size=8, unique=True))
    for p in positions:
        full[k * BLOCK_SIZE + p] ^= data.draw(st.integers(1, 255))
    block = bytes(full[k * BLOCK_SIZE : (k + 1) * BLOCK_SIZE])
    collision = binascii.crc_hqx(block[:510], 0xFFFF) == int.from_bytes(block[510:], "little")
    assume(not (collision and k == base["blocks"] - 1))  # the trailer has no successor to check it by CRC-32
    log = parse_or_error(bytes(full))
    if k < base["header_blocks"]:
        assert log is None
        return
    r = log.report
    assert recovered(log) == ids_of(base, set(range(base["blocks"])) - {k})
    if k == base["blocks"] - 1:  # the trailer: now a torn tail
        assert not r.has_trailer and r.torn_tail_bytes == BLOCK_SIZE
    else:
        assert r.bad_blocks == 1 and r.skipped_bytes == BLOCK_SIZE and r.seq_gaps == [(k, 1)]
        assert r.checksum == "incomplete" and r.verified_through_seq == k - 1
        assert r.skips[0].offset == k * BLOCK_SIZE
        assert r.skips[0].reason in ("bad CRC", "bad magic") or "CRC-32 chain" in r.skips[0].reason


@HYPOTHESIS
@given(st.data())
def test_bytes_inserted_or_lost_shift_the_rest(base, data):
    full = base["data"]
    h = base["header_blocks"] * BLOCK_SIZE
    at = data.draw(st.integers(h, len(full) - 1), label="at")
    if data.draw(st.booleans(), label="insert"):
        junk = data.draw(st.binary(min_size=1, max_size=700))
        damaged = full[:at] + junk + full[at:]
        hit = set() if at % BLOCK_SIZE == 0 else {at // BLOCK_SIZE}
    else:
        n = data.draw(st.integers(1, 700))
        damaged = full[:at] + full[at + n :]
        hit = set(range(at // BLOCK_SIZE, (at + n - 1) // BLOCK_SIZE + 1))
        if at % BLOCK_SIZE == 0 and n % BLOCK_SIZE == 0:
            hit = set(range(at // BLOCK_SIZE, (at + n) // BLOCK_SIZE))
    log = parse_or_error(damaged)
    intact = set(range(base["blocks"])) - hit
    assert ids_of(base, intact) <= recovered(log) <= ids_of(base, range(base["blocks"]))
    r = log.report
    assert r.skipped_bytes + r.torn_tail_bytes + r.after_trailer_bytes + BLOCK_SIZE * log.report.blocks_read == len(damaged)


@HYPOTHESIS
@given(st.data())
def test_shuffled_and_duplicated_blocks(base, data):
    n = base["blocks"]
    order = data.draw(st.permutations(range(n)))
    dups = data.draw(st.lists(st.integers(0, n - 1), max_size=5))
    for d in dups:
        order.insert(data.draw(st.integers(0, len(order))), d)
    full = base["data"]
    log = parse_or_error(b"".join(full[i * BLOCK_SIZE : (i + 1) * BLOCK_SIZE] for i in order))
    r = log.report
    assert recovered(log) == ids_of(base, range(n))
    assert r.duplicate_blocks == len(dups) and r.skipped_bytes == BLOCK_SIZE * len(dups)
    assert r.checksum == "ok" and r.missing_blocks == 0 and r.has_trailer
    assert (r.out_of_order_blocks > 0) == (order[: n + len(dups)] != sorted(order))
    for name, s in log.streams.items():  # records come back in time order whatever the file order
        assert np.all(np.diff(s.si["t_s"]) >= 0), name


@HYPOTHESIS
@given(st.binary(max_size=4 * BLOCK_SIZE), st.integers(0, 3))
def test_random_bytes_alone_or_after_a_header(base, junk, where):
    assert parse_or_error(junk) is None
    h = base["data"][: base["header_blocks"] * BLOCK_SIZE]
    tail = base["data"][len(h) :]
    log = parse_or_error(h + junk if where else h + junk + tail)
    assert log is not None
    if not where:
        assert recovered(log) == ids_of(base, range(base["blocks"]))
        assert log.report.skipped_bytes == len(junk) and log.report.checksum == "ok"


def frame(
    payload: bytes,
    kind: str,
    seq: int,
    count: int,
    word_a: int = 0,
    word_b: int = 0,
    log_id: int = 0xC0FFEE,
    crc32_prev: int = 0,
    used: int | None = None,
) -> bytes:
    """A block built from the spec, with a correct CRC-16 whatever its content."""
    used = len(payload) if used is None else used
    head = HEAD.pack(b"LFLG", ord(kind), 1, used, log_id, seq, crc32_prev, word_a, word_b, count, 0)
    body = (head + payload).ljust(510, b"\0")[:510]
    return body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


def header_blocks(text: bytes) -> bytes:
    parts = [text[i : i + PAYLOAD_SIZE] for i in range(0, len(text), PAYLOAD_SIZE)] or [b""]
    return b"".join(frame(p, "H", k, len(parts), word_a=len(text)) for k, p in enumerate(parts))


def rechain(data: bytes, first_seq: int = 0) -> bytes:
    """Renumbers the blocks and rewrites their CRC-32 chain and CRC-16s, as a logger would have written them."""
    out, running = [], 0
    for k in range(len(data) // BLOCK_SIZE):
        b = bytearray(data[k * BLOCK_SIZE : (k + 1) * BLOCK_SIZE])
        struct.pack_into("<II", b, 12, first_seq + k, running)
        struct.pack_into("<H", b, 510, binascii.crc_hqx(bytes(b[:510]), 0xFFFF))
        running = zlib.crc32(b, running)
        out.append(bytes(b))
    return b"".join(out)


@HYPOTHESIS
@given(st.data())
def test_forged_headers_with_good_crcs(base, data):
    text = parse_log(base["data"]).header.text
    lines = text.split("\n")
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(lines) - 1))
        action = data.draw(st.sampled_from(["delete", "duplicate", "word", "junk"]))
        if action == "delete":
            del lines[i]
        elif action == "duplicate":
            lines.insert(i, lines[i])
        elif action == "word" and lines[i]:
            words = lines[i].split(" ")
            words[data.draw(st.integers(0, len(words) - 1))] = data.draw(
                st.sampled_from(["", "x", "-1", "0", "99999999999999", "1e999", "u64", "off=nope", "mod=0", "pi/0"])
            )
            lines[i] = " ".join(words)
        else:
            lines[i] = data.draw(st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=40))
    forged = "\n".join(lines).encode()
    data_blocks = base["data"][base["header_blocks"] * BLOCK_SIZE :]
    parse_or_error(rechain(header_blocks(forged) + data_blocks))


@HYPOTHESIS
@given(st.data())
def test_forged_data_blocks_with_good_crcs(base, data):
    h = base["data"][: base["header_blocks"] * BLOCK_SIZE]
    forged = []
    for k in range(data.draw(st.integers(1, 4))):
        payload = data.draw(st.binary(max_size=PAYLOAD_SIZE))
        count = data.draw(st.integers(0, len(payload) // 5))
        forged.append(
            frame(
                payload,
                "D",
                base["header_blocks"] + k,
                count,
                word_a=data.draw(st.integers(0, 2**32 - 1)),
                word_b=data.draw(st.integers(0, 2**32 - 1)),
            )
        )
    log = parse_or_error(rechain(h + b"".join(forged)))
    assert log is not None
    assert log.report.data_blocks + log.report.bad_blocks == len(forged)


def test_logs_of_another_id_and_stale_space_after_the_trailer(base, tool, tmp_path):
    other, _ = write(tool, "log_id 0x99\nt0_us 0\nenc 5 1 2 3 4 5\nclose\n", tmp_path)
    log = parse_log(base["data"] + other + bytes(3000))
    r = log.report
    assert recovered(log) == ids_of(base, range(base["blocks"]))
    assert r.clean and r.foreign_blocks == 0 and r.after_trailer_bytes == len(other) + 3000
    log = parse_log(other[: BLOCK_SIZE * 2] + base["data"])  # an older log's first blocks, then ours
    assert log.header.log_id == 0xC0FFEE and recovered(log) == ids_of(base, range(base["blocks"]))
    assert log.report.foreign_blocks == 2 and log.report.skipped_bytes == 2 * BLOCK_SIZE
    log = parse_log(base["data"][: BLOCK_SIZE * 3] + other)  # ours torn in its header, then a whole one
    assert log.header.log_id == 0x99 and log.report.foreign_blocks == 3


def test_clear_errors_for_what_cannot_be_read(base):
    with pytest.raises(LogFormatError, match="no valid block"):
        parse_log(b"")
    with pytest.raises(LogFormatError, match="no header block"):
        parse_log(base["data"][base["header_blocks"] * BLOCK_SIZE :])
    with pytest.raises(LogFormatError, match="header block 2 of"):
        parse_log(base["data"][:BLOCK_SIZE] + base["data"][2 * BLOCK_SIZE :])
    with pytest.raises(LogFormatError, match="version 2"):
        parse_header("landfish-log 2\nend\n")
    text = parse_log(base["data"]).header.text
    with pytest.raises(LogFormatError, match="declares 19 bytes"):
        parse_header(text.replace("f flags u8 -\nb flags 0 run", "f flags u16 -\nb flags 0 run"))


def test_a_block_numbered_far_beyond_the_rest_is_a_gap_not_a_hang(base):
    stray = frame(b"", "D", 2**32 - 1, 0, log_id=0xC0FFEE)
    log = parse_log(base["data"][:-BLOCK_SIZE] + stray)  # instead of the trailer
    assert log.report.seq_gaps == [(base["blocks"] - 1, 2**32 - base["blocks"])]
    assert log.report.checksum == "incomplete" and recovered(log) == ids_of(base, range(base["blocks"]))


def test_a_bad_scale_makes_nan_and_a_problem_not_an_error(base):
    text = parse_log(base["data"]).header.text.replace("cal wheel_counts_per_rev=20000", "cal wheel_counts_per_rev=0")
    forged = header_blocks(text.encode()) + base["data"][base["header_blocks"] * BLOCK_SIZE :]
    log = parse_log(rechain(forged))
    assert np.isnan(log["enc"].si["wheel_fl_rad"]).all()
    assert np.isfinite(log["enc"].si["phi_rad"]).all()
    assert any("divides by zero" in p for p in log.report.problems)
    with pytest.raises(LogFormatError, match="no header block"):  # not re-chained: the chain finds it out
        parse_log(forged)


def test_block_head_layout_matches_the_spec(base):
    block = base["data"][:BLOCK_SIZE]
    assert block[:6] == b"LFLGH\x01" and HEAD.size == HEAD_SIZE == 32
    magic, kind, version, used, log_id, seq, prev, text_len, zero, count, reserved = HEAD.unpack_from(block)
    assert (log_id, seq, prev, zero, reserved, count) == (0xC0FFEE, 0, 0, 0, 0, base["header_blocks"])


# --- impossible header values -------------------------------------------------------------------------------


def with_header(base, old: str, new: str) -> bytes:
    """The base log with one header line replaced, re-chained as a logger would have written it."""
    text = parse_log(base["data"]).header.text
    assert old in text
    return rechain(header_blocks(text.replace(old, new, 1).encode()) + base["data"][base["header_blocks"] * BLOCK_SIZE :])


@pytest.mark.parametrize(
    "old, new, finding",
    [
        ("rate_hz 500\n", "rate_hz 0\n", "rate_hz '0' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz -200\n", "rate_hz '-200' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz 1e999\n", "rate_hz '1e999' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz inf\n", "rate_hz 'inf' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz 65536\n", "rate_hz '65536' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz 200.5\n", "rate_hz '200.5' is not a whole number in 1..65535"),
        ("rate_hz 500\n", "rate_hz 500\nrate_hz 200\n", "'rate_hz' is given twice"),
        ("rate_hz 500\n", "rate_hz 500 Hz\n", "a rate_hz line is 'rate_hz VALUE', one word"),
        ("imu_decimation 5\n", "imu_decimation 0\n", "imu_decimation '0' is not a whole number in 1..255"),
        ("imu_decimation 5\n", "imu_decimation -5\n", "imu_decimation '-5' is not a whole number in 1..255"),
        ("imu_decimation 5\n", "imu_decimation 256\n", "imu_decimation '256' is not a whole number in 1..255"),
        ("t0_us 1000000\n", "t0_us -1\n", "t0_us '-1' is not a whole number in 0..4294967295"),
        ("t0_us 1000000\n", "t0_us 4294967296\n", "t0_us '4294967296' is not a whole number in 0..4294967295"),
        ("board mega_logger\n", "board mega_logger\nmeta_invalid -2\n", "meta_invalid '-2' is not a whole number in 1.."),
        ("board mega_logger\n", "board mega_logger\nmeta_invalid 0\n", "meta_invalid '0' is not a whole number in 1.."),
        ("rtc 2026-12-15T13:26:00\n", "rtc 2026-02-30T13:26:00\n", "rtc '2026-02-30T13:26:00' is not a YYYY-MM-DDTHH:MM:SS"),
        ("cal wheel_decoder=0\n", "cal wheel_decoder=-\n", "cal wheel_decoder '-' is not a finite number"),
        ("cal wheel_decoder=0\n", "cal wheel_decoder=1e999\n", "cal wheel_decoder '1e999' is not a finite number"),
        ("b flags 0 run\n", "b flags -1 run\n", "bit -1 is outside flags (bits 0..7)"),
        ("b flags 0 run\n", "b flags 8 run\n", "bit 8 is outside flags (bits 0..7)"),
        ("b flags 0 run\n", "b wheel_fl_counts 0 run\n", "flag bits need an unsigned integer field; wheel_fl_counts is i32"),
        ("e code 0 none\n", "e code -1 none\n", "enum value -1 is not a value of code (u8)"),
        ("e code 0 none\n", "e code 256 none\n", "enum value 256 is not a value of code (u8)"),
    ],
)
def test_each_impossible_header_value_is_a_finding(base, old, new, finding):
    log = parse_or_error(with_header(base, old, new))
    assert log is not None, "a bad header value must not make the log unreadable"
    assert any(finding in p for p in log.report.problems), log.report.problems
    assert any(finding in line for line in log.report.lines())
    assert not log.report.clean and log.report.checksum == "ok"
    assert recovered(log) == ids_of(base, range(base["blocks"]))  # the records are all still there


def test_impossible_values_are_not_used(base):
    h = parse_log(with_header(base, "rate_hz 500\nimu_decimation 5\n", "rate_hz 0\nimu_decimation 0\n")).header
    assert h.rate_hz is None and h.imu_decimation is None
    assert "rate_hz" not in h.numbers() and "imu_decimation" not in h.numbers()
    h = parse_log(with_header(base, "rate_hz 500\n", "rate_hz 500\nrate_hz 7\n")).header
    assert h.rate_hz == 500.0 and "rate_hz" not in h.extra
    h = parse_log(with_header(base, "b flags 0 run\n", "b flags -1 run\n")).header
    assert "run" not in [name for _, _, name in h.streams["enc"].bits]
    assert parse_log(base["data"]).report.clean  # and the base log itself has no finding


def test_an_unknown_end_reason_is_a_finding(base):
    data = bytearray(base["data"])
    struct.pack_into("<H", data, len(data) - BLOCK_SIZE + 28, 7)
    log = parse_log(rechain(bytes(data)))
    r = log.report
    assert r.end_reason == "7" and r.checksum == "ok" and not r.clean
    assert "trailer: end reason 7 is not one the format defines (0 stop, 1 card_full, 2 card_error, 3 low_power)" in r.problems
    assert recovered(log) == ids_of(base, range(base["blocks"]))


# --- files of block magics ----------------------------------------------------------------------------------


def scan_progress(data: bytes):
    """parse_or_error with a progress callback: (the log or None, the progress calls)."""
    calls = []
    try:
        log = parse_log(data, progress=lambda done, total: calls.append((done, total)))
    except LogFormatError as exc:
        assert "reader bug" not in str(exc), str(exc)
        log = exc
    return log, calls


def assert_progress(calls, total: int):
    done = [d for d, _ in calls]
    assert calls and all(t == total for _, t in calls) and done == sorted(set(done)) and done[-1] == total


def test_a_file_of_nothing_but_block_magics_is_scanned_to_the_end():
    magics = MAGIC * (3 * 2**20)  # 12 MiB
    error, calls = scan_progress(magics)
    assert isinstance(error, LogFormatError) and str(error) == f"not a landfish log: no valid block in its {len(magics)} bytes"
    assert_progress(calls, len(magics))
    assert len(calls) >= 3  # a report every 4 MiB, and at the end


def test_a_log_with_megabytes_of_block_magics_inside_and_after(base):
    full = base["data"]
    h = base["header_blocks"] * BLOCK_SIZE
    magics = MAGIC * (9 * 2**18) + MAGIC[:2]  # 9 MiB and 2 bytes: the rest of the log is not at a 512-byte step
    log, calls = scan_progress(full[:h] + magics + full[h:] + magics)
    r = log.report
    assert recovered(log) == ids_of(base, range(base["blocks"]))
    assert r.checksum == "ok" and r.has_trailer and r.missing_blocks == 0 and not r.clean
    assert [(s.offset, s.length, s.reason) for s in r.skips] == [(h, len(magics), "bad CRC")]
    assert r.skipped_bytes == len(magics) and r.after_trailer_bytes == len(magics)
    assert_progress(calls, len(full) + 2 * len(magics))


def test_a_valid_block_among_dense_magics_is_found_at_any_offset(base):
    full = base["data"]
    h = base["header_blocks"] * BLOCK_SIZE
    for lead in (0, 1, 3, 4 * SPARSE_MAGICS + 1, 4 * SPARSE_MAGICS + 2):  # before and after the turn to numpy
        junk = MAGIC * (2 * SPARSE_MAGICS) + MAGIC[: lead % 4] + MAGIC * (lead // 4)
        log = parse_log(full[:h] + junk + full[h : h + BLOCK_SIZE] + junk + full[h + BLOCK_SIZE :])
        assert recovered(log) == ids_of(base, range(base["blocks"])), lead
        assert [s.length for s in log.report.skips] == [len(junk), len(junk)]
        assert log.report.checksum == "ok"


@HYPOTHESIS
@given(st.data())
def test_dense_magics_inserted_anywhere_and_cut_at_any_length(base, data):
    full = base["data"]
    h = base["header_blocks"] * BLOCK_SIZE
    at = data.draw(st.integers(h, len(full)), label="at")
    junk = MAGIC * data.draw(st.integers(SPARSE_MAGICS - 2, 3 * SPARSE_MAGICS), label="magics")
    junk = junk[data.draw(st.integers(0, 3), label="cut") :]
    damaged = full[:at] + junk + full[at:]
    damaged = damaged[: data.draw(st.integers(len(damaged) - 2 * BLOCK_SIZE, len(damaged)), label="length")]
    log = parse_or_error(damaged)
    assert log is not None
    r = log.report
    assert r.skipped_bytes + r.torn_tail_bytes + r.after_trailer_bytes + BLOCK_SIZE * r.blocks_read == len(damaged)
    whole = set(range(base["blocks"])) - {at // BLOCK_SIZE}
    kept = {seq for seq in whole if (seq + 1) * BLOCK_SIZE + (len(junk) if seq * BLOCK_SIZE >= at else 0) <= len(damaged)}
    assert ids_of(base, kept) <= recovered(log)
