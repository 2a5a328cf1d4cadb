"""The virtual clock: a board's link on an emulated rig in this process (host.transport.RigLine) waits in emulated
time, so the same command gives the same run whatever the machine is doing."""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hil_sim.errors import ParameterError
from hil_sim.rig.drive_rig import DriveRig
from host.logs import read_log
from host.rig_record import replay
from host.transport import RigLine

ROOT = Path(__file__).resolve().parents[1]


class FakeRig:
    """A rig of 1 ms slices whose chip sends one scripted line at a given emulated time."""

    def __init__(self, script: dict[int, bytes]):
        self.ms = 0
        self.script = script
        self.sent = b""
        self.received: list[tuple[int, bytes]] = []

    @property
    def time_s(self) -> float:
        return self.ms / 1000

    def step(self) -> None:
        self.ms += 1
        self.sent += self.script.pop(self.ms, b"")

    def uart_read(self, uart: int = 0) -> bytes:
        data, self.sent = self.sent, b""
        return data

    def uart_write(self, data: bytes, uart: int = 0) -> None:
        self.received.append((self.ms, data))


def test_a_read_waits_in_emulated_time_and_a_write_lands_at_the_current_cycle():
    rig = FakeRig({3: b"boot\n", 250: b"late\n"})
    line = RigLine(rig, rig, "virtual test")
    assert line.read_line(0.1) == b"boot" and rig.ms == 3  # stepped exactly until the line was there
    line.write_line(b"status")
    assert rig.received == [(3, b"status\n")]
    assert line.read_line(0.1) is None and rig.ms == 103  # the timeout passed in emulated time, not wall time
    line.sleep(0.2)  # the board's line arrives meanwhile and is kept
    assert rig.ms == 303 and line.read_line(0.0) == b"late"
    assert line.now() == pytest.approx(0.303)


def test_read_exact_and_drain_count_emulated_time():
    rig = FakeRig({1: b"ab", 5: b"cd", 40: b"ef"})
    line = RigLine(rig, rig, "virtual test")
    assert line.read_exact(3, 0.01) == b"abc" and rig.ms == 5
    assert line.drain(0.02) == b"d" and rig.ms == 25  # quiet for 20 ms after the last byte it saw
    assert line.read_exact(4, 0.01) == b"" and rig.ms == 35  # fewer than asked: the timeout ended first


def _drive_run() -> dict:
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "host.cli",
            "drive",
            "run",
            "--rig",
            "virtual",
            "--freq",
            "1.5",
            "--amp-deg",
            "20",
            "--duration",
            "2",
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.mark.emu
def test_the_same_drive_run_twice_is_identical_even_with_every_core_busy():
    first = _drive_run()
    with every_core_busy():
        second = _drive_run()
    assert second == first  # telemetry count, tracking figures, the plant's truth: every number
    assert first["samples"] >= 190  # 2 s of telemetry at 100 Hz


def _trial(out: Path, *extra: str) -> dict:
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "host.cli",
            "trial",
            "--rig",
            "virtual",
            "--freq",
            "1.5",
            "--amp-deg",
            "25",
            "--duration",
            "6",
            "--window",
            "2",
            "5.5",
            "--out",
            str(out),
            "--json",
            *extra,
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@contextlib.contextmanager
def every_core_busy():
    """A busy process per core for as long as the block runs."""
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    try:
        yield
    finally:
        for b in burners:
            b.kill()
            b.wait()


@pytest.mark.emu
def test_the_same_virtual_trial_twice_gives_the_same_bytes_even_with_every_core_busy(tmp_path):
    first = _trial(tmp_path / "a", "--record", str(tmp_path / "a.jsonl"))
    with every_core_busy():
        second = _trial(tmp_path / "b")
    assert first["status"] == "ok" and len(first["digest"]) == 64
    for key in ("digest", "v_ss_m_s", "truth", "phi", "model", "log_samples"):
        assert second[key] == first[key], key
    for name in (first["log"], "log.csv", *first["figures"]):
        assert (tmp_path / "b" / name).read_bytes() == (tmp_path / "a" / name).read_bytes(), name
    with np.load(tmp_path / "a" / "truth.npz") as a, np.load(tmp_path / "b" / "truth.npz") as b:  # zip times differ
        assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
    # and the recorded first run, replayed against the same ELFs, is answered byte for byte the same
    replayed = replay(tmp_path / "a.jsonl")
    assert replayed.identical, replayed.divergence.describe()
    assert replayed.board_bytes["logger"] > 100_000 and replayed.board_bytes["drive"] > 10_000  # the download, the run


