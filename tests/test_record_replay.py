"""Record and replay (host/rig_record.py): every byte of a virtual rig's links with its slice, and the boards' firmware
run again against the recorded host bytes, reporting the first byte it answers differently."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from host.board_session import open_drive
from host.rig_record import RecordingError, RigRecorder, read_recording, replay
from host.transport import RigLine

ROOT = Path(__file__).resolve().parents[1]


class EchoRig:
    """A rig of 1 ms slices whose chip sends back, one slice later, what it was sent."""

    def __init__(self):
        self.ms = 0
        self.inbox = b""
        self.outbox = b""

    @property
    def time_s(self) -> float:
        return self.ms / 1000

    def step(self) -> None:
        self.ms += 1
        self.outbox, self.inbox = self.outbox + self.inbox, b""

    def uart_read(self, uart: int = 0) -> bytes:
        data, self.outbox = self.outbox, b""
        return data

    def uart_write(self, data: bytes, uart: int = 0) -> None:
        self.inbox += data


def test_a_recording_holds_every_byte_each_way_with_its_slice_and_exists_only_once_closed(tmp_path):
    path = tmp_path / "echo.jsonl"
    rig = EchoRig()
    recorder = RigRecorder(path, "drive", {"stop_pos_deg": 41.0})
    recorder.attach(rig)
    line = RigLine(rig, rig, "virtual echo", board="drive")
    every_byte = bytes(range(256)).replace(b"\n", b"") + b"\n"
    line.sleep(0.002)
    line.write_line(every_byte[:-1])
    assert line.read_line(0.01) == every_byte[:-1]
    assert not path.exists() and (tmp_path / "echo.jsonl.part").exists()  # a half recording is never at the path
    recorder.close()
    rec = read_recording(path)
    assert rec.header["rig"] == "drive" and rec.header["settings"] == {"stop_pos_deg": 41.0}
    assert len(rec.header["elf_sha256"]["drive"]) == 64
    assert [(c.source, c.step, c.data) for c in rec.chunks] == [("host", 2, every_byte), ("board", 3, every_byte)]
    assert rec.end_step == 3 and rec.end_cycle == 3 * 16_000


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "is not a landfish rig recording"),
        ('{"record": "landfish-rig", "version": 99, "rig": "drive"}\n', "of version 99"),
        ('{"record": "landfish-rig", "version": 1, "rig": "drive"}\n{"step": 1}\n', "line 2 is not a recorded chunk"),
        ('{"record": "landfish-rig", "version": 1, "rig": "drive"}\n', "has no end"),
    ],
)
def test_a_broken_recording_is_refused_in_one_line(tmp_path, text, message):
    path = tmp_path / "broken.jsonl"
    path.write_text(text)
    with pytest.raises(RecordingError, match=message):
        read_recording(path)
    with pytest.raises(RecordingError, match="no such recording"):
        read_recording(tmp_path / "missing.jsonl")


def _drive_session(path: Path) -> None:
    """Identify, set, calibrate, run a short gait and read the status: what a user's drive session does."""
    with open_drive(None, "virtual", [], record=path) as session:
        client = session.client
        client.set("amp_deg", 20)
        client.set("freq_hz", 1.5)
        client.calibrate()
        client.run(1.0, telemetry_hz=50)
        client.status()


@pytest.mark.emu
def test_a_drive_session_replays_byte_for_byte_and_a_changed_constant_is_found(tmp_path, firmware_variant):
    path = tmp_path / "drive.jsonl"
    _drive_session(path)
    same = replay(path)
    assert same.identical and same.divergence is None and same.elf_changed == {"drive": False}
    assert same.board_bytes["drive"] > 2000 and same.host_bytes["drive"] > 50

    # another gear set: the same commands, other counts per radian
    variant = firmware_variant("redboard_offline", DRIVE_APP_GEAR_TAIL_TEETH=96)
    changed = replay(path, drive_elf=variant)
    assert not changed.identical and changed.elf_changed == {"drive": True}
    d = changed.divergence
    assert d.board == "drive" and d.expected != d.got and d.byte_index > 0
    assert d.expected_step == d.step  # the same slice, another answer: the constant, not the timing


@pytest.mark.emu
def test_rig_replay_on_the_command_line_exits_0_when_identical_and_5_at_the_first_divergence(tmp_path, firmware_variant):
    path = tmp_path / "status.jsonl"
    cli = [sys.executable, "-m", "host.cli"]
    made = subprocess.run(
        [*cli, "drive", "status", "--rig", "virtual", "--record", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert made.returncode == 0, made.stderr
    again = subprocess.run([*cli, "rig", "replay", str(path), "--json"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["identical"] is True
    variant = firmware_variant("redboard_offline", DRIVE_APP_GEAR_TAIL_TEETH=96)
    diverged = subprocess.run(
        [*cli, "rig", "replay", str(path), "--drive-elf", str(variant)], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert diverged.returncode == 5, diverged.stderr
    assert diverged.stdout.startswith("diverged: the drive diverges at its output byte ")
    assert "differs from the recorded build" in diverged.stderr
    refused = subprocess.run(
        [*cli, "drive", "status", "--port", "/dev/null", "--record", str(tmp_path / "x.jsonl")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert refused.returncode == 1 and refused.stderr.strip() == (
        "landfish: error: --record needs --rig virtual (it records an emulated rig's links)"
    )
