"""The emulated rigs by name (drive, logger, landfish): one way to build each from its settings, and its boards' links."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from hil_sim.errors import ParameterError
from hil_sim.params import Params
from hil_sim.plant.tail_drive import TailDriveParams
from hil_sim.rig.drive_rig import DriveRig
from hil_sim.rig.landfish_rig import LandfishRig, LandfishRigSettings
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions

RIG_BOARDS = ("drive", "logger", "landfish")


def build_rig(
    board: str,
    settings: Mapping[str, object] | None = None,
    params: Params | None = None,
    drive_elf: Path | None = None,
    logger_elf: Path | None = None,
):
    """The emulated rig a board name stands for, from its --rig-set values (already parsed) and, for the landfish, the
    robot's parameters; the ELFs default to this checkout's builds. A bad name or value raises ParameterError before
    any chip is made."""
    values = dict(settings or {})
    if board == "drive":
        return DriveRig(TailDriveParams().with_overrides(values), elf=drive_elf)
    if board == "logger":
        return LoggerRig(LoggerRigOptions().with_overrides(values), elf=logger_elf)
    if board == "landfish":
        return LandfishRig(LandfishRigSettings.from_overrides(values), params, drive_elf=drive_elf, logger_elf=logger_elf)
    raise ParameterError(f"unknown board '{board}' (one of {', '.join(RIG_BOARDS)})")


def rig_links(board: str, rig) -> dict[str, object]:
    """Each board's serial link on the rig, by board name, in the order a host attaches them: objects with
    uart_read() and uart_write() (a chip, or the logger rig with its serial faults)."""
    if board == "drive":
        return {"drive": rig.chip}
    if board == "logger":
        return {"logger": rig}
    if board == "landfish":
        return {"drive": rig.drive.chip, "logger": rig.logger}
    raise ParameterError(f"unknown board '{board}' (one of {', '.join(RIG_BOARDS)})")


def card_image_of(board: str, settings: Mapping[str, object]) -> Path | None:
    """The card image a rig's settings name (card_image=FILE), or None for a fresh temporary card."""
    if board == "drive":
        return None
    image = str(settings.get("card_image", "") or "")
    return Path(image) if image else None
