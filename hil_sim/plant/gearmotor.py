"""The tail's gearmotor: Pololu item #4753 "50:1 Metal Gearmotor 37Dx70L mm 12V with 64 CPR Encoder
(Helical Pinion)", its datasheet figures and the motor constants that follow from them.

Source: pololu.com/product/4753 and the Pololu "37D Metal Gearmotors" datasheet (rev 1.2), 12 V
column for the 50:1 gearbox: no-load 200 rpm and 0.2 A, stall (extrapolated) 21 kg cm and 5.5 A,
64 counts per motor revolution. Every number below comes from that one part.

Derived (motor shaft, SI units, 12 V):

    R   = V / I_stall                          = 12 / 5.5           = 2.182 ohm
    w0  = 200 rpm * 50                         = 1047.2 rad/s at the motor
    Ke  = (V - I0 R) / w0                      = 11.564 / 1047.2    = 0.011042 V s/rad
    Kt  = T_stall / (eta N_g I_stall)          = 2.0594 / (0.68*50*5.5) = 0.011013 N m/A

The gearbox efficiency eta = 0.68 is stated, not measured: it is the value for which Kt equals Ke
(a DC machine's two constants are the same number in SI units; they agree here to 0.3 %) and it is
typical of small multi-stage spur gearboxes (about 0.9 per stage over 3 to 4 stages). A cross-check
with the datasheet's maximum-efficiency point (180 rpm, 22 kg mm, 0.66 A): the model gives
20.5 kg mm at 0.73 A there.

No-load losses: at no load the motor's torque only overcomes friction, so the friction at w0 is
eta Kt I0 = T_stall I0 / (N_g I_stall) = 1.498e-3 N m at the motor shaft. The datasheet cannot split
it; two thirds are taken as Coulomb (brushes, bearings, seals) and one third as viscous.

Rotor inertia (not on the datasheet): the 34.5 mm can holds an iron-core armature of about 21 mm
diameter and 19 mm length; as a cylinder of mean density 6000 kg/m^3 (laminations, copper, slots)
that is 40 g and J = m r^2 / 2 = 2.2e-6 kg m^2. 2.0e-6 kg m^2 is used (shaft, commutator, encoder
magnet and the first gear stage reflected to the motor are within the rounding); it is uncertain by
about a factor of two and should be fitted from a spin-down. Through 50 * 95/35 = 135.7:1 it
reflects to 0.037 kg m^2 at the tail joint, twice the tail's own 0.0165 kg m^2: the rotor, not the
tail, is most of what the drive accelerates.

Inductance (not on the datasheet) is neglected and the current is quasi-static,
i = (V - Ke w) / R. Iron-core motors of this size have L/R of roughly 0.2 to 1 ms, which is
(1) much longer than the 50 us period of 20 kHz PWM, so the current is continuous and the
PWM-averaged voltage is what the winding sees, and (2) much shorter than the mechanical time
constant J R / (Kt Ke), about 50 ms with the tail on. The one effect left out is a current lag of
under 1 ms after each duty change, below the 1 ms control period.
"""

from __future__ import annotations

import dataclasses
import math

from hil_sim.model.jit import njit

KG_CM_TO_N_M = 0.0980665
RPM_TO_RAD_S = 2.0 * math.pi / 60.0


@dataclasses.dataclass(frozen=True)
class GearmotorDatasheet:
    """Figures at the rated voltage from the Pololu #4753 datasheet (50:1 37Dx70L 12 V, 64 CPR encoder).

    Speeds and torques are at the gearbox output; the gear ratio is Pololu's nominal 50:1.
    """

    rated_v: float = 12.0
    no_load_rpm: float = 200.0
    no_load_a: float = 0.2
    stall_a: float = 5.5
    stall_torque_nm: float = 21.0 * KG_CM_TO_N_M
    gear_ratio: float = 50.0
    counts_per_motor_rev: int = 64


POLOLU_4753 = GearmotorDatasheet()

DEFAULT_GEARBOX_EFFICIENCY = 0.68  # -, chosen so that Kt = Ke (see the module docstring)
DEFAULT_ROTOR_INERTIA_KGM2 = 2.0e-6  # kg m^2, geometric estimate (see the module docstring)
COULOMB_SHARE = 2.0 / 3.0  # share of the no-load friction taken as Coulomb
DEFAULT_STICTION_RAD_S = 1.0  # rad/s at the motor shaft, 0.1 % of the no-load speed


