"""The pytest plugin (host/pytest_plugin.py): a lab's own test file, outside the repository, written only against the
plugin's fixtures, passes on this checkout's firmware and fails where a build with one changed constant breaks what
it checks."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

LAB_TESTS = """
import pytest

from host.pytest_plugin import wait_for_state


@pytest.mark.rig_set(stop_pos_deg=41, stop_neg_deg=-37)
def test_calibration_finds_the_span_between_the_stops(virtual_drive):
    status = virtual_drive.client.calibrate()
    assert status["state"] == "READY"
    assert abs(status["span_deg"] - 78.0) < 0.5


def test_the_drive_is_idle_after_boot(virtual_drive):
    assert wait_for_state(virtual_drive.client, "IDLE", 1.0)["fault"] == "NONE"
"""


def _run_lab(folder: Path, *options: str) -> subprocess.CompletedProcess:
    (folder / "test_lab.py").write_text(LAB_TESTS)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_lab.py", *options],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=900,
    )


@pytest.mark.emu
def test_a_lab_s_test_file_outside_the_repo_passes_and_catches_a_changed_constant(tmp_path, firmware_variant):
    ok = _run_lab(tmp_path)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "2 passed" in ok.stdout
    variant = firmware_variant("redboard_offline", DRIVE_APP_GEAR_TAIL_TEETH=96)  # another gear set, same plant
    broken = _run_lab(tmp_path, "--drive-elf", str(variant))
    assert broken.returncode == 1, broken.stdout + broken.stderr
    assert "1 failed, 1 passed" in broken.stdout and "test_calibration_finds_the_span_between_the_stops" in broken.stdout


def test_a_missing_elf_is_a_usage_error(tmp_path):
    (tmp_path / "test_lab.py").write_text("def test_nothing(virtual_drive):\n    pass\n")
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_lab.py", "--drive-elf", "nope.elf"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode != 0 and "no drive firmware at" in run.stdout + run.stderr
