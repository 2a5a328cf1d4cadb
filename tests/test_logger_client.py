"""The logger client and its CLI against a fake logger in Python over a pseudo-terminal: requests, listings and
downloads through corrupted and dropped bytes, a broken link and its resume, and device file names that are paths."""

from __future__ import annotations

import binascii
import json
import os
import sys
import threading
import tty
import zlib
from pathlib import Path

import numpy as np
import pytest
from cli_run import landfish, one_line_error

from host import protocol
from host.logger_client import (
    CHUNK_MIN,
    DownloadError,
    LoggerClient,
    LoggerError,
    UnsafeNameError,
    log_path,
    safe_log_name,
)
from host.logs import parse_log
from host.transport import SerialLine, TransportError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools.logfmt_tool import sample_logs  # noqa: E402

CODEC = protocol.LOGGER


# ---- logs to serve


def log_script(ticks: int, log_id: int = 0x10C0FFEE, close: bool = True) -> str:
    """A log at 200 Hz with the IMUs every tick: about 68 bytes a tick."""
    lines = [
        f"log_id {log_id:#x}",
        "board mega_logger",
        "fw 0.1.0",
        "build fake",
        "rtc 2026 12 15 13 26 0 1",
        "t0_us 1000",
        "rate_hz 200",
        "imu_decimation 1",
        "meta trial_id=fake-1",
    ]
    rng = np.random.default_rng(log_id)
    for i in range(ticks):
        t = 1000 + 5000 * i
        lines.append(f"enc {t} {37 * i} {-29 * i} {11 * i} {(100 + 7 * i) % 4096} 1")
        a = rng.integers(-32768, 32767, 9)
        lines.append(f"imu_head {t + 200} {' '.join(map(str, a))} 3")
        lines.append(f"imu_tail {t + 400} {' '.join(map(str, a[::-1]))} 3")
    if close:
        lines.append("close 0")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """name -> bytes: a small complete log, a 1.3 MB complete one, one cut by a power failure (no trailer)."""
    tmp = tmp_path_factory.mktemp("logs")
    tool = sample_logs.build(tmp)
    out = {}
    for name, ticks, close in (("LOG00001.BIN", 300, True), ("LOG00002.BIN", 20_000, True), ("LOG00003.BIN", 500, False)):
        path = tmp / name
        sample_logs.write(tool, log_script(ticks, 0x10C00000 + ticks, close), path)
        data = path.read_bytes()
        if not close:
            data += bytes(4096)  # the rest of the preallocation
        out[name] = data
    return out


# ---- the fake logger


