"""pytest fixtures for HIL tests on the virtual rig (a `pytest11` plugin of the installed landfish package).

A lab's test file needs nothing but these fixtures to test its own firmware build in the emulator, on the rig's
virtual clock (emulated time passes only while a client waits, so a test's outcome does not depend on the machine):

    def test_calibration_finds_the_stops(virtual_drive):
        status = virtual_drive.client.calibrate()
        assert status["span_deg"] > 70

    @pytest.mark.rig_set(stop_pos_deg=30)
    def test_a_narrow_span_is_a_fault(virtual_drive): ...

Fixtures (each a fresh rig per test, freed afterwards): virtual_drive (host.board_session.DriveSession),
virtual_logger (LoggerSession), virtual_landfish (RobotSession). Each has .rig for the truth and fault injection and
its client(s) on the rig's clock. `@pytest.mark.rig_set(NAME=VALUE, ...)` gives the rig its --rig-set settings.
--drive-elf PATH and --logger-elf PATH (or the ini options landfish_drive_elf, landfish_logger_elf) point them at a
lab's own build; the default is this checkout's. Helpers for what HIL tests assert: wait_for_state (a board's state,
in emulated time) and truth_between (the plant's truth over an interval). docs/hil-testing.md has a worked example.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hil_sim.rig.boards import build_rig
from host.board_session import DriveSession, LoggerSession, RobotSession, connect_drive, connect_logger, connect_robot

WAIT_POLL_S = 0.05  # emulated seconds between status requests while waiting for a state


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("landfish", "landfish virtual rig")
    group.addoption("--drive-elf", metavar="PATH", help="the drive firmware the virtual rig fixtures run")
    group.addoption("--logger-elf", metavar="PATH", help="the logger firmware the virtual rig fixtures run")
    parser.addini("landfish_drive_elf", "the drive firmware the virtual rig fixtures run (a path)")
    parser.addini("landfish_logger_elf", "the logger firmware the virtual rig fixtures run (a path)")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "rig_set(**settings): the virtual rig's --rig-set settings for this test")


def _elf(config: pytest.Config, board: str) -> Path | None:
    """The ELF the options or the ini name for a board, relative to the ini file's folder; None: this checkout's."""
    given = config.getoption(f"--{board}-elf")
    base = Path.cwd()
    if not given:
        given = config.getini(f"landfish_{board}_elf")
        base = Path(config.inipath).parent if config.inipath else base
    if not given:
        return None
    path = (base / given).resolve()
    if not path.is_file():
        raise pytest.UsageError(f"no {board} firmware at {path}")
    return path


def _settings(request: pytest.FixtureRequest) -> dict:
    settings: dict = {}
    for marker in reversed(list(request.node.iter_markers("rig_set"))):  # the nearest marker wins
        settings.update(marker.kwargs)
    return settings


@pytest.fixture
def virtual_drive(request: pytest.FixtureRequest) -> Iterator[DriveSession]:
    """A fresh emulated drive and its plant, connected and identified, on the rig's virtual clock."""
    with build_rig("drive", _settings(request), drive_elf=_elf(request.config, "drive")) as rig, connect_drive(rig) as session:
        yield session


@pytest.fixture
def virtual_logger(request: pytest.FixtureRequest) -> Iterator[LoggerSession]:
    """A fresh emulated logger with its card and sensors, connected and identified, on the rig's virtual clock."""
    with build_rig("logger", _settings(request), logger_elf=_elf(request.config, "logger")) as rig:
        try:
            with connect_logger(rig) as session:
                yield session
        finally:
            rig.remove_image()


@pytest.fixture
def virtual_landfish(request: pytest.FixtureRequest) -> Iterator[RobotSession]:
    """The whole virtual landfish (both boards and the robot), both connected and identified, on one virtual clock."""
    with build_rig(
        "landfish", _settings(request), drive_elf=_elf(request.config, "drive"), logger_elf=_elf(request.config, "logger")
    ) as rig:
        try:
            with connect_robot(rig) as session:
                yield session
        finally:
            rig.remove_image()


def wait_for_state(client, states: str | set[str], timeout_s: float) -> dict:
    """Poll a board's status until its state is one of states; its status then. AssertionError (with the last status)
    when timeout_s of emulated time pass first."""
    wanted = {states} if isinstance(states, str) else set(states)
    deadline = client.line.now() + timeout_s
    while True:
        status = client.status()
        if status["state"] in wanted:
            return status
        if client.line.now() >= deadline:
            raise AssertionError(f"the board stayed out of {sorted(wanted)} for {timeout_s:g} s: {status}")
        client.poll(WAIT_POLL_S)


def truth_between(rig, start_s: float, end_s: float) -> dict[str, np.ndarray]:
    """The virtual landfish's truth (LandfishRig.trajectory) over [start_s, end_s] of emulated time."""
    trajectory = rig.trajectory()
    keep = (trajectory["t_s"] >= start_s) & (trajectory["t_s"] <= end_s)
    return {name: values[keep] for name, values in trajectory.items()}
