"""Opening the boards: a drive, a logger or both (the robot), on serial ports or on a virtual rig in this process.

Every command that talks to boards opens them here, with one set of argument rules (rig_choice). Per board kind:
<kind>_on_port(s) opens the real board(s); <kind>_rig builds an emulated rig from its settings (a VirtualRig);
connect_<kind> opens a session on a rig the caller owns (its lines, the boot, the identify). open_drive and
open_logger apply the rules to a command's --port, --rig and --rig-set; a trial picks robot_on_ports or robot_on_rig
the same way (host.trial.trial_runner). A virtual session runs on the rig's own clock (host.transport.RigLine):
emulated time passes only while a client waits, so the same command gives the same run. An option of the virtual
sessions is a field of VirtualRig, read where the rig is built (<kind>_rig) or its lines are opened (connect_<kind>).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator, Mapping
from pathlib import Path

from hil_sim.errors import ParameterError
from hil_sim.params import Params
from hil_sim.rig import boards
from hil_sim.rig.drive_rig import DriveRig
from hil_sim.rig.landfish_rig import LandfishRig, LandfishRigSettings
from hil_sim.rig.logger_rig import LoggerRig
from host.drive_client import DriveClient
from host.logger_client import LoggerClient
from host.protocol import LOGGER_SPEC
from host.rig_record import recording
from host.transport import RigLine, SerialLine

BOOT_WAIT_S = 5.0  # an emulated board's boot message (the logger mounts its card and probes its sensors first)
LINE_TIMEOUT_S = 2.0  # a line's read timeout, on a port or a rig
BOARDS = boards.RIG_BOARDS


def parse_rig_sets(items: list[str]) -> dict[str, object]:
    """'NAME=VALUE' pairs of --rig-set: true/false, numbers, or words (load=landfish)."""
    values: dict[str, object] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise ParameterError(f"--rig-set expects NAME=VALUE, got '{item}'")
        if text.lower() in ("true", "false", "yes", "no", "on", "off"):
            values[name] = text.lower() in ("true", "yes", "on")
            continue
        try:
            values[name] = float(text)
        except ValueError:
            values[name] = text
    return values


@dataclasses.dataclass(frozen=True)
class VirtualRig:
    """`--rig virtual` and its options: the settings of the emulated boards and plant (--rig-set, parsed), and a file
    to record the session's links into (--record; host.rig_record)."""

    sets: Mapping[str, object] = dataclasses.field(default_factory=dict)
    record: Path | None = None


def rig_choice(
    rig: str | None, rig_sets: list[str], ports: Mapping[str, str | None], record: Path | None = None
) -> VirtualRig | None:
    """The rig the arguments name: a VirtualRig for `--rig virtual`, None for serial ports (every one given).

    ports maps each port option to its value ({"--port": ...}, or {"--drive-port": ..., "--logger-port": ...}).
    Refused with a ParameterError: a --rig other than virtual, ports with --rig virtual, --rig-set or --record
    without it, and neither all the ports nor --rig virtual.
    """
    names = " and ".join(ports)
    if rig is not None and rig != "virtual":
        raise ParameterError(f"--rig accepts only 'virtual', not '{rig}'")
    given = [name for name, value in ports.items() if value is not None]
    if rig == "virtual":
        if given:
            raise ParameterError(f"give either {names} or --rig virtual, not both")
        return VirtualRig(parse_rig_sets(rig_sets), record)
    if rig_sets:
        raise ParameterError("--rig-set needs --rig virtual")
    if record is not None:
        raise ParameterError("--record needs --rig virtual (it records an emulated rig's links)")
    if len(given) < len(ports):
        paths = " and ".join(f"{name} PATH" for name in ports)
        raise ParameterError(f"give {'both ' if len(ports) > 1 else ''}{paths} (see `landfish devices`) or --rig virtual")
    return None


@dataclasses.dataclass
class DriveSession:
    """A connected, identified drive; rig is the emulated rig when there is one (for its truth)."""

    client: DriveClient
    port: str
    rig: DriveRig | None


