"""`landfish logs info` and `landfish logs parse` as a user runs them: outputs, --json keys, one-line errors."""

import csv
import json
from pathlib import Path

import pytest
from cli_run import landfish, one_line_error

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "log_small.bin"


def test_info_prints_the_header_and_the_checks():
    result = landfish("logs", "info", GOLDEN)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "mega_logger fw 0.1.0 build golden, log 5eed0001" in out
    assert "trial: trial_id=golden-1 amp_deg=25" in out
    assert "records: enc 57, imu_head 29, imu_tail 29, event 4" in out
    assert "checksum: ok (CRC-32 " in out and "records dropped by the logger: 5" in out


def test_info_json_keys():
    result = landfish("logs", "info", GOLDEN, "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert {
        "file",
        "header",
        "duration_s",
        "samples",
        "streams",
        "events",
        "checksum",
        "checksum_ok",
        "file_crc32",
        "has_trailer",
        "skipped_bytes",
        "bad_blocks",
        "seq_gaps",
        "missing_blocks",
        "dropped_records",
        "torn_tail_bytes",
        "clean",
        "report",
    } <= set(info)
    assert info["checksum"] == "ok" and info["checksum_ok"] is True and info["clean"] is True
    assert info["samples"] == {"enc": 57, "imu_head": 29, "imu_tail": 29, "event": 4}
    assert info["duration_s"] == pytest.approx(0.295)
    assert info["header"]["meta"]["freq_hz"] == "1.5" and info["header"]["cal"]["wheel_fr_sign"] == "-1"
    assert info["header"]["rtc"] == "2026-12-15T13:26:00" and info["header"]["log_id"] == "5eed0001"
    assert "wheel_fl_rad" in info["streams"]["enc"]["columns"]
    assert info["report"]["drops"] == [[10, pytest.approx(0.19), 5]]


def test_parse_writes_csv_and_parquet_with_json_summary(tmp_path):
    out = tmp_path / "run" / "trial.csv"
    result = landfish("logs", "parse", GOLDEN, "--out", out, "--stream", "enc", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["out"] == str(out) and summary["rows"] == 57 and summary["stream"] == "enc"
    with open(out) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 57 and rows[0]["wheel_r_counts"] == str(2**31 - 1) and rows[0]["t_s"] == "0.0"
    result = landfish("logs", "parse", GOLDEN, "--out", tmp_path / "all.parquet")
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stdout and "119 rows (all streams)" in result.stdout
    assert (tmp_path / "all.parquet").stat().st_size > 1000


def test_a_damaged_log_is_read_and_strict_refuses_it(tmp_path):
    torn = tmp_path / "torn.bin"
    torn.write_bytes(GOLDEN.read_bytes()[:-700])
    result = landfish("logs", "info", torn, "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["has_trailer"] is False and info["checksum"] == "no_trailer" and info["torn_tail_bytes"] == 324
    one_line_error(landfish("logs", "info", torn, "--strict"), "not complete and verified")
    out = tmp_path / "x.csv"
    one_line_error(landfish("logs", "parse", torn, "--out", out, "--strict"), "no trailer")
    assert not out.exists()


@pytest.mark.parametrize(
    "content, needle",
    [
        (None, "No such file or directory"),
        (b"", "no valid block"),
        (b"\x00" * 5000, "no valid block"),
        ("corrupt-header", "header block 2 of 6 is missing or corrupt"),
        ("data-only", "no header block"),
    ],
)
def test_missing_or_unreadable_files_are_one_line(tmp_path, content, needle):
    path = tmp_path / "log.bin"
    golden = GOLDEN.read_bytes()
    if content == "corrupt-header":
        content = golden[:600] + b"\xff" + golden[601:]
    elif content == "data-only":
        content = golden[6 * 512 :]
    if content is not None:
        path.write_bytes(content)
    for args in (["logs", "info", path, "--json"], ["logs", "parse", path, "--out", tmp_path / "out.csv"]):
        one_line_error(landfish(*args), needle)
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--out", "out.txt"], "--out must end in .csv or .parquet"),
        (["--out", "out.csv", "--stream", "gps"], "no stream 'gps' (it has: enc, imu_head, imu_tail, event)"),
        ([], "--out"),
    ],
)
def test_parse_usage_mistakes_are_one_line(tmp_path, args, needle):
    one_line_error(landfish("logs", "parse", GOLDEN, *[tmp_path / a if a.startswith("out") else a for a in args]), needle)