class FakeLogger:
    """A logger in Python on a pseudo-terminal: the protocol's requests (parsed by protocol.LOGGER as the
    firmware parses them), files served by `read`, and faults: bytes to the host flipped or dropped at given
    rates (seeded), silence after a number of bytes (a pulled cable), names that `ls` reports instead of the
    real ones."""

    def __init__(
        self, files: dict[str, bytes], corrupt_rate=0.0, drop_rate=0.0, seed=7, proto=None, board="mega_logger", silent=False
    ):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.files = dict(files)
        self.listed_names: dict[str, str] = {}  # name ls reports -> the real file it serves
        self.corrupt_rate, self.drop_rate = corrupt_rate, drop_rate
        self.rng = np.random.default_rng(seed)
        self.proto = CODEC.spec.version if proto is None else proto
        self.board = board
        self.silent = silent
        self.silent_after: int | None = None  # bytes to the host before the link goes dead
        self.sent = 0
        self.reads = []  # (offset, length) of every read served
        self.state = "IDLE"
        self.params = {name: (int(p.default) if p.type == "int" else p.default) for name, p in CODEC.params.items()}
        self.crcs = {}
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def list_as(self, shown: str, real: str) -> None:
        """Make ls report `shown` for the file `real` (a hostile or broken device)."""
        self.listed_names[shown] = real

    def _names(self) -> list[str]:
        hidden = set(self.listed_names.values())
        return [*self.listed_names, *(n for n in self.files if n not in hidden)]

    def _file(self, name: str) -> bytes | None:
        return self.files.get(self.listed_names.get(name, name))

    def _send(self, data: bytes) -> None:
        if self.silent_after is not None and self.sent + len(data) > self.silent_after:
            data = data[: max(0, self.silent_after - self.sent)]
            self.silent = True
        self.sent += len(data)
        if self.corrupt_rate or self.drop_rate:
            arr = np.frombuffer(data, dtype=np.uint8).copy()
            flip = self.rng.random(arr.size) < self.corrupt_rate
            arr[flip] ^= (1 << self.rng.integers(0, 8, int(flip.sum()))).astype(np.uint8)
            arr = arr[self.rng.random(arr.size) >= self.drop_rate]
            data = arr.tobytes()
        try:
            os.write(self.master, data)
        except OSError:
            pass

    def _reply(self, seq, text: str, tail: bytes = b"") -> None:
        self._send(protocol.encode_frame(seq, text) + tail)

    def _serve(self):
        assembler = protocol.LineAssembler(CODEC.spec.line_max)
        while not self._stop:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            for line in assembler.feed(chunk):
                if self.silent:
                    continue
                try:
                    request = CODEC.parse_request(line.data, line.overlong)
                except protocol.ProtocolError as exc:
                    self._reply(exc.seq, f"err {exc.error} {exc}")
                    continue
                self._answer(request)

    def _answer(self, r):
        seq, name = r.seq, r.command
        if not CODEC.request_allowed(r, self.state):
            return self._reply(seq, f"err BAD_STATE not in {self.state}")
        if name == "id":
            return self._reply(seq, f"ok id board={self.board} fw=9.9.9 proto={self.proto} build=fake")
        if name == "status":
            return self._reply(
                seq,
                f"ok status state={self.state} fault=NONE t_ms=1234 file=- samples=0 blocks=0 "
                "overruns=0 card=ok free_mb=60 joint=ok imu_head=ok imu_tail=ok rtc=ok run=0 "
                "wheels=ls7366r_x4",
            )
        if name == "get":
            names = [r.param] if r.param else list(self.params)
            return self._reply(seq, "ok get " + " ".join(f"{n}={self.params[n]:g}" for n in names))
        if name == "set":
            self.params[r.param] = r.value
            return self._reply(seq, f"ok set {r.param}={r.value:g}")
        if name == "ls":
            names = self._names()
            index = r.uints[0] if r.uints else 0
            if index >= len(names):
                return self._reply(seq, "err NO_FILE no log at that position")
            shown = names[index]
            data = self._file(shown)
            complete = parse_log(data).report.checksum == "ok"
            crc = f"{zlib.crc32(data[:-512]):08X}" if complete else "-"
            crc = self.crcs.get(shown, crc)
            return self._reply(
                seq, f"ok ls index={index} count={len(names)} name={shown} size={len(data)} complete={int(complete)} crc32={crc}"
            )
        if name == "rm":
            if self.files.pop(r.word, None) is None:
                return self._reply(seq, "err NO_FILE no such log")
            return self._reply(seq, "ok rm")
        if name == "read":
            data = self._file(r.word)
            offset, length = r.uints
            if data is None:
                return self._reply(seq, "err NO_FILE no such log")
            if offset >= len(data) or not 1 <= length <= CODEC.spec.chunk_max:
                return self._reply(seq, "err OUT_OF_RANGE past the end")
            chunk = data[offset : offset + length]
            self.reads.append((offset, len(chunk)))
            crc = binascii.crc_hqx(chunk, 0xFFFF)
            return self._reply(seq, f"ok read name={r.word} offset={offset} length={len(chunk)} crc={crc:04X}", chunk)
        if name == "rtc":
            return self._reply(seq, f"ok rtc unix_s={r.uints[0] if r.uints else 1797336000} valid=1")
        if name == "zero":
            return self._reply(seq, "ok zero joint_zero_raw=1234")
        if name == "selftest":
            return self._reply(seq, "ok selftest card=ok joint=ok imu_head=ok imu_tail=absent rtc=ok")
        if name == "start":
            self.state = "LOGGING"
            return self._reply(seq, "ok start file=LOG00009.BIN blocks=32768")
        if name == "stop":
            self.state = "IDLE"
            return self._reply(seq, "ok stop file=LOG00009.BIN samples=10 blocks=8 overruns=0 crc32=0000ABCD")
        return self._reply(seq, f"err UNKNOWN_COMMAND {name}")

    def close(self):
        self._stop = True
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


@pytest.fixture
def fake(logs):
    loggers = []

    def make(**kwargs):
        logger = FakeLogger(logs, **kwargs)
        loggers.append(logger)
        return logger

    yield make
    for logger in loggers:
        logger.close()