@dataclasses.dataclass
class LoggerSession:
    """A connected, identified logger; rig is the emulated logger rig when there is one (for its truth)."""

    client: LoggerClient
    port: str
    rig: LoggerRig | None


@dataclasses.dataclass
class RobotSession:
    """The robot's two connected, identified boards; rig is the virtual landfish when there is one."""

    drive: DriveClient
    logger: LoggerClient
    rig: LandfishRig | None = None


# --- the emulated rigs (built by name in hil_sim.rig.boards) ----------------------------------------------


def drive_rig(virtual: VirtualRig) -> DriveRig:
    """An emulated drive and its plant (--rig-set: TailDriveParams names)."""
    return boards.build_rig("drive", virtual.sets)


def logger_rig(virtual: VirtualRig) -> LoggerRig:
    """An emulated logger (--rig-set: LoggerRigOptions names)."""
    return boards.build_rig("logger", virtual.sets)


def landfish_settings(virtual: VirtualRig) -> LandfishRigSettings:
    """The virtual landfish's settings (--rig-set: plant, logger or landfish names); a bad name or value raises."""
    return LandfishRigSettings.from_overrides(virtual.sets)


def landfish_rig(
    virtual: VirtualRig, params: Params | None = None, drive_elf: Path | None = None, logger_elf: Path | None = None
) -> LandfishRig:
    """Both emulated boards and the landfish in lock step; the ELFs default to this checkout's builds."""
    return boards.build_rig("landfish", virtual.sets, params, drive_elf=drive_elf, logger_elf=logger_elf)


def build_rig(board: str, virtual: VirtualRig, params: Params | None = None):
    """The emulated rig of one board kind (BOARDS): a DriveRig, a LoggerRig or a LandfishRig."""
    return boards.build_rig(board, virtual.sets, params)


# --- sessions on a rig the caller owns ----------------------------------------------------------------------


def _line(rig, board: str) -> RigLine:
    """A board's link on the rig's clock (host.transport.RigLine), named for recordings."""
    return RigLine(rig, boards.rig_links(_kind(rig), rig)[board], f"virtual {board}", timeout_s=LINE_TIMEOUT_S, board=board)


def _kind(rig) -> str:
    return "landfish" if isinstance(rig, LandfishRig) else "drive" if isinstance(rig, DriveRig) else "logger"


@contextlib.contextmanager
def connect_drive(rig: DriveRig, params: Params | None = None) -> Iterator[DriveSession]:
    """A DriveSession on an emulated drive in this process, on its clock: boot awaited, identified (given params:
    against those rig constants)."""
    line = _line(rig, "drive")
    client = DriveClient(line)
    client.wait_boot(BOOT_WAIT_S)
    client.identify(params)
    yield DriveSession(client, line.port, rig)


@contextlib.contextmanager
def connect_logger(rig: LoggerRig, reply_timeout_s: float = 2.0) -> Iterator[LoggerSession]:
    """A LoggerSession on an emulated logger rig in this process, on its clock: boot awaited, identified.

    The rig advances only while the client waits, or when its owner steps it (rig.step_to): tests build rigs with
    their own wheels and faults this way and script them in emulated time.
    """
    line = _line(rig, "logger")
    client = LoggerClient(line, reply_timeout_s)
    client.wait_boot(BOOT_WAIT_S)
    client.identify()
    yield LoggerSession(client, line.port, rig)


@contextlib.contextmanager
def connect_robot(rig: LandfishRig, params: Params | None = None) -> Iterator[RobotSession]:
    """A RobotSession on a virtual landfish in this process: both links on the rig's clock, both boots awaited,
    both boards identified."""
    drive = DriveClient(_line(rig, "drive"))
    logger = LoggerClient(_line(rig, "logger"))
    drive.wait_boot(BOOT_WAIT_S)
    logger.wait_boot(BOOT_WAIT_S)
    drive.identify(params)
    logger.identify()
    yield RobotSession(drive, logger, rig)


# --- sessions on serial ports -------------------------------------------------------------------------------


@contextlib.contextmanager
def drive_on_port(port: str, params: Params | None = None) -> Iterator[DriveSession]:
    """A DriveSession on a real drive's serial port, identified."""
    with SerialLine(port, timeout_s=LINE_TIMEOUT_S) as line:
        client = DriveClient(line)
        client.identify(params)
        yield DriveSession(client, port, None)


