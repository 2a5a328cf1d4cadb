"""The tail drive train: driver -> gearmotor -> 50:1 gearbox -> 35:95 spur gears -> tail joint, on a bench or the landfish.

Equations (SI units; phi the tail angle relative to the head, positive as CW drive turns it):

    N     = N_g * 95/35 = 135.7          total ratio, rigid gears: motor angle = N phi, w = N phid
    i     = driver current(duty, pins, Ke w)                 quasi-static, see driver.py
    T_m   = e(w, Kt i) Kt i - T_f(w)                         motor-shaft torque less rotor inertia
    tau   = N T_m + tau_stop(phi, phid) - c_j phid          generalized force on phi
    J_r   = N^2 J_rotor                                      rotor inertia reflected to the joint

e is the mesh efficiency factor and T_f the friction (gearmotor.py). The two loads:

    bench (head fixed):  (I2 + m2 l2^2 + J_r) phidd = tau
    landfish:            [M11  M12      ] [udot ]   [F1      ]
                         [M21  M22 + J_r] [phidd] = [F2 + tau]

with M, F from hil_sim.model.generated_rhs.mass_forcing (form (b) with tau as its joint torque).
The motor's acceleration is N phidd. The torque the gear puts on the tail (joint_torque_nm) is
N T_m - J_r phidd. A seized motor holds phid = 0 (the landfish then moves as one rigid body, its
udot from the first row with phidd = 0, and the joint torque is what the gear must hold).

Hard stops: a one-sided penalty spring-damper beyond each stop angle,
tau_stop = -k (phi - phi_stop) - c phid, never pulling. k = 2e5 N m/rad against the reflected
inertia (about 0.053 kg m^2 at the joint) gives a contact frequency of about 300 Hz: a bounce lasts
about 1.6 ms and an impact at the tail's top speed (7.7 rad/s) penetrates 0.23 deg undamped,
0.12 deg with the default damping; the full stall torque holds it 0.002 deg deep. c is set
from a damping ratio (default 0.5) at the smaller effective joint inertia of the two stops; as the
contact ends when the torque would turn pulling, the restitution is about 0.3 (0.16 for a linear
damper that could pull).

Integration: classical RK4 with substeps no longer than max_substep_s (50 us), shortened further
when the contact (0.5 / contact frequency), its damping or the friction's stiction band would need
it; so any dt_s (100 us or 1 ms of emulated time) is stable with the stops. Deterministic.
Cost (numba kernel, Python wrapper, encoder edges): about 12 to 20 us per 1 ms step (20 substeps,
7 to 9 us of it the kernel) and about 7 us per 100 us step, on the bench and the landfish alike
(tests/test_plant.py::test_step_cost prints it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from hil_sim.errors import InputError, ParameterError
from hil_sim.model.generated_rhs import heading_rate, kinetic_energy, mass_forcing
from hil_sim.model.jit import njit
from hil_sim.params import Params, load_params
from hil_sim.plant import gearmotor
from hil_sim.plant.driver import (
    VNH5019_CS_V_PER_A,
    VNH5019_MAX_CURRENT_A,
    Vnh5019,
    bridge_mode,
    check_duty,
    sense_voltage,
    winding_current,
)
from hil_sim.plant.encoder import EdgeBuffer, EncoderEdge, angle_counts, count_levels
from hil_sim.plant.gearmotor import POLOLU_4753, friction_nm, mesh_factor
from hil_sim.settings import SettingsTable, choice, flag, number

LOADS = ("bench", "landfish")
LANDFISH_STOP_LIMIT_DEG = 90.0  # the model's D = l1 cos phi + l2 must stay well away from 0


@dataclasses.dataclass(frozen=True)
class TailDriveParams:
    """Everything the tail drive plant can vary, with the reference rig's defaults (SI units, deg).

    Friction figures are at the motor shaft: Coulomb coulomb_nm * (1 + friction_asymmetry) turning
    forward (phi increasing) and coulomb_nm * (1 - friction_asymmetry) turning backward, smoothed
    over stiction_rad_s. joint_damping_nms acts at the tail joint. The motor constants come from
    the Pololu #4753 datasheet (gearmotor.py); supply_v is the battery feeding the VNH5019.
    Values are checked on construction (TAIL_DRIVE_SETTINGS); a bad one raises ParameterError.
    """

    load: str = choice("bench", LOADS, doc="what the tail drives: the bench (head fixed) or the landfish")
    supply_v: float = number(12.0, "V", ge=0, doc="battery voltage at the VNH5019")
    start_phi_deg: float = number(0.0, "deg", doc="tail angle at power-up, between the stops")
    stop_pos_deg: float = number(40.0, "deg", doc="positive hard stop")
    stop_neg_deg: float = number(-40.0, "deg", doc="negative hard stop")
    stop_stiffness_nm_rad: float = number(2.0e5, "N m/rad", gt=0, doc="hard-stop contact stiffness")
    stop_damping_ratio: float = number(0.5, "-", ge=0, doc="hard-stop contact damping ratio")
    coulomb_nm: float = number(gearmotor.DEFAULT_COULOMB_NM, "N m", ge=0, doc="Coulomb friction at the motor shaft")
    friction_asymmetry: float = number(
        0.0, "-", gt=-1, lt=1, doc="Coulomb friction forward is (1 + this) times, backward (1 - this) times coulomb_nm"
    )
    viscous_nms: float = number(gearmotor.DEFAULT_VISCOUS_NMS, "N m s", ge=0, doc="viscous friction at the motor shaft")
    stiction_rad_s: float = number(
        gearmotor.DEFAULT_STICTION_RAD_S, "rad/s", gt=0, doc="motor speed over which the friction is smoothed"
    )
    joint_damping_nms: float = number(1.0e-3, "N m s", ge=0, doc="viscous damping at the tail joint")
    gearbox_efficiency: float = number(gearmotor.DEFAULT_GEARBOX_EFFICIENCY, "-", gt=0, le=1, doc="gearbox mesh efficiency")
    rotor_inertia_kgm2: float = number(gearmotor.DEFAULT_ROTOR_INERTIA_KGM2, "kg m^2", ge=0, doc="motor rotor inertia")
    current_limit_a: float = number(VNH5019_MAX_CURRENT_A, "A", gt=0, doc="the driver's current limit")
    cs_v_per_a: float = number(VNH5019_CS_V_PER_A, "V/A", gt=0, doc="the driver's current-sense gain")
    ideal_bridge: bool = flag(False, doc="an ideal H-bridge (no driver losses)")
    encoder_disconnected: bool = flag(False, doc="the motor encoder's wires are off (both held high)")
    motor_seized: bool = flag(False, doc="the motor cannot turn")
    max_substep_s: float = number(50e-6, "s", gt=0, doc="longest integration substep")

    def __post_init__(self):
        TAIL_DRIVE_SETTINGS.check_fields(self)
        if not self.stop_neg_deg < self.stop_pos_deg:
            raise ParameterError(
                f"stop_neg_deg ({self.stop_neg_deg}) must be below stop_pos_deg "
                f"({self.stop_pos_deg}): the stop span must be positive"
            )
        limit = LANDFISH_STOP_LIMIT_DEG if self.load == "landfish" else 180.0
        for name in ("stop_pos_deg", "stop_neg_deg"):
            if abs(getattr(self, name)) > limit:
                raise ParameterError(f"{name} must be within +-{limit:g} deg for the {self.load} load, not {getattr(self, name)}")
        if not self.stop_neg_deg <= self.start_phi_deg <= self.stop_pos_deg:
            raise ParameterError(
                f"start_phi_deg ({self.start_phi_deg}) must lie between the stops [{self.stop_neg_deg}, {self.stop_pos_deg}]"
            )

    def with_overrides(self, values: Mapping[str, object]) -> TailDriveParams:
        """A copy with some values changed; unknown names and bad values raise ParameterError."""
        return TAIL_DRIVE_SETTINGS.replace(self, values)


TAIL_DRIVE_SETTINGS = SettingsTable.of("tail drive parameter", TailDriveParams)


class BodyState(NamedTuple):
    """The landfish head's truth state: centre of mass, heading, forward speed."""

    x_m: float
    y_m: float
    theta_rad: float
    u_m_s: float


