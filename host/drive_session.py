"""Opening a drive for a CLI command: a real port, or an emulated rig that lives as long as the command."""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

from hil_sim.errors import ParameterError
from hil_sim.rig.boards import build_rig, rig_links
from host.drive_client import DriveClient
from host.rig_record import recording
from host.transport import RigLine, SerialLine

BOOT_WAIT_S = 5.0  # an emulated drive's boot message comes within milliseconds; this is a hang guard


def parse_rig_sets(items: list[str]) -> dict[str, object]:
    """'NAME=VALUE' pairs for the virtual rig's plant: true/false, numbers, or words (load=landfish)."""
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


@dataclasses.dataclass
class DriveSession:
    """A connected, identified drive; rig is the emulated rig when there is one (for its truth)."""

    client: DriveClient
    port: str
    rig: object | None


@contextlib.contextmanager
def open_drive(port: str | None, rig: str | None, rig_sets: list[str], params=None, record: Path | None = None):
    """Yield a DriveSession on --port PATH or --rig virtual; the rig is freed afterwards.

    A virtual drive runs in this process on its own clock (host.transport.RigLine): emulated time passes only while
    the client waits, so the same command gives the same run. record: write the session's bytes there
    (host.rig_record; virtual only).
    """
    if rig is None and port is None:
        raise ParameterError("give --port PATH (see `landfish devices`) or --rig virtual")
    if rig is not None and rig != "virtual":
        raise ParameterError(f"--rig accepts only 'virtual', not '{rig}'")
    if rig is not None and port is not None:
        raise ParameterError("give either --port or --rig virtual, not both")
    if rig == "virtual":
        sets = parse_rig_sets(rig_sets)
        with build_rig("drive", sets) as virtual, recording(record, "drive", sets, virtual):
            line = RigLine(virtual, rig_links("drive", virtual)["drive"], "virtual drive", timeout_s=2.0, board="drive")
            client = DriveClient(line)
            client.wait_boot(BOOT_WAIT_S)
            client.identify(params)
            yield DriveSession(client, line.port, virtual)
        return
    if rig_sets:
        raise ParameterError("--rig-set needs --rig virtual")
    if record is not None:
        raise ParameterError("--record needs --rig virtual (it records an emulated rig's links)")
    with SerialLine(port, timeout_s=2.0) as line:
        client = DriveClient(line)
        client.identify(params)
        yield DriveSession(client, port, None)
