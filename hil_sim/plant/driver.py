"""The motor driver: an ST VNH5019A-E full H-bridge (as on Pololu's VNH5019 boards), PWM-averaged.

Inputs are the PWM duty in [0, 1], the direction pins INA and INB and the enable pins (DIAGA/ENA,
DIAGB/ENB, pulled high; taken together as `en`). Datasheet truth table (Doc ID 15701, Table 11),
and how each row is modelled at 20 kHz PWM, where the winding's L/R is much longer than a PWM
period (see gearmotor.py), so the current is continuous and follows the averaged voltage:

    en = 0            outputs high-impedance       i = 0 (coast)
    INA=1, INB=0      CW: OUTA=H, OUTB=L          V = +duty * Vsupply
    INA=0, INB=1      CCW: OUTA=L, OUTB=H         V = -duty * Vsupply
    INA=1, INB=1      brake to VCC (high sides)   V = 0, winding shorted: i = -Ke w / R
    INA=0, INB=0      brake to GND (low sides)    i = -duty * Ke w / R

A 0 on PWM turns off both low-side switches (datasheet section 2.4). So in brake to GND the winding
is shorted only while PWM is high (duty 0 is a coast, duty 1 a full brake: Pololu's library uses it
as a variable brake); the current, linear in duty, is the upper bound of that braking. In CW/CCW the
off phase recirculates the current through a high side and the other high side's body diode, which
carries current in the driving direction only: unless `ideal_bridge`, a current against the driving
direction (the duty lowered below the back-EMF: regenerative braking) cannot be sustained and the
average current stays at 0; only back-driven beyond full-voltage speed does the current reverse,
through the diodes, as i = (+-Vsupply - Ke w) / R. With `ideal_bridge` the averaged V holds for
either current sign (a synchronous bridge).

Neglected: the MOSFET on-resistance (about 0.1 ohm for the bridge vs. the motor's 2.2 ohm), dead
time and body-diode drops, and, in high impedance, diode conduction (needs |Ke w| > Vsupply + 1.4 V,
faster than the motor can turn at 12 V).

Current sense: CS sources I_out / K (K about 7000) into the board's resistor; Pololu's VNH5019
boards give about 140 mV/A. It senses the high-side current, so it reads the current in the driving
direction in CW/CCW and nothing (high impedance, 0 V) in the brake modes or against the direction.
"""

from __future__ import annotations

import dataclasses

from hil_sim.errors import InputError
from hil_sim.model.jit import njit

BRIDGE_HIGH_Z = 0  # outputs off
BRIDGE_DRIVE = 1  # CW or CCW, direction +1 or -1
BRIDGE_BRAKE_VCC = 2  # INA = INB = 1
BRIDGE_BRAKE_GND = 3  # INA = INB = 0

VNH5019_CS_V_PER_A = 0.140  # V/A on Pololu's VNH5019 boards
VNH5019_MAX_CURRENT_A = 30.0  # A, the VNH5019's maximum continuous output current


def bridge_mode(ina: bool, inb: bool, en: bool = True) -> tuple[int, int]:
    """(mode, direction) from the pins per the truth table; direction is +1 (CW), -1 (CCW) or 0."""
    if not en:
        return BRIDGE_HIGH_Z, 0
    if ina and not inb:
        return BRIDGE_DRIVE, 1
    if inb and not ina:
        return BRIDGE_DRIVE, -1
    return (BRIDGE_BRAKE_VCC, 0) if ina else (BRIDGE_BRAKE_GND, 0)


@njit
def winding_current(mode, direction, duty, supply_v, emf_v, resistance_ohm, ideal_bridge, current_limit_a):
    """PWM-averaged winding current (A, positive drives the motor CW) for a back-EMF emf_v = Ke w."""
    if mode == BRIDGE_HIGH_Z:
        return 0.0
    if mode == BRIDGE_BRAKE_VCC:
        i = -emf_v / resistance_ohm
    elif mode == BRIDGE_BRAKE_GND:
        i = -duty * emf_v / resistance_ohm
    else:
        i = (direction * duty * supply_v - emf_v) / resistance_ohm
        if not ideal_bridge and direction * i < 0.0:
            full = (direction * supply_v - emf_v) / resistance_ohm
            i = full if direction * full < 0.0 else 0.0
    return max(-current_limit_a, min(current_limit_a, i))


@njit
def sense_voltage(mode, direction, current_a, cs_v_per_a):
    """CS pin voltage (V): the high-side current in the driving direction times the board's gain."""
    if mode != BRIDGE_DRIVE:
        return 0.0
    return cs_v_per_a * max(0.0, direction * current_a)


@dataclasses.dataclass(frozen=True)
class Vnh5019:
    """One VNH5019A-E channel fed from the battery (supply_v), as the plant's driver."""

    supply_v: float = 12.0
    current_limit_a: float = VNH5019_MAX_CURRENT_A
    cs_v_per_a: float = VNH5019_CS_V_PER_A
    ideal_bridge: bool = False

    def current_a(self, duty: float, ina: bool, inb: bool, emf_v: float, resistance_ohm: float, en: bool = True) -> float:
        """Averaged winding current for the pins, the duty and the motor's back-EMF."""
        mode, direction = bridge_mode(ina, inb, en)
        return winding_current(
            mode, direction, check_duty(duty), self.supply_v, emf_v, resistance_ohm, self.ideal_bridge, self.current_limit_a
        )

    def cs_v(self, ina: bool, inb: bool, current_a: float, en: bool = True) -> float:
        """CS pin voltage for a winding current."""
        mode, direction = bridge_mode(ina, inb, en)
        return sense_voltage(mode, direction, current_a, self.cs_v_per_a)


def check_duty(duty: float) -> float:
    """The duty as a float, refused unless finite and within [0, 1]."""
    duty = float(duty)
    if not 0.0 <= duty <= 1.0:  # also refuses NaN
        raise InputError(f"PWM duty must be within [0, 1], not {duty!r}")
    return duty