def connect(logger, timeout_s=1.0):
    line = SerialLine(logger.path, baud=CODEC.spec.baud, timeout_s=timeout_s)
    client = LoggerClient(line, reply_timeout_s=timeout_s)
    client.identify()
    return line, client


# ---- transport: raw bytes after a line


def test_read_exact_takes_the_bytes_after_a_line_first(fake):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with SerialLine(os.ttyname(slave), timeout_s=0.5) as line:
            os.write(master, b"ok read length=6\nAB\nCD")
            assert line.read_line() == b"ok read length=6"
            os.write(master, b"EF\nnext line\n")
            assert line.read_exact(6) == b"AB\nCDE"  # newlines inside raw data are data
            assert line.read_exact(1) == b"F"
            assert line.read_line() == b""  # the newline after F, then the next line as usual
            assert line.read_line() == b"next line"
            os.write(master, b"xyz")
            assert line.read_exact(5, timeout_s=0.2) == b"xyz"  # short at the timeout: a broken link
            assert line.read_line(timeout_s=0.1) is None
    finally:
        os.close(master)
        os.close(slave)


# ---- requests


def test_identify_status_params_and_listing(fake, logs):
    logger = fake()
    line, client = connect(logger)
    with line:
        assert client.identity.board == "mega_logger"
        assert client.status()["state"] == "IDLE"
        assert client.get("sample_hz") == {"sample_hz": 200}
        assert client.set("sample_hz", 500) == {"sample_hz": 500}
        with pytest.raises(LoggerError, match="outside"):
            client.set("sample_hz", 5000)  # refused before it reaches the logger
        with pytest.raises(LoggerError, match="unknown logger parameter"):
            client.set("warp", 9)
        entries = client.ls()
        assert [e.name for e in entries] == list(logs)
        assert [e.size for e in entries] == [len(d) for d in logs.values()]
        assert [e.complete for e in entries] == [True, True, False]
        assert entries[0].crc32 == zlib.crc32(logs["LOG00001.BIN"][:-512]) and entries[2].crc32 is None
        assert client.rtc(1797336000) == {"unix_s": 1797336000, "valid": 1}
        assert client.zero() == 1234
        assert client.selftest()["imu_tail"] == "absent"
        assert client.start("T0042")["file"] == "LOG00009.BIN"
        with pytest.raises(LoggerError) as excinfo:
            client.ls()
        assert excinfo.value.error == "BAD_STATE"  # not while logging
        assert client.stop()["crc32"] == "0000ABCD"
        with pytest.raises(LoggerError, match="cannot send"):
            client.start("bad/name")  # not a WORD: never sent


def test_other_board_or_protocol_version_is_refused(fake):
    for kwargs, needle in (
        ({"proto": CODEC.spec.version + 1}, "protocol version"),
        ({"board": "redboard_drive"}, "not a 'mega_logger'"),
    ):
        logger = fake(**kwargs)
        with SerialLine(logger.path) as line, pytest.raises(protocol.ProtocolError, match=needle):
            LoggerClient(line).identify()


def test_silence_is_a_transport_error(fake):
    logger = fake(silent=True)
    with SerialLine(logger.path) as line, pytest.raises(TransportError, match="no answer from the logger"):
        LoggerClient(line, reply_timeout_s=0.3).identify()


# ---- names from the device


@pytest.mark.parametrize(
    "name",
    [
        "../LOG1.BIN",
        "..",
        ".",
        "/etc/passwd",
        "a/b.bin",
        "LOG\\1.BIN",
        "",
        "LONGNAME9.BIN",
        "LOG.BINX",
        ".BIN",
        "LOG..BIN",
        "CON.BIN",
        "nul",
        "LOG 1.BIN",
        "LOG1.BIN\x00",
    ],
)
def test_names_that_are_not_plain_8_3_are_refused(name, tmp_path):
    with pytest.raises(UnsafeNameError):
        safe_log_name(name)
    with pytest.raises(UnsafeNameError):
        log_path(tmp_path, name)


def test_plain_names_land_inside_the_folder(tmp_path):
    assert log_path(tmp_path, "LOG00001.BIN") == tmp_path / "LOG00001.BIN"
    assert safe_log_name("T-1_a") == "T-1_a"


