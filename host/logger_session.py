"""Opening the logger for a CLI command: a real port, or an emulated logger rig that lives as long as the command."""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

from hil_sim.errors import ParameterError
from hil_sim.rig.boards import build_rig
from host.drive_session import parse_rig_sets
from host.logger_client import LoggerClient
from host.protocol import LOGGER_SPEC
from host.rig_record import recording
from host.transport import RigLine, SerialLine, TransportError

BOOT_WAIT_S = 5.0  # emulated boot: the firmware mounts the card and probes its sensors before `boot`


@dataclasses.dataclass
class LoggerSession:
    """A connected, identified logger; rig is the emulated logger rig when there is one (for its truth)."""

    client: LoggerClient
    port: str
    rig: object | None


@contextlib.contextmanager
def open_logger(port: str | None, rig: str | None, rig_sets: list[str], reply_timeout_s: float = 2.0,
                record: Path | None = None):
    """Yield a LoggerSession on --port PATH or --rig virtual (--rig-set NAME=VALUE: LoggerRigOptions); record: write
    the virtual session's bytes there (host.rig_record)."""
    if rig is None and port is None:
        raise ParameterError("give --port PATH (see `landfish devices`) or --rig virtual")
    if rig is not None and rig != "virtual":
        raise ParameterError(f"--rig accepts only 'virtual', not '{rig}'")
    if rig is not None and port is not None:
        raise ParameterError("give either --port or --rig virtual, not both")
    if rig == "virtual":
        sets = parse_rig_sets(rig_sets)
        with build_rig("logger", sets) as virtual, recording(record, "logger", sets, virtual):
            yield connect_virtual(virtual, reply_timeout_s)
        return
    if rig_sets:
        raise ParameterError("--rig-set needs --rig virtual")
    if record is not None:
        raise ParameterError("--record needs --rig virtual (it records an emulated rig's links)")
    with SerialLine(port, baud=LOGGER_SPEC.baud, timeout_s=2.0) as line:
        client = LoggerClient(line, reply_timeout_s)
        _identify_after_reset(client)
        yield LoggerSession(client, port, None)


@contextlib.contextmanager
def connect_rig(rig, reply_timeout_s: float = 2.0):
    """Yield a LoggerSession on an emulated logger rig in this process, on its virtual clock (connect_virtual).

    The rig advances only while the client waits, or when its owner steps it (rig.step_to): tests build rigs with
    their own wheels and faults this way and script them in emulated time.
    """
    yield connect_virtual(rig, reply_timeout_s)


def connect_virtual(rig, reply_timeout_s: float = 2.0) -> LoggerSession:
    """A LoggerSession on an emulated logger rig in this process, on the rig's own clock (host.transport.RigLine):
    boot awaited, identified. Emulated time passes only while the client waits."""
    line = RigLine(rig, rig, "virtual logger", timeout_s=2.0, board="logger")
    client = LoggerClient(line, reply_timeout_s)
    client.wait_boot(BOOT_WAIT_S)
    client.identify()
    return LoggerSession(client, line.port, rig)


def _identify_after_reset(client: LoggerClient) -> None:
    """A real Mega resets when its port opens and ignores requests for about 1.5 s (its bootloader): ask again."""
    try:
        client.identify()
    except TransportError:
        client.wait_boot(3.0)
        client.identify()
