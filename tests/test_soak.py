"""The logger soak (benchmarks/soak.py, `make soak`) for a few emulated seconds: every check passes on the real Mega
ELF, and the same checks fail when the logger loses samples (a card stall longer than its ring holds)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOAK = [sys.executable, str(ROOT / "benchmarks" / "soak.py")]


def soak(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SOAK, *args], capture_output=True, text=True, timeout=900, cwd=ROOT)


@pytest.mark.emu
def test_a_short_soak_passes_every_check():
    run = soak("--minutes", "0.06", "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    figures = json.loads(run.stdout.strip().splitlines()[-1])
    assert figures["failures"] == [] and "soak: ok" in run.stdout
    assert figures["overruns"] == figures["dropped_records"] == figures["gaps"] == 0
    assert figures["download_verified"] and figures["log_clean"]
    assert abs(figures["samples"] - 500 * figures["logging_emulated_s"]) <= 4  # 500 Hz for the time it logged
    assert figures["imu_head"] == figures["imu_tail"] == figures["samples"]
    assert figures["rests"] >= 3 and figures["rest_samples"] == figures["rest_samples_exact"] > 100
    assert min(figures["wheel_edges_counted"]) > 50_000  # the wheels turned, and every count was the truth at rest


@pytest.mark.emu
def test_the_soak_fails_when_the_logger_loses_samples():
    run = soak("--minutes", "0.06", "--rig-set", "card_stall_ms=400", "--rig-set", "card_stall_at_s=2")
    assert run.returncode == 1
    failed = [line for line in run.stdout.splitlines() if line.startswith("FAILED: ")]
    assert failed[0].startswith("FAILED: overruns ")
    assert any(line.startswith("FAILED: samples not evenly spaced: 1 gaps") for line in failed)
    assert f"soak: {len(failed)} check(s) failed" in run.stdout
    # what was logged is sound: the download verified and the file is clean (the hole is in the data)
    assert "download_verified: True" in run.stdout and "log_clean: True" in run.stdout


def test_a_soak_shorter_than_a_second_is_refused_in_one_line():
    run = soak("--minutes", "0.001")
    assert (
        run.returncode == 2
        and run.stderr.strip() == "soak: error: --minutes must be at least 1/60 (one emulated second), not 0.001"
    )