def _study(out: Path) -> dict:
    run = subprocess.run(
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
            "2",
            "--amps-deg",
            "20",
            "--duration",
            "5",
            "--window",
            "1.5",
            "4.5",
            "--rtc-epoch",
            "1767225600",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=1800,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def _trials(folder: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted(folder.glob("*/trial.json"))}


@pytest.mark.emu
def test_a_three_trial_study_twice_gives_the_same_trials_even_with_every_core_busy(tmp_path):
    _study(tmp_path / "a")
    with every_core_busy():
        _study(tmp_path / "b")
    first, second = _trials(tmp_path / "a"), _trials(tmp_path / "b")
    assert len(first) == 3 and first.keys() == second.keys()
    for trial_id, a in first.items():
        b = second[trial_id]
        for key in ("status", "digest", "v_ss_m_s", "truth", "phi", "log_samples"):
            assert b[key] == a[key], (trial_id, key)
        log = read_log(tmp_path / "a" / trial_id / a["log"])
        # --rtc-epoch, not this computer's clock: the set instant plus the seconds before the log started
        assert dt.timedelta(0) <= log.header.rtc - dt.datetime(2026, 1, 1) < dt.timedelta(seconds=10)
    report_a = (tmp_path / "a" / "report.md").read_text()
    assert all(a["digest"] in report_a for a in first.values())


@pytest.mark.emu
def test_a_paced_rig_never_runs_ahead_of_its_speed():
    with DriveRig() as rig:
        wall0 = time.monotonic()
        rig.start(speed=0.05)
        time.sleep(1.0)
        rig.stop()
        wall_s = time.monotonic() - wall0
        # at most one slice ahead of 0.05 emulated s per wall second (a loaded machine may only fall behind)
        assert rig.time_s <= 0.05 * wall_s + rig.slice_cycles / 16e6
        assert rig.time_s > 0
    with DriveRig() as rig, pytest.raises(ParameterError, match="positive number"):
        rig.start(speed=0.0)


def _logged() -> dict:
    run = subprocess.run(
        [sys.executable, "-m", "host.cli", "logger", "start", "T1", "--seconds", "1", "--rig", "virtual", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.mark.emu
def test_a_virtual_logger_trial_twice_gives_the_same_digest():
    first, second = _logged(), _logged()
    assert len(first["digest"]) == 64 and second["digest"] == first["digest"]
    assert first["stop"]["samples"] >= 190  # a second of samples at the default rate went into what it digests


def test_one_seed_sets_every_random_source_and_a_source_s_own_seed_wins():
    from hil_sim.rig.landfish_rig import LandfishRigSettings

    default = LandfishRigSettings.from_overrides({}).seeds()
    three = LandfishRigSettings.from_overrides({"seed": 3}).seeds()
    assert set(three) == {"perturb_seed", "imu_seed", "serial_seed"} and len(set(three.values())) == 3
    assert three != default and three == LandfishRigSettings.from_overrides({"seed": 3.0}).seeds()
    assert LandfishRigSettings.from_overrides({"seed": 3, "imu_seed": 99}).seeds()["imu_seed"] == 99
    with pytest.raises(ParameterError, match="'seed' must be a whole number"):
        LandfishRigSettings.from_overrides({"seed": -1})


def test_a_wait_loop_on_the_virtual_clock_always_moves_on():
    rig = FakeRig({})
    line = RigLine(rig, rig, "virtual test")
    end = 0.0015 + 1e-12  # a deadline a hair past a slice: the last poll's timeout rounds to almost nothing
    polls = 0
    while line.now() < end:
        assert polls < 10
        line.read_line(max(0.0, end - line.now()))
        polls += 1
    assert rig.ms == 2 and line.read_line(0.0) is None and rig.ms == 2  # a zero timeout never steps


def test_a_new_line_on_the_same_chip_takes_the_place_of_the_old_one():
    rig = FakeRig({2: b"first\n", 5: b"second\n"})
    old = RigLine(rig, rig, "virtual test")
    assert old.read_line(0.01) == b"first"
    new = RigLine(rig, rig, "virtual test")  # a reconnection: the old line no longer takes the chip's bytes
    assert new.read_line(0.01) == b"second" and old.read_line(0.0) is None
    new.close()
    rig.script[8] = b"third\n"
    line = RigLine(rig, rig, "virtual test")
    assert line.read_line(0.01) == b"third"
