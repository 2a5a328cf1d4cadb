"""Interruption (issue 11, part 2): Ctrl-C or SIGTERM on a long command ends its workers, says "interrupted" and exits
130 or 143; workers end by themselves when their parent is killed outright."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HANG_GUARD_S = 120  # only against a hang: nothing here asserts how fast


def _tagged(tag: str) -> list[int]:
    """The processes whose environment carries the tag (a command and every worker it started)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if f"LANDFISH_TEST_TAG={tag}".encode() in (entry / "environ").read_bytes().split(b"\0"):
                    found.append(int(entry.name))
            except OSError:
                pass  # gone meanwhile, or not ours to read
    return found


def _start_big_sweep(tmp_path: Path) -> tuple[subprocess.Popen, str]:
    tag = uuid.uuid4().hex
    freqs = ",".join(f"{0.5 + 0.01 * i:.2f}" for i in range(250))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "host.cli",
            "sweep",
            "--freqs",
            freqs,
            "--amps-deg",
            "10,20,30",
            "--workers",
            "2",
            "--out",
            str(tmp_path / "sweep.csv"),
        ],
        cwd=ROOT,
        env=dict(os.environ, LANDFISH_TEST_TAG=tag),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # its own process group
    deadline = time.monotonic() + HANG_GUARD_S
    while len(_tagged(tag)) < 3:  # the command and its two workers
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the sweep's workers never started"
        time.sleep(0.1)
    return proc, tag


def _gone(tag: str) -> bool:
    deadline = time.monotonic() + HANG_GUARD_S
    while _tagged(tag):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.2)
    return True


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_sweep_interrupted_ends_its_workers_says_so_and_leaves_no_file(tmp_path, sig, code):
    proc, tag = _start_big_sweep(tmp_path)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # Ctrl-C: a terminal sends it to the whole group, workers included
    else:
        proc.send_signal(sig)  # `kill PID`: the command alone
    assert proc.wait(timeout=HANG_GUARD_S) == code
    assert proc.stderr.read().strip().splitlines()[-1] == "landfish: interrupted"
    assert _gone(tag), "workers outlived the interrupted sweep"
    assert not (tmp_path / "sweep.csv").exists() and not list(tmp_path.iterdir())  # no partial table either


def test_a_sweep_s_workers_end_when_the_command_is_killed_outright(tmp_path):
    proc, tag = _start_big_sweep(tmp_path)
    proc.kill()  # SIGKILL: no handler runs in the parent
    proc.wait(timeout=HANG_GUARD_S)
    assert _gone(tag), "workers outlived their parent"


def _study(out: Path, tag: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "host.cli",
            "study",
            "--rig",
            "virtual",
            "--freqs",
            "1",
            "1.5",
            "--amps-deg",
            "20",
            "--duration",
            "5",
            "--window",
            "1.5",
            "4.5",
            "--workers",
            "2",
            "--out",
            str(out),
            "--json",
        ],
        cwd=ROOT,
        env=dict(os.environ, LANDFISH_TEST_TAG=tag),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.mark.emu
def test_a_study_interrupted_mid_trial_ends_its_workers_and_a_resume_finishes_it(tmp_path):
    out, tag = tmp_path / "study", uuid.uuid4().hex
    proc = _study(out, tag)
    deadline = time.monotonic() + HANG_GUARD_S
    while not list(out.glob("*/LOG*")):  # both trials under way: a log being downloaded
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the study's trials never got as far as their logs"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=HANG_GUARD_S) == 130
    assert proc.stderr.read().strip().splitlines()[-1] == "landfish: interrupted"
    assert _gone(tag), "trial workers outlived the interrupted study"
    assert not list(out.glob("*/trial.json")) and not list(out.rglob("*.tmp"))  # nothing half-written as finished
    resumed = _study(out, uuid.uuid4().hex)
    stdout, stderr = resumed.communicate(timeout=1800)
    assert resumed.returncode == 0, stderr
    assert '"ok": 2' in stdout and len(list(out.glob("*/trial.json"))) == 2