def test_a_device_that_lists_a_path_gets_nothing_written(fake, logs, tmp_path):
    logger = fake()
    logger.list_as("../EVIL.BIN", "LOG00001.BIN")
    logger.list_as("/tmp/X.BIN", "LOG00003.BIN")
    out = tmp_path / "out"
    line, client = connect(logger)
    with line:
        names = [e.name for e in client.ls()]
        assert names[:2] == ["../EVIL.BIN", "/tmp/X.BIN"]
        for bad in names[:2]:
            with pytest.raises(UnsafeNameError):
                client.download(bad, out)
    assert not (tmp_path / "EVIL.BIN").exists() and not Path("/tmp/X.BIN").exists()
    assert not out.exists() or not any(out.iterdir())
    assert logger.reads == []  # refused before a single byte was asked for


# ---- downloads


def test_clean_download_is_byte_identical_and_verified(fake, logs, tmp_path):
    logger = fake()
    seen = []
    line, client = connect(logger)
    with line:
        result = client.download("LOG00002.BIN", tmp_path, progress=lambda done, total: seen.append((done, total)))
    data = (tmp_path / "LOG00002.BIN").read_bytes()
    assert data == logs["LOG00002.BIN"] and len(data) > 1_000_000
    assert result.verified and result.checksum == "ok" and result.crc32 == zlib.crc32(data[:-512])
    assert result.retransmissions == 0 and result.bad_chunks == 0
    assert not (tmp_path / "LOG00002.BIN.part").exists()
    assert seen[-1] == (len(data), len(data)) and all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))
    assert {length for _, length in logger.reads[:-1]} == {CODEC.spec.chunk_max}
    assert "verified end to end" in result.line()


def test_download_through_flipped_and_dropped_bytes_is_byte_identical(fake, logs, tmp_path):
    logger = fake(corrupt_rate=1e-4, drop_rate=5e-5, seed=11)
    line, client = connect(logger, timeout_s=0.5)
    with line:
        result = client.download("LOG00002.BIN", tmp_path)
    assert (tmp_path / "LOG00002.BIN").read_bytes() == logs["LOG00002.BIN"]
    assert result.verified
    assert result.bad_chunks + result.lost_replies > 10 and result.retransmissions >= result.bad_chunks


def test_heavy_corruption_shrinks_the_chunks_and_still_completes(fake, logs, tmp_path):
    logger = fake(corrupt_rate=2e-3, seed=3)
    line, client = connect(logger, timeout_s=0.5)
    with line:
        result = client.download("LOG00001.BIN", tmp_path)
    assert (tmp_path / "LOG00001.BIN").read_bytes() == logs["LOG00001.BIN"] and result.verified
    assert min(length for _, length in logger.reads) == CHUNK_MIN


def test_broken_link_keeps_the_verified_prefix_and_resume_finishes(fake, logs, tmp_path):
    full = logs["LOG00002.BIN"]
    logger = fake()
    logger.silent_after = 600_000  # the cable is pulled mid-download
    line, client = connect(logger, timeout_s=0.3)
    with line, pytest.raises(DownloadError, match="--resume"):
        client.download("LOG00002.BIN", tmp_path)
    part = tmp_path / "LOG00002.BIN.part"
    kept = part.read_bytes()
    assert 400_000 < len(kept) < 600_000 and full.startswith(kept)  # only verified bytes, in order
    assert not (tmp_path / "LOG00002.BIN").exists()

    logger = fake()  # plugged in again
    line, client = connect(logger)
    with line:
        result = client.download("LOG00002.BIN", tmp_path, resume=True)
    assert (tmp_path / "LOG00002.BIN").read_bytes() == full and result.verified
    assert result.resumed_from == len(kept) and logger.reads[0][0] == len(kept)
    assert not part.exists()


def test_resume_from_another_files_part_fetches_it_all_again(fake, logs, tmp_path):
    (tmp_path / "LOG00001.BIN.part").write_bytes(logs["LOG00002.BIN"][:5000])  # same name, another log
    logger = fake()
    line, client = connect(logger)
    with line:
        result = client.download("LOG00001.BIN", tmp_path, resume=True)
    assert (tmp_path / "LOG00001.BIN").read_bytes() == logs["LOG00001.BIN"]
    assert result.verified and "fetched again" in result.note