@dataclasses.dataclass(frozen=True, slots=True)
class TailDriveOutput:
    """The plant after one step: tail and motor state, encoder wires and edges, driver readings.

    motor_counts is the true 4x count of the shaft (also when the encoder is disconnected);
    encoder_a/b are the wire levels (held high by the input pull-ups when disconnected) and edges
    their transitions during the step. body is None on the bench.
    """

    t_s: float
    phi_rad: float
    phid_rad_s: float
    motor_angle_rad: float
    motor_counts: int
    encoder_a: int
    encoder_b: int
    edges: tuple[EncoderEdge, ...]
    current_a: float
    cs_v: float
    joint_torque_nm: float
    stop_torque_nm: float
    body: BodyState | None


# Indices into the plant's constant vector c.
(
    C_RATIO,
    C_KT,
    C_KE,
    C_R,
    C_ETA,
    C_JROTOR,
    C_JTAIL,
    C_COULOMB_POS,
    C_COULOMB_NEG,
    C_VISCOUS,
    C_STICTION,
    C_JOINT_DAMPING,
    C_STOP_POS,
    C_STOP_NEG,
    C_STOP_K,
    C_STOP_C,
    C_SUPPLY,
    C_ILIMIT,
    C_IDEAL,
    C_LANDFISH,
    C_SEIZED,
) = range(21)


