"""Device commands as a user meets their failures: one line on stderr, a non-zero exit, no traceback."""

import json
import os
import signal
import subprocess
import threading
import tty

import pytest
from cli_run import LANDFISH, landfish, one_line_error

from host.drive_client import DriveClient
from host.logger_client import LoggerClient
from host.protocol import LOGGER_SPEC, SPEC, crc16
from host.transport import SerialLine, TransportError


class FakeDrive:
    """A pseudo-terminal that answers `id` like a drive of another protocol version (or not at all)."""

    def __init__(self, proto: int | None):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.slave = slave
        self.path = os.ttyname(slave)
        self.proto = proto
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        buffer = b""
        while not self._stop:
            try:
                chunk = os.read(self.master, 256)
            except OSError:
                return
            buffer += chunk
            while b"\n" in buffer:
                line, buffer = buffer.split(b"\n", 1)
                if self.proto is None or not line.startswith(b"$"):
                    continue
                seq = line[1:3].decode()
                text = (
                    f"{seq} ok id board=redboard_drive fw=9.9.9 proto={self.proto} build=other "
                    "motor_counts_per_rev=3200 gear_motor_teeth=35 gear_tail_teeth=95"
                )
                os.write(self.master, f"${text}*{crc16(text.encode()):04X}\n".encode())

    def close(self):
        self._stop = True
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def fake_drive(request):
    drive = FakeDrive(request.param)
    yield drive
    drive.close()


def test_no_such_port():
    one_line_error(landfish("drive", "status", "--port", "/dev/ttyNOPE0"), "no such serial port")


def test_neither_port_nor_rig():
    one_line_error(landfish("drive", "status"), "--port PATH")


@pytest.mark.parametrize("fake_drive", [SPEC.version + 1], indirect=True)
def test_protocol_version_mismatch_is_refused(fake_drive):
    one_line_error(landfish("drive", "status", "--port", fake_drive.path), f"protocol version {SPEC.version + 1}")


@pytest.mark.parametrize("fake_drive", [None], indirect=True)
def test_silent_device_is_no_answer(fake_drive):
    one_line_error(landfish("drive", "status", "--port", fake_drive.path), "no answer from the drive")


def test_unknown_rig_setting_is_refused():
    one_line_error(landfish("drive", "status", "--rig", "virtual", "--rig-set", "warp=9"), "unknown tail drive parameter")


@pytest.mark.emu
def test_fault_reported_by_the_board_is_one_line():
    result = landfish("drive", "calibrate", "--rig", "virtual", "--rig-set", "encoder_disconnected=true")
    one_line_error(result, "ENCODER_DISCONNECTED")


@pytest.mark.emu
def test_rig_up_prints_its_port_and_serves_it():
    proc = subprocess.Popen([LANDFISH, "rig", "up", "--seconds", "20"], stdout=subprocess.PIPE, text=True)
    try:
        port = json.loads(proc.stdout.readline())["drive_port"]
        result = landfish("drive", "status", "--port", port, "--json")
        assert result.returncode == 0, result.stderr
        report = json.loads(result.stdout)
        assert report["identify"]["board"] == "redboard_drive" and report["status"]["state"] == "IDLE"
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def identify_when_booted(client, tries: int = 5):
    """The board's identity, asking again while it is still booting (a rig that runs before the host connects)."""
    for _ in range(tries - 1):
        try:
            return client.identify()
        except TransportError:
            client.poll(1.0)
    return client.identify()


@pytest.mark.emu
def test_rig_up_landfish_serves_both_boards_until_interrupted():
    proc = subprocess.Popen(
        [LANDFISH, "rig", "up", "--board", "landfish", "--json", "--seconds", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ports = json.loads(proc.stdout.readline())
        assert ports["board"] == "landfish", proc.stderr.read() if proc.poll() is not None else ports
        with (
            SerialLine(ports["drive_port"], timeout_s=2.0) as drive_line,
            SerialLine(ports["logger_port"], baud=LOGGER_SPEC.baud, timeout_s=2.0) as logger_line,
        ):
            assert identify_when_booted(DriveClient(drive_line)).board == "redboard_drive"
            assert identify_when_booted(LoggerClient(logger_line)).board == "mega_logger"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130  # Ctrl-C: the card committed, then "interrupted"
        assert proc.stderr.read() == "landfish: interrupted\n"  # --json: no other note
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)


def test_rig_up_refuses_an_unknown_setting():
    one_line_error(landfish("rig", "up", "--board", "landfish", "--rig-set", "warp=9"), "unknown virtual landfish setting")
    one_line_error(landfish("rig", "up", "--board", "logger", "--rig-set", "warp=9"), "unknown logger rig setting")


@pytest.mark.emu
def test_landfish_load_moves_the_robot():
    result = landfish(
        "drive",
        "run",
        "--rig",
        "virtual",
        "--rig-set",
        "load=landfish",
        "--freq",
        "1.5",
        "--amp-deg",
        "25",
        "--duration",
        "4",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["truth"]["x_m"] > 0.2  # the tail's wave pushed the emulated robot forward