@contextlib.contextmanager
def logger_on_port(port: str, reply_timeout_s: float = 2.0) -> Iterator[LoggerSession]:
    """A LoggerSession on a real logger's serial port, identified after the reset the opening causes."""
    with SerialLine(port, baud=LOGGER_SPEC.baud, timeout_s=LINE_TIMEOUT_S) as line:
        client = LoggerClient(line, reply_timeout_s)
        client.identify_after_reset()
        yield LoggerSession(client, port, None)


@contextlib.contextmanager
def robot_on_ports(drive_port: str, logger_port: str, params: Params | None = None) -> Iterator[RobotSession]:
    """The robot's two boards on their serial ports, identified (the logger after the reset the opening causes)."""
    with (
        SerialLine(drive_port, timeout_s=LINE_TIMEOUT_S) as drive_line,
        SerialLine(logger_port, baud=LOGGER_SPEC.baud, timeout_s=LINE_TIMEOUT_S) as logger_line,
    ):
        drive, logger = DriveClient(drive_line), LoggerClient(logger_line)
        drive.identify(params)
        logger.identify_after_reset()
        yield RobotSession(drive, logger, None)


# --- sessions on a fresh rig --------------------------------------------------------------------------------


@contextlib.contextmanager
def robot_on_rig(
    virtual: VirtualRig,
    params: Params | None = None,
    drive_elf: Path | None = None,
    logger_elf: Path | None = None,
    record: Path | None = None,
) -> Iterator[RobotSession]:
    """A fresh virtual landfish, both boards connected and identified (and recorded into record, or virtual.record);
    freed afterwards, its temporary card too."""
    record = record or virtual.record
    with landfish_rig(virtual, params, drive_elf, logger_elf) as rig:
        try:
            with (
                recording(record, "landfish", dict(virtual.sets), rig, params, drive_elf, logger_elf),
                connect_robot(rig, params) as session,
            ):
                yield session
        finally:
            rig.remove_image()


# --- what a command opens: its arguments' rules, then the ports or a rig ------------------------------------


@contextlib.contextmanager
def open_drive(
    port: str | None, rig: str | None, rig_sets: list[str], params: Params | None = None, record: Path | None = None
) -> Iterator[DriveSession]:
    """A DriveSession on --port PATH or --rig virtual (--rig-set: the plant's values; --record FILE: its links
    recorded); the rig is freed afterwards."""
    virtual = rig_choice(rig, rig_sets, {"--port": port}, record)
    if virtual is None:
        with drive_on_port(port, params) as session:
            yield session
        return
    with (
        drive_rig(virtual) as emulated,
        recording(virtual.record, "drive", dict(virtual.sets), emulated),
        connect_drive(emulated, params) as session,
    ):
        yield session


@contextlib.contextmanager
def open_logger(
    port: str | None, rig: str | None, rig_sets: list[str], reply_timeout_s: float = 2.0, record: Path | None = None
) -> Iterator[LoggerSession]:
    """A LoggerSession on --port PATH or --rig virtual (--rig-set: LoggerRigOptions; --record FILE: its link
    recorded); the rig is freed afterwards."""
    virtual = rig_choice(rig, rig_sets, {"--port": port}, record)
    if virtual is None:
        with logger_on_port(port, reply_timeout_s) as session:
            yield session
        return
    with logger_rig(virtual) as emulated:
        try:
            with (
                recording(virtual.record, "logger", dict(virtual.sets), emulated),
                connect_logger(emulated, reply_timeout_s) as session,
            ):
                yield session
        finally:
            emulated.remove_image()


def open_rig_ports(board: str, rig) -> dict[str, str]:
    """A rig's UARTs as pseudo-terminals, for clients in other processes: {"drive_port": ...} and/or
    {"logger_port": ...} (build_rig's board kinds)."""
    if board == "landfish":
        drive_port, logger_port = rig.open_ports()
        return {"drive_port": drive_port, "logger_port": logger_port}
    return {f"{board}_port": rig.open_port()}