@dataclasses.dataclass(frozen=True)
class GearmotorConstants:
    """Motor-shaft constants derived from one datasheet (SI units); see motor_constants()."""

    resistance_ohm: float
    ke_v_s_rad: float
    kt_nm_a: float
    gear_ratio: float
    gearbox_efficiency: float
    rotor_inertia_kgm2: float
    no_load_motor_rad_s: float
    no_load_friction_nm: float
    counts_per_motor_rev: int

    def steady_output_torque_nm(
        self,
        voltage_v: float,
        output_rad_s: float,
        coulomb_nm: float,
        viscous_nms: float,
        friction_asymmetry: float = 0.0,
        stiction_rad_s: float = DEFAULT_STICTION_RAD_S,
    ) -> float:
        """Torque at the gearbox output (N m) at a constant output speed with the winding at voltage_v.

        N_g (e Kt i - T_f(w)) with i = (V - Ke w) / R, w = N_g * output_rad_s: the steady torque-speed
        line, without the current limit of any driver.
        """
        w = self.gear_ratio * output_rad_s
        em = self.kt_nm_a * (voltage_v - self.ke_v_s_rad * w) / self.resistance_ohm
        coulomb_pos, coulomb_neg = coulomb_nm * (1.0 + friction_asymmetry), coulomb_nm * (1.0 - friction_asymmetry)
        loss = friction_nm(w, coulomb_pos, coulomb_neg, viscous_nms, stiction_rad_s)
        return self.gear_ratio * (mesh_factor(w, em, self.gearbox_efficiency, stiction_rad_s) * em - loss)


def motor_constants(
    sheet: GearmotorDatasheet = POLOLU_4753,
    gearbox_efficiency: float = DEFAULT_GEARBOX_EFFICIENCY,
    rotor_inertia_kgm2: float = DEFAULT_ROTOR_INERTIA_KGM2,
) -> GearmotorConstants:
    """R, Ke, Kt and the no-load friction from the datasheet, as in the module docstring."""
    resistance = sheet.rated_v / sheet.stall_a
    w0 = sheet.no_load_rpm * sheet.gear_ratio * RPM_TO_RAD_S
    ke = (sheet.rated_v - sheet.no_load_a * resistance) / w0
    kt = sheet.stall_torque_nm / (gearbox_efficiency * sheet.gear_ratio * sheet.stall_a)
    friction = gearbox_efficiency * kt * sheet.no_load_a
    return GearmotorConstants(
        resistance_ohm=resistance,
        ke_v_s_rad=ke,
        kt_nm_a=kt,
        gear_ratio=sheet.gear_ratio,
        gearbox_efficiency=gearbox_efficiency,
        rotor_inertia_kgm2=rotor_inertia_kgm2,
        no_load_motor_rad_s=w0,
        no_load_friction_nm=friction,
        counts_per_motor_rev=sheet.counts_per_motor_rev,
    )


_DEFAULT = motor_constants()
DEFAULT_COULOMB_NM = COULOMB_SHARE * _DEFAULT.no_load_friction_nm  # 9.99e-4 N m
DEFAULT_VISCOUS_NMS = (1.0 - COULOMB_SHARE) * _DEFAULT.no_load_friction_nm / _DEFAULT.no_load_motor_rad_s  # 4.77e-7


@njit
def friction_nm(w, coulomb_pos, coulomb_neg, viscous, stiction_w):
    """Motor-shaft friction torque (N m, opposing w): Coulomb per direction, smoothed, plus viscous.

    T_f = T_c(sign w) tanh(w / w_s) + b w. The tanh is the stiction band: within |w| < w_s the
    Coulomb part falls smoothly to zero, so the shaft at rest holds against no torque, and beyond a
    few w_s it is the full T_c of that direction (T_c+ for w > 0, T_c- for w < 0).
    """
    coulomb = coulomb_pos if w >= 0.0 else coulomb_neg
    return coulomb * math.tanh(w / stiction_w) + viscous * w


@njit
def mesh_factor(w, em_torque, efficiency, stiction_w):
    """Fraction of the motor's electromagnetic torque that the gearbox passes to (or draws from) the load.

    eta while the motor drives the motion (em_torque * w > 0) and at rest; 1/eta while the motion
    back-drives the motor (braking, plugging), when the mesh friction adds to the motor's torque.
    Blended over the stiction band so it is continuous: e = eta ** (1 + 2 min(0, s)),
    s = sign(em_torque) tanh(w / w_s). Either way the mesh only dissipates (Kt ~ Ke).
    """
    s = math.tanh(w / stiction_w)
    if em_torque < 0.0:
        s = -s
    return efficiency ** (1.0 + 2.0 * min(0.0, s))