@njit
def stop_torque(phi, phid, c):
    """Hard-stop torque on the tail (N m): a one-sided spring-damper beyond either stop, never pulling."""
    if phi > c[C_STOP_POS]:
        return min(0.0, -c[C_STOP_K] * (phi - c[C_STOP_POS]) - c[C_STOP_C] * phid)
    if phi < c[C_STOP_NEG]:
        return max(0.0, -c[C_STOP_K] * (phi - c[C_STOP_NEG]) - c[C_STOP_C] * phid)
    return 0.0


@njit
def drive_rhs(state, mode, direction, duty, c, p):
    """Derivatives of state = [x, y, theta, u, phi, phid] and (current, joint torque, stop torque).

    Returns (xdot, ydot, thetadot, udot, phid, phidd, i_a, joint_torque_nm, stop_torque_nm); the
    equations are in the module docstring. p is the landfish model vector (Params.model_vector()).
    """
    phi, phid = state[4], state[5]
    n = c[C_RATIO]
    seized = c[C_SEIZED] != 0.0
    w = 0.0 if seized else n * phid
    i = winding_current(mode, direction, duty, c[C_SUPPLY], c[C_KE] * w, c[C_R], c[C_IDEAL] != 0.0, c[C_ILIMIT])
    em = c[C_KT] * i
    t_m = mesh_factor(w, em, c[C_ETA], c[C_STICTION]) * em - friction_nm(
        w, c[C_COULOMB_POS], c[C_COULOMB_NEG], c[C_VISCOUS], c[C_STICTION]
    )
    t_stop = stop_torque(phi, phid, c)
    t_ext = t_stop - c[C_JOINT_DAMPING] * phid
    j_r = n * n * c[C_JROTOR]
    if c[C_LANDFISH] == 0.0:
        if seized:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, i, -t_ext, t_stop
        phidd = (n * t_m + t_ext) / (c[C_JTAIL] + j_r)
        return 0.0, 0.0, 0.0, 0.0, phid, phidd, i, n * t_m - j_r * phidd, t_stop
    th, u = state[2], state[3]
    m11, m12, m21, m22, f1, f2 = mass_forcing(th, u, phi, phid, p)
    if seized:
        udot = f1 / m11
        phidd = 0.0
        joint = m21 * udot - f2 - t_ext
    else:
        tau = n * t_m + t_ext
        m22r = m22 + j_r
        det = m11 * m22r - m12 * m21
        udot = (f1 * m22r - m12 * (f2 + tau)) / det
        phidd = (m11 * (f2 + tau) - m21 * f1) / det
        joint = n * t_m - j_r * phidd
    return (u * math.cos(th), u * math.sin(th), heading_rate(u, phi, phid, p), udot, phid, phidd, i, joint, t_stop)


