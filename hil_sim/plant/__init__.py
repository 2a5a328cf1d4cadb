"""What is outside the chips: the tail drive's driver, gearmotor, encoder and load; pure physics, no emulator."""

from hil_sim.plant.driver import Vnh5019, bridge_mode
from hil_sim.plant.encoder import EncoderEdge, encoder_edges
from hil_sim.plant.gearmotor import POLOLU_4753, GearmotorConstants, GearmotorDatasheet, motor_constants
from hil_sim.plant.tail_drive import BodyState, TailDriveOutput, TailDriveParams, TailDrivePlant

__all__ = [
    "POLOLU_4753",
    "BodyState",
    "EncoderEdge",
    "GearmotorConstants",
    "GearmotorDatasheet",
    "TailDriveOutput",
    "TailDriveParams",
    "TailDrivePlant",
    "Vnh5019",
    "bridge_mode",
    "encoder_edges",
    "motor_constants",
]
