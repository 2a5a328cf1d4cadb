"""The emulated tail drive: the real RedBoard ELF in simavr, in lock step with the gearmotor and tail plant.

Each slice (default 500 us of emulated time) reads the driver inputs the firmware sets (OCR1A /
ICR1 for the PWM duty, the INA/INB pins), advances the plant over the slice, queues the motor
encoder's edges at the exact cycles they occur within it (on the ENC_A and ENC_B pins), then runs
the chip to the slice's end. The pins are drive_hw.h's (hil_sim/board_pins.py): PD7/PB0 for
INA/INB, PD2/PD3 for the encoder, PD4 for RUN on the reference rig. The plant never sees the
future of the firmware: the duty is the one in force at the slice's start, and the firmware
changes it at most once per 1 ms control tick.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from hil_sim.board_pins import DRIVE_PINS
from hil_sim.emu import Chip
from hil_sim.errors import LandfishError
from hil_sim.params import Params
from hil_sim.plant.encoder import CHANNEL_A
from hil_sim.plant.tail_drive import TailDriveOutput, TailDriveParams, TailDrivePlant
from hil_sim.rig.background import BackgroundRig

F_CPU_HZ = 16_000_000
DEFAULT_SLICE_S = 500e-6  # half the firmware's 1 ms control period
REPO_ROOT = Path(__file__).resolve().parents[2]
FIRMWARE_ENV = "redboard_offline"

# ATmega328P data-space addresses (datasheet, register summary).
PORT_REGISTERS = {"B": 0x25, "C": 0x28, "D": 0x2B}
TCCR1A = 0x80
ICR1L = 0x86
OCR1AL = 0x88
COM1A1 = 7
PIN_ENC_A, PIN_ENC_B, PIN_INA, PIN_INB, PIN_RUN = (DRIVE_PINS[n] for n in ("ENC_A", "ENC_B", "INA", "INB", "RUN"))
INPUT_PORTS = sorted({pin.port for pin in (PIN_INA, PIN_INB, PIN_RUN)})
ADC_CURRENT_SENSE = 0  # A0: the VNH5019's CS output (drive_hw.cpp's ADMUX channel)


def find_drive_firmware() -> Path:
    """The RedBoard ELF: $LANDFISH_DRIVE_ELF, else the offline build in this checkout."""
    path = Path(os.environ.get("LANDFISH_DRIVE_ELF", REPO_ROOT / ".pio" / "build" / FIRMWARE_ENV / "firmware.elf"))
    if not path.is_file():
        raise LandfishError(f"drive firmware not found at {path}: build it with `make firmware`")
    return path


@dataclasses.dataclass(frozen=True)
class DriveInputs:
    """What the firmware drives the motor driver with."""

    duty: float  # PWM duty in [0, 1]
    ina: bool
    inb: bool
    run_line: bool


class DriveRig(BackgroundRig):
    """One emulated RedBoard and its plant. Use step_to(time) to advance, or start() to run in a thread."""

    thread_name = "drive-rig"

    def __init__(
        self,
        plant_params: TailDriveParams | None = None,
        elf: Path | None = None,
        slice_s: float = DEFAULT_SLICE_S,
        eeprom: bytes | None = None,
        rig_params: Params | None = None,
    ):
        self.plant = TailDrivePlant(plant_params or TailDriveParams(), rig_params)
        self.chip = Chip("atmega328p", F_CPU_HZ, elf or find_drive_firmware())
        if eeprom is not None:
            self.chip.eeprom_write(eeprom)
        self.slice_cycles = max(1, round(slice_s * F_CPU_HZ))
        self.last: TailDriveOutput | None = None
        a, b = self.plant.encoder_levels
        self.chip.set_pin(*PIN_ENC_A, a)
        self.chip.set_pin(*PIN_ENC_B, b)
        # (emulated s, true phi rad) after every slice, for comparing the firmware's view with the truth.
        self.history: collections.deque[tuple[float, float]] = collections.deque(maxlen=2_000_000)
        super().__init__()

    # ---- lock step
    def inputs(self) -> DriveInputs:
        """The driver inputs as the firmware sets them now (output pins read from their PORT registers)."""
        read = self.chip.read_reg
        top = read(ICR1L) | read(ICR1L + 1) << 8
        connected = read(TCCR1A) >> COM1A1 & 1
        compare = read(OCR1AL) | read(OCR1AL + 1) << 8
        duty = min(1.0, compare / (top + 1)) if connected and top > 0 else 0.0
        ports = {port: read(PORT_REGISTERS[port]) for port in INPUT_PORTS}
        ina, inb, run = (bool(ports[pin.port] >> pin.bit & 1) for pin in (PIN_INA, PIN_INB, PIN_RUN))
        return DriveInputs(duty, ina, inb, run)

    def step(self) -> TailDriveOutput:
        """Advance one slice: plant first over the slice, then the chip through it with the edges."""
        with self._lock:
            start = self.chip.cycle
            drive = self.inputs()
            out = self.plant.step(self.slice_cycles / F_CPU_HZ, drive.duty, drive.ina, drive.inb)
            for edge in out.edges:
                cycle = start + max(1, round(edge.t_frac * self.slice_cycles))
                self.chip.schedule_edge(cycle, *(PIN_ENC_A if edge.channel == CHANNEL_A else PIN_ENC_B), edge.level)
            self.chip.set_adc_mv(ADC_CURRENT_SENSE, 1000.0 * out.cs_v)  # the VNH5019's CS output on A0
            self.chip.run_until(start + self.slice_cycles)
            self.last = out
            self.history.append((self.chip.time_s, out.phi_rad))
            return out

    def step_to(self, time_s: float) -> TailDriveOutput | None:
        """Advance whole slices until the emulated time reaches time_s."""
        target = round(time_s * F_CPU_HZ)
        while self.chip.cycle + self.slice_cycles <= target:
            self.step()
        return self.last

    @property
    def time_s(self) -> float:
        """Emulated time since power-up."""
        return self.chip.time_s

    # ---- background running, for a host that talks to the pseudo-terminal
    def open_port(self) -> str:
        """Expose the RedBoard's UART as a pseudo-terminal; returns its path."""
        return self.chip.open_pty()

    def truth(self) -> dict:
        """The plant's ground truth now (SI units and degrees)."""
        with self._lock:
            out = self.last
            t = self.chip.time_s
        if out is None:
            return {"t_s": t}
        truth = {
            "t_s": t,
            "phi_deg": math.degrees(out.phi_rad),
            "stops_center_deg": self.true_center_deg,
            "phi_from_center_deg": math.degrees(out.phi_rad) - self.true_center_deg,
            "phid_deg_s": math.degrees(out.phid_rad_s),
            "motor_counts": out.motor_counts,
            "current_a": out.current_a,
        }
        if out.body is not None:
            truth.update(x_m=out.body.x_m, y_m=out.body.y_m, theta_rad=out.body.theta_rad, u_m_s=out.body.u_m_s)
        return truth

    @property
    def true_center_deg(self) -> float:
        """The middle of the hard stops: where a perfect calibration puts phi = 0."""
        return 0.5 * (self.plant.params.stop_pos_deg + self.plant.params.stop_neg_deg)

    def true_tracking_errors_deg(self, references: list[tuple[int, float]]) -> list[float]:
        """True tail angle (from the stops' middle) minus the firmware's reference, at each (t_ms, phi_ref_deg).

        The firmware's millisecond clock counts from its reset, which is the emulation's time zero.
        """
        with self._lock:
            times = np.array([t for t, _ in self.history])
            phis = np.degrees(np.array([p for _, p in self.history]))
        if times.size == 0 or not references:
            return []
        t_ref = np.array([t_ms / 1000.0 for t_ms, _ in references])
        true_phi = np.interp(t_ref, times, phis) - self.true_center_deg
        return [float(v) for v in true_phi - np.array([r for _, r in references])]

    def close(self) -> None:
        """Stop and free the emulated chip."""
        self.stop()
        self.chip.close()