@njit
def advance(state, n_sub, h, mode, direction, duty, c, p, trace):
    """RK4 over n_sub substeps of h; trace[j] receives the motor angle after j substeps.

    Updates state in place and returns (current, joint torque, stop torque) at the end.
    """
    ratio = c[C_RATIO]
    trace[0] = ratio * state[4]
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    mid = np.empty(6)
    for j in range(n_sub):
        d = drive_rhs(state, mode, direction, duty, c, p)
        for m in range(6):
            k1[m] = d[m]
            mid[m] = state[m] + 0.5 * h * d[m]
        d = drive_rhs(mid, mode, direction, duty, c, p)
        for m in range(6):
            k2[m] = d[m]
            mid[m] = state[m] + 0.5 * h * d[m]
        d = drive_rhs(mid, mode, direction, duty, c, p)
        for m in range(6):
            k3[m] = d[m]
            mid[m] = state[m] + h * d[m]
        d = drive_rhs(mid, mode, direction, duty, c, p)
        for m in range(6):
            state[m] += h / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + d[m])
        trace[j + 1] = ratio * state[4]
    d = drive_rhs(state, mode, direction, duty, c, p)
    return d[6], d[7], d[8]


class TailDrivePlant:
    """The emulated tail drive: step(dt_s, duty, ina, inb) maps the driver inputs over a step to physics.

    params: TailDriveParams; rig: the landfish Params (geometry, gear teeth, losses; defaults from
    hil_sim/reference_rig.toml).
    """

    def __init__(self, params: TailDriveParams = TailDriveParams(), rig: Params | None = None):
        self.params = params
        self.rig = rig if rig is not None else load_params()
        self.motor = gearmotor.motor_constants(POLOLU_4753, params.gearbox_efficiency, params.rotor_inertia_kgm2)
        self.driver = Vnh5019(params.supply_v, params.current_limit_a, params.cs_v_per_a, params.ideal_bridge)
        self.counts_per_motor_rev = self.motor.counts_per_motor_rev
        self.total_ratio = self.motor.gear_ratio * self.rig.gear_ratio
        self.counts_per_tail_rev = self.counts_per_motor_rev * self.total_ratio
        self.tail_inertia_kgm2 = self.rig.I2 + self.rig.m2 * self.rig.l2**2
        self.reflected_inertia_kgm2 = self.total_ratio**2 * params.rotor_inertia_kgm2
        self._p = self.rig.model_vector()
        self._state = np.zeros(6)
        self._state[4] = math.radians(params.start_phi_deg)
        self._c = self._constants()
        self._h_max = self._max_substep()
        self._traces: dict[int, np.ndarray] = {}
        self._edges = EdgeBuffer()
        self._t_s = 0.0

    def _constants(self) -> np.ndarray:
        """The constant vector c read by drive_rhs."""
        p, m, n = self.params, self.motor, self.total_ratio
        c = np.zeros(21)
        c[C_RATIO], c[C_KT], c[C_KE], c[C_R], c[C_ETA] = n, m.kt_nm_a, m.ke_v_s_rad, m.resistance_ohm, m.gearbox_efficiency
        c[C_JROTOR], c[C_JTAIL] = p.rotor_inertia_kgm2, self.tail_inertia_kgm2
        c[C_COULOMB_POS] = p.coulomb_nm * (1.0 + p.friction_asymmetry)
        c[C_COULOMB_NEG] = p.coulomb_nm * (1.0 - p.friction_asymmetry)
        c[C_VISCOUS], c[C_STICTION], c[C_JOINT_DAMPING] = p.viscous_nms, p.stiction_rad_s, p.joint_damping_nms
        c[C_STOP_POS], c[C_STOP_NEG] = math.radians(p.stop_pos_deg), math.radians(p.stop_neg_deg)
        c[C_STOP_K] = p.stop_stiffness_nm_rad
        c[C_STOP_C] = 2.0 * p.stop_damping_ratio * math.sqrt(p.stop_stiffness_nm_rad * self._contact_inertia(c))
        d = self.driver
        c[C_SUPPLY], c[C_ILIMIT], c[C_IDEAL] = d.supply_v, d.current_limit_a, float(d.ideal_bridge)
        c[C_LANDFISH], c[C_SEIZED] = float(p.load == "landfish"), float(p.motor_seized)
        return c

    def _contact_inertia(self, c: np.ndarray) -> float:
        """The smaller effective inertia of phi (kg m^2) at the two stops: what a stop must stop."""
        j_r = self.reflected_inertia_kgm2
        if self.params.load == "bench":
            return self.tail_inertia_kgm2 + j_r
        values = []
        for phi in (c[C_STOP_POS], c[C_STOP_NEG]):
            m11, m12, m21, m22, _, _ = mass_forcing(0.0, 0.0, phi, 0.0, self._p)
            values.append(m22 + j_r - m12 * m21 / m11)
        return min(values)

    def _max_substep(self) -> float:
        """The longest RK4 substep (s) that keeps the contact, its damping and the stiction band resolved."""
        c, j = self._c, self._contact_inertia(self._c)
        n2 = self.total_ratio**2
        w_contact = math.sqrt(c[C_STOP_K] / j)
        damping = max(
            c[C_STOP_C],
            n2
            * (max(c[C_COULOMB_POS], c[C_COULOMB_NEG]) / c[C_STICTION] + c[C_VISCOUS] + c[C_KT] * c[C_KE] / (c[C_ETA] * c[C_R])),
        )
        return min(self.params.max_substep_s, 0.5 / w_contact, j / damping)

    @property
    def t_s(self) -> float:
        """Emulated time since construction."""
        return self._t_s

    @property
    def phi_rad(self) -> float:
        """The tail angle now."""
        return float(self._state[4])

    @property
    def motor_counts(self) -> int:
        """The true 4x count of the motor shaft now."""
        return angle_counts(self.total_ratio * self._state[4], self.counts_per_motor_rev)

    @property
    def encoder_levels(self) -> tuple[int, int]:
        """(A, B) wire levels now (both high when the encoder is disconnected): the emulator's initial pins."""
        if self.params.encoder_disconnected:
            return 1, 1
        return count_levels(self.motor_counts)

    def kinetic_energy_j(self) -> float:
        """Kinetic energy of the tail (and bodies, on the landfish) plus the motor's rotor."""
        x, y, th, u, phi, phid = self._state
        rotor = 0.5 * self.reflected_inertia_kgm2 * phid**2
        if self.params.load == "bench":
            return 0.5 * self.tail_inertia_kgm2 * phid**2 + rotor
        return kinetic_energy(th, u, phi, phid, self._p) + rotor

    def pose(self) -> tuple[float, float, float, float, float, float]:
        """(x_m, y_m, theta_rad, u_m_s, phi_rad, phid_rad_s) now: the head's centre of mass, heading and speed, the tail."""
        return tuple(float(v) for v in self._state[:6])

    def turn_heading(self, delta_rad: float) -> None:
        """Turn the landfish's heading by delta_rad (a ground perturbation); its speed keeps the new heading."""
        if self.params.load != "landfish":
            raise InputError("only the landfish load has a heading")
        self._state[2] += float(delta_rad)

    def step(self, dt_s: float, duty: float, ina: bool, inb: bool, en: bool = True) -> TailDriveOutput:
        """Advance dt_s with the driver's PWM duty in [0, 1] and pins INA, INB (and ENA/ENB as en)."""
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise InputError(f"step dt_s must be a finite time > 0, not {dt_s!r}")
        duty = check_duty(duty)
        mode, direction = bridge_mode(ina, inb, en)
        n_sub = max(1, math.ceil(dt_s / self._h_max - 1e-9))
        trace = self._traces.get(n_sub)
        if trace is None:
            trace = self._traces.setdefault(n_sub, np.empty(n_sub + 1))
        current, joint, stop = advance(self._state, n_sub, dt_s / n_sub, mode, direction, duty, self._c, self._p, trace)
        self._t_s += dt_s
        s = self._state
        counts = angle_counts(self.total_ratio * s[4], self.counts_per_motor_rev)
        if self.params.encoder_disconnected:
            a, b, edges = 1, 1, ()
        else:
            a, b = count_levels(counts)
            edges = self._edges.edges(trace, self.counts_per_motor_rev)
        body = BodyState(float(s[0]), float(s[1]), float(s[2]), float(s[3])) if self.params.load == "landfish" else None
        return TailDriveOutput(
            t_s=self._t_s,
            phi_rad=float(s[4]),
            phid_rad_s=float(s[5]),
            motor_angle_rad=float(trace[n_sub]),
            motor_counts=counts,
            encoder_a=a,
            encoder_b=b,
            edges=edges,
            current_a=current,
            cs_v=sense_voltage(mode, direction, current, self.driver.cs_v_per_a),
            joint_torque_nm=joint,
            stop_torque_nm=stop,
            body=body,
        )
