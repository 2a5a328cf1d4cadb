"""The virtual landfish: both boards' real firmware in one lock step with the landfish itself.

Each step (1 ms of emulated time, the logger's slice) runs:

1. the RedBoard and its plant for two 500 us slices (DriveRig): the firmware's PWM drives the
   gearmotor, whose torque drives the torque-driven two-body model (TailDrivePlant, landfish load);
   optional ground perturbations turn the heading after each slice;
2. the wheels: after every drive slice each wheel's contact point has rolled along its body's
   heading; the rolled distances become the three wheel encoders' edges at their exact cycles
   (RolledWheels: linear between the 500 us knots, the edges from a compiled kernel);
3. the RUN line: the RedBoard's PD4 changes, traced at their exact cycles, are queued on the
   Mega's PK6 at those same cycles (both chips count cycles from the same power-up; the pins are
   the boards' headers', hil_sim/board_pins.py);
4. the Mega logger for the same 1 ms (LoggerRig), its I2C parts fed with the plant's state at the
   slice's start: the joint angle (AS5600) and each body's specific force, angular rate and
   magnetic field (BodyImus; per-unit bias, noise and misalignment in the LSM9DS1 models).

The plant runs ahead of the logger by at most one step, so every edge is queued in the logger's future.
The truth (both bodies' trajectories, phi, the RUN edges) is kept at every drive slice.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hil_sim.board_pins import DRIVE_PINS
from hil_sim.errors import ParameterError
from hil_sim.params import Params, load_params
from hil_sim.plant.body_imu import BodyImus, SensorInputs, imu_unit_errors
from hil_sim.plant.body_wheels import counts_per_metre
from hil_sim.plant.ground import GroundPerturbations
from hil_sim.plant.tail_drive import TAIL_DRIVE_SETTINGS, TailDriveOutput, TailDriveParams
from hil_sim.plant.wheels import RolledWheels
from hil_sim.rig.background import BackgroundRig
from hil_sim.rig.drive_rig import F_CPU_HZ, DriveRig
from hil_sim.rig.logger_rig import LOGGER_RIG_SETTINGS, LoggerRig, LoggerRigOptions
from hil_sim.settings import Setting, SettingsTable, flag, number, whole

STEP_S = 1e-3  # the logger's slice
DRIVE_SLICES = 2  # drive slices per step (500 us each: half the drive's control period)
DRIVE_RUN_PIN = DRIVE_PINS["RUN"]  # PD4, queued on the logger's RUN pin (PK6)
SEED_NAMES = ("perturb_seed", "imu_seed", "serial_seed")  # every random source of a virtual landfish
TRUTH_COLUMNS = ("t_s", "x_m", "y_m", "theta_rad", "u_m_s", "phi_rad", "phid_rad_s", "x2_m", "y2_m")


@dataclasses.dataclass(frozen=True)
class LandfishRigOptions:
    """What `--rig-set` can change on the landfish itself (the drive plant and the logger have their own names).

    perturb: ground perturbations on (seeded by perturb_seed): a random walk of the heading of
    heading_sigma_rad_s per square root of a second, and bumps (half-sine vertical pulses of bump_accel_m_s2,
    bump_rate_hz on average). imu_seed seeds the IMUs' per-unit bias, misalignment and noise; imu_errors off
    makes them ideal. Checked on construction (LANDFISH_RIG_SETTINGS).
    """

    perturb: bool = flag(False, doc="ground perturbations on: the heading's random walk and the bumps")
    perturb_seed: int = whole(1, "", ge=0, doc="seed of the ground perturbations")
    heading_sigma_rad_s: float = number(0.01, "rad/s^0.5", ge=0, doc="the heading's random walk, per square root of a second")
    bump_rate_hz: float = number(0.5, "Hz", ge=0, doc="mean rate of the bumps")
    bump_accel_m_s2: float = number(1.5, "m/s^2", ge=0, doc="peak vertical acceleration of a bump")
    imu_errors: bool = flag(True, doc="the IMUs have their per-unit bias, misalignment and noise (off: ideal)")
    imu_seed: int = whole(7, "", ge=0, doc="seed of the IMUs' errors")

    def __post_init__(self):
        LANDFISH_RIG_SETTINGS.check_fields(self)

    def ground(self) -> GroundPerturbations | None:
        """The ground perturbations, or None when off."""
        if not self.perturb:
            return None
        return GroundPerturbations(
            self.perturb_seed,
            heading_rate_sigma_rad_s=self.heading_sigma_rad_s,
            bump_rate_hz=self.bump_rate_hz,
            bump_accel_m_s2=self.bump_accel_m_s2,
        )


LANDFISH_RIG_SETTINGS = SettingsTable.of("virtual landfish setting", LandfishRigOptions)
SEED_SETTING = Setting(
    "whole",
    low=0,
    name="seed",
    doc="seeds every random source at once, each its own stream (a source's own seed, given too, wins)",
)
# The plant and logger names the landfish rig sets itself, which --rig-set cannot reach.
RIG_SET_HIDDEN = {"plant": ("load",), "logger": ("slice_ms", "run_at_s", "run_off_s")}


def rig_set_groups() -> tuple[tuple[str, SettingsTable, tuple[str, ...]], ...]:
    """(group, its table, its names --rig-set cannot reach) for the three groups of a virtual landfish."""
    return (
        ("plant", TAIL_DRIVE_SETTINGS, RIG_SET_HIDDEN["plant"]),
        ("logger", LOGGER_RIG_SETTINGS, RIG_SET_HIDDEN["logger"]),
        ("landfish", LANDFISH_RIG_SETTINGS, ()),
    )


@dataclasses.dataclass(frozen=True)
class LandfishRigSettings:
    """The three groups of settings of a virtual landfish: drive plant, logger, landfish."""

    plant: TailDriveParams
    logger: LoggerRigOptions
    landfish: LandfishRigOptions

    @classmethod
    def from_overrides(cls, values: Mapping[str, object]) -> LandfishRigSettings:
        """Each NAME=VALUE to the group that has the name; unknown names raise ParameterError listing all.

        seed=N seeds every random source at once (the ground perturbations, the IMUs' errors, the serial faults) with
        its own stream derived from N; a source's own seed name, given too, wins for that source.
        """
        values = dict(values)
        if "seed" in values:
            seed = SEED_SETTING.check(values.pop("seed"), LANDFISH_RIG_SETTINGS.what)
            for offset, name in enumerate(SEED_NAMES):
                values.setdefault(name, seed * len(SEED_NAMES) + offset)
        groups = rig_set_groups()
        chosen: dict[str, dict[str, object]] = {group: {} for group, _, _ in groups}
        for name, value in values.items():
            for group, table, hidden in groups:
                if name in table and name not in hidden:
                    chosen[group][name] = value
                    break
            else:
                known = {n for _, table, hidden in groups for n in table if n not in hidden} | {SEED_SETTING.name}
                raise ParameterError(f"unknown {LANDFISH_RIG_SETTINGS.what} '{name}' (known: {', '.join(sorted(known))})")
        return cls(
            TailDriveParams(load="landfish").with_overrides(chosen["plant"]),
            LoggerRigOptions().with_overrides(chosen["logger"]),
            LandfishRigOptions(**chosen["landfish"]),
        )

    def seeds(self) -> dict[str, int]:
        """Every random source's seed: with the settings, all a virtual run takes that is not its command line."""
        return {
            "perturb_seed": self.landfish.perturb_seed,
            "imu_seed": self.landfish.imu_seed,
            "serial_seed": self.logger.serial_seed,
        }


class LandfishRig(BackgroundRig):
    """Both emulated boards and the landfish in lock step. step_to(time) or start()/stop(); ports for the host.

    Parameters
    ----------
    settings : LandfishRigSettings or None
        Drive plant (load is always the landfish), logger faults and card, perturbations and IMU errors.
    params : Params or None
        The rig constants (geometry, wheels, losses) shared by the plant, the wheels and the IMUs.
    drive_elf, logger_elf, image : the firmware ELFs (default: this checkout's offline builds) and a card image.
    """

    thread_name = "landfish-rig"

    def __init__(
        self,
        settings: LandfishRigSettings | None = None,
        params: Params | None = None,
        drive_elf: Path | None = None,
        logger_elf: Path | None = None,
        image: str | Path | None = None,
    ):
        self.settings = settings or LandfishRigSettings.from_overrides({})
        self.params = params or load_params()
        opts = self.settings.landfish
        self.ground = opts.ground()
        self.imus = BodyImus(self.params)
        self.wheels = RolledWheels(counts_per_metre(self.params))  # front left, front right, rear
        self.drive = DriveRig(self.settings.plant, elf=drive_elf, slice_s=STEP_S / DRIVE_SLICES, rig_params=self.params)
        try:
            self.drive.chip.trace_pin(*DRIVE_RUN_PIN)
            self._rows: list[tuple] = []
            self._pose = (0.0, *self.drive.plant.pose())
            self._record(*self._pose, self._contact_points(self._pose)[0][2])
            self._inputs = self._measured(self._pose)
            errors = imu_unit_errors(opts.imu_seed) if opts.imu_errors else None
            self.logger = LoggerRig(
                self.settings.logger,
                wheels=self.wheels,
                sensor_inputs=self._sensor_inputs,
                image=image,
                elf=logger_elf,
                imu_errors=errors,
            )
        except BaseException:
            self.drive.close()
            raise
        self.run_edges: list[tuple[float, int]] = []  # (s, level) of every RUN change the drive made
        super().__init__()

    # ---- the plant's state as the rest of the rig needs it
    def _pose_of(self, out: TailDriveOutput) -> tuple:
        b = out.body
        return out.t_s, b.x_m, b.y_m, b.theta_rad, b.u_m_s, out.phi_rad, out.phid_rad_s

    def _measured(self, pose: tuple) -> SensorInputs:
        """The sensors' inputs at a pose (t, x, y, theta, u, phi, phid), with a bump's vertical pulse when one is on."""
        inputs = self.imus.sample(*pose)
        bump = self.ground.bump_m_s2(pose[0]) if self.ground is not None else 0.0
        if not bump:
            return inputs

        def bumped(imu):
            fx, fy, fz = imu.specific_force_m_s2
            return dataclasses.replace(imu, specific_force_m_s2=(fx, fy, fz + bump))

        return dataclasses.replace(inputs, head=bumped(inputs.head), tail=bumped(inputs.tail))

    def _contact_points(self, pose: tuple) -> tuple[tuple, float, float]:
        """Front left, front right and rear contact points ((x, y) each) and the two headings (head, tail)."""
        _, x, y, theta, _, phi, _ = pose
        half = 0.5 * self.params.track_width
        ax, ay = -half * math.sin(theta), half * math.cos(theta)  # to the head's left
        l1, l2 = self.params.l1, self.params.l2
        x2 = x - l1 * math.cos(theta) - l2 * math.cos(theta + phi)  # as hil_sim.model.simulate.tail_position
        y2 = y - l1 * math.sin(theta) - l2 * math.sin(theta + phi)
        return ((x + ax, y + ay), (x - ax, y - ay), (x2, y2)), theta, theta + phi

    def _record(self, t_s, x, y, theta, u, phi, phid, tail_xy) -> None:
        self._rows.append((t_s, x, y, theta, u, phi, phid, *tail_xy))

    def _roll_wheels(self, before: tuple, after: tuple) -> None:
        """Add each wheel's rolling from one pose to the next: its contact point's displacement along its heading."""
        p0, h0, t0 = self._contact_points(before)
        p1, h1, t1 = self._contact_points(after)
        ch, sh = math.cos(0.5 * (h0 + h1)), math.sin(0.5 * (h0 + h1))
        ct, st = math.cos(0.5 * (t0 + t1)), math.sin(0.5 * (t0 + t1))
        fl, fr, rear = self.wheels.last_distances_m()
        self.wheels.append(
            after[0],
            (
                fl + (p1[0][0] - p0[0][0]) * ch + (p1[0][1] - p0[0][1]) * sh,
                fr + (p1[1][0] - p0[1][0]) * ch + (p1[1][1] - p0[1][1]) * sh,
                rear + (p1[2][0] - p0[2][0]) * ct + (p1[2][1] - p0[2][1]) * st,
            ),
        )
        return p1[2]

    def _sensor_inputs(self, t_s: float) -> SensorInputs:
        """What the logger's sensors measure during the slice that starts now (the logger asks at its start)."""
        return self._inputs

    # ---- lock step
    def _drive_step(self) -> list[tuple[float, int]]:
        """The drive and the plant through one step: the wheels' knots, the truth; the RUN changes it made."""
        for _ in range(DRIVE_SLICES):
            out = self.drive.step()
            pose = self._pose_of(out)
            if self.ground is not None:
                kick = self.ground.heading_kick_rad(self._pose[0], pose[0])
                if kick:
                    self.drive.plant.turn_heading(kick)
                    pose = (*pose[:3], pose[3] + kick, *pose[4:])
            tail_xy = self._roll_wheels(self._pose, pose)
            self._record(*pose, tail_xy)
            self._pose = pose
        cycles, levels = self.drive.chip.read_trace()
        return [(cycle / F_CPU_HZ, int(level)) for cycle, level in zip(cycles.tolist(), levels.tolist())]

    def step(self) -> None:
        """Advance one 1 ms step: the drive and plant, the wheels, the RUN line, then the logger.

        The two chips run one after the other. Running the logger's on a thread of its own while the drive's runs
        (both release the GIL in Chip.run_until) measured slower: the Python around each chip then waits for the GIL.
        """
        with self._lock:
            for at_s, level in self._drive_step():
                self.run_edges.append((at_s, level))
                self.logger.set_run(level, at_s=at_s)
            self.logger.step()
            self._inputs = self._measured(self._pose)

    def step_to(self, time_s: float) -> None:
        """Advance whole steps until the emulated time reaches time_s."""
        target = round(time_s * F_CPU_HZ)
        step_cycles = round(STEP_S * F_CPU_HZ)
        while round(self.time_s * F_CPU_HZ) + step_cycles <= target:
            self.step()

    @property
    def time_s(self) -> float:
        """Emulated seconds since power-up (both chips)."""
        return self.logger.time_s

    # ---- background running, for a host on the two pseudo-terminals
    def open_ports(self) -> tuple[str, str]:
        """(drive port, logger port): the two boards' UARTs as pseudo-terminals."""
        return self.drive.open_port(), self.logger.open_port()

    # ---- truth
    def trajectory(self) -> dict[str, np.ndarray]:
        """The plant's truth at every drive slice (TRUTH_COLUMNS; s, m, rad, m/s, rad/s)."""
        with self._lock:
            arr = np.array(self._rows, dtype=np.float64).reshape(-1, len(TRUTH_COLUMNS))
        return {name: arr[:, i] for i, name in enumerate(TRUTH_COLUMNS)}

    def wheel_counts_at(self, t_s) -> np.ndarray:
        """The counts the wheels really turned at time(s) t_s: shape (3,) or (n, 3), front left, front right, rear."""
        return np.stack(self.wheels.counts_at(t_s), axis=-1)

    def truth(self) -> dict:
        """The drive's and the logger's truth now, and the landfish's pose."""
        with self._lock:
            drive = self.drive.truth()
            logger = self.logger.truth()
            t, x, y, theta, u, phi, phid = self._pose
        return {
            "t_s": t,
            "x_m": x,
            "y_m": y,
            "theta_rad": theta,
            "u_m_s": u,
            "phi_rad": phi,
            "phid_rad_s": phid,
            "drive": drive,
            "logger": logger,
            "run_edges_s": [[s, lv] for s, lv in self.run_edges],
        }

    def save_truth(self, path: str | Path) -> Path:
        """The trajectory, the RUN edges and the true wheel counts at every drive slice, as a compressed .npz."""
        path = Path(path)
        traj = self.trajectory()
        with self._lock:
            edges = np.array(self.run_edges, dtype=np.float64).reshape(-1, 2)
        counts = self.wheel_counts_at(traj["t_s"])
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **traj, run_edges=edges, wheel_counts=counts, track_width_m=self.params.track_width)
        tmp.replace(path)
        return path

    def close(self) -> None:
        """Stop and free both chips; the card image is committed (see LoggerRig.close)."""
        self.stop()
        try:
            self.logger.close()
        finally:
            self.drive.close()

    def remove_image(self) -> None:
        """Delete a temporary card image."""
        self.logger.remove_image()