def test_log_without_trailer_is_saved_but_not_called_verified(fake, logs, tmp_path):
    logger = fake()
    line, client = connect(logger)
    with line:
        result = client.download("LOG00003.BIN", tmp_path)
    assert (tmp_path / "LOG00003.BIN").read_bytes() == logs["LOG00003.BIN"]
    assert not result.verified and result.checksum == "no_trailer" and "power cut" in result.line()


def test_a_crc32_that_disagrees_with_ls_fails_and_keeps_the_part(fake, logs, tmp_path):
    logger = fake()
    logger.crcs["LOG00001.BIN"] = "DEADBEEF"
    line, client = connect(logger)
    with line, pytest.raises(DownloadError, match="deadbeef"):
        client.download("LOG00001.BIN", tmp_path)
    assert not (tmp_path / "LOG00001.BIN").exists()
    assert (tmp_path / "LOG00001.BIN.part").read_bytes() == logs["LOG00001.BIN"]


# ---- the command line


def test_cli_lists_and_downloads_every_log_with_one_line_each(fake, logs, tmp_path):
    logger = fake()
    logger.list_as("../EVIL.BIN", "LOG00003.BIN")
    ls = landfish("logger", "ls", "--port", logger.path)
    assert ls.returncode == 0, ls.stderr
    assert "LOG00002.BIN" in ls.stdout and "downloads refuse it" in ls.stdout
    result = landfish("logs", "download", "--all", "--out", str(tmp_path), "--port", logger.path)
    assert result.returncode == 1  # the hostile name fails the command, after the good logs
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 2 and all("verified end to end" in ln for ln in lines)
    one_line_error(result, "../EVIL.BIN")
    for name in ("LOG00001.BIN", "LOG00002.BIN"):
        assert (tmp_path / name).read_bytes() == logs[name]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["LOG00001.BIN", "LOG00002.BIN"]


def test_cli_download_json_and_resume(fake, logs, tmp_path):
    logger = fake()
    (tmp_path / "LOG00002.BIN.part").write_bytes(logs["LOG00002.BIN"][:300_000])
    result = landfish("logs", "download", "LOG00002.BIN", "--resume", "--out", str(tmp_path), "--port", logger.path, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    (got,) = report["downloaded"]
    assert got["verified"] and got["resumed_from"] == 300_000 and report["failed"] == []
    assert (tmp_path / "LOG00002.BIN").read_bytes() == logs["LOG00002.BIN"]


def test_cli_logger_commands(fake):
    logger = fake()
    status = landfish("logger", "status", "--port", logger.path, "--json")
    assert status.returncode == 0, status.stderr
    assert json.loads(status.stdout)["status"]["card"] == "ok"
    selftest = landfish("logger", "selftest", "--port", logger.path)
    assert "not ok: imu_tail" in selftest.stdout
    started = landfish("logger", "start", "T7", "--amp-deg", "30", "--freq", "2", "--port", logger.path)
    assert started.returncode == 0 and "LOG00009.BIN" in started.stdout
    assert logger.params["amp_deg"] == 30 and logger.params["freq_hz"] == 2
    one_line_error(landfish("logger", "ls", "--port", logger.path), "BAD_STATE")
    stopped = landfish("logger", "stop", "--port", logger.path)
    assert "crc32=0000ABCD" in stopped.stdout


def test_cli_errors_are_one_line(fake):
    one_line_error(landfish("logger", "status"), "--port PATH")
    one_line_error(landfish("logger", "status", "--port", "/dev/ttyNOPE0"), "no such serial port")
    one_line_error(landfish("logger", "status", "--port", "/dev/ttyNOPE0", "--rig-set", "x=1"), "--rig-set needs")
    one_line_error(landfish("logger", "ls", "--rig", "virtual", "--rig-set", "warp=9"), "unknown logger rig setting")
    one_line_error(landfish("logger", "ls", "--rig", "virtual", "--rig-set", "imu_absent=nose"), "head, tail or both")
    one_line_error(landfish("logs", "download", "--all", "--out", "x", "--port", "/dev/ttyNOPE0"), "no such serial port")
    one_line_error(landfish("logs", "download", "--out", "x", "--port", "/dev/ttyNOPE0"), "--all")
    logger = fake()
    one_line_error(landfish("logs", "download", "LOG00042.BIN", "--out", "x", "--port", logger.path), "no log named")
    one_line_error(landfish("logger", "set", "sample_hz=5000", "--port", logger.path), "outside")
    one_line_error(landfish("logger", "rm", "../x", "--port", logger.path), "not a plain 8.3 name")
