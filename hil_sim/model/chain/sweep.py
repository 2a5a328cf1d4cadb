"""Sweeps of a robot description over any of its numbers (a joint's amplitude, phase lag, the gait frequency, a
wheel offset...), on the parallel engine of hil_sim/model/sweep.py; per trial: steady speed, cost of transport,
and how hard the drive works against the gearmotor's torque-speed line."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Sequence

import numpy as np

from hil_sim.errors import InputError
from hil_sim.model.chain.simulate import simulate_robot
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.robot import Robot, gearmotor_joint_defaults
from hil_sim.model.simulate import simulate
from hil_sim.model.steady_state import DEFAULT_WINDOW_S, check_window, steady_state_velocity
from hil_sim.model.sweep import DEFAULT_DURATION_S, parallel_map
from hil_sim.params import Params, load_params

RESULT_COLUMNS = (
    "v_ss_m_s",
    "steady",
    "n_periods",
    "v_first_half_m_s",
    "v_second_half_m_s",
    "singular_at_s",
    "cost_of_transport_j_m",
    "drive_load",
)


@dataclasses.dataclass(frozen=True)
class RobotSweepSpec:
    """What every trial of a robot sweep shares; `paths` name the varied numbers (see Robot.with_value)."""

    robot: Robot
    paths: tuple[str, ...]
    duration_s: float = DEFAULT_DURATION_S
    window_s: tuple[float, float] = DEFAULT_WINDOW_S
    ramp_s: float = 0.0
    params: Params | None = None  # the rig parameters today's two-body code runs with (default: the reference rig)


@dataclasses.dataclass(frozen=True)
class RobotTrial:
    """One trial: the varied values (in the order of the spec's paths) and what the run gave.

    cost_of_transport_j_m: the driven joints' positive mechanical work over the window per metre of
    steady progress (inf when it does not progress). drive_load: the largest |tau| / (stall (1 - |phid| /
    no_load)) of a driven joint over the window, the gearmotor's line for imposed joints: above 1 the
    drive cannot deliver the gait.
    """

    values: tuple[float, ...]
    v_ss_m_s: float
    steady: bool
    n_periods: int
    v_first_half_m_s: float
    v_second_half_m_s: float
    singular_at_s: float | None
    cost_of_transport_j_m: float
    drive_load: float

    def row(self) -> list:
        """The CSV row: the values, then RESULT_COLUMNS (singular_at_s NaN when the run never became singular)."""
        return [*self.values, *(math.nan if getattr(self, c) is None else getattr(self, c) for c in RESULT_COLUMNS)]


@functools.cache
def _reference_params() -> Params:
    """The reference rig's parameters, read once per process."""
    return load_params()


def todays_params(robot: Robot, base: Params | None = None) -> Params | None:
    """The rig parameters under which today's two-body code is this robot, or None when it is not that model.

    That is: two segments, the axles under the centres of mass, the joint imposed about 0.
    """
    if robot.n_segments != 2 or robot.joints[0].type != "imposed" or robot.joints[0].offset_deg != 0:
        return None
    head, tail = robot.segments
    if head.wheel_offset_m != 0 or tail.wheel_offset_m != 0:
        return None
    return (base or _reference_params()).replace(
        m1=head.mass_kg,
        m2=tail.mass_kg,
        l1=head.rear_m,
        l2=tail.front_m,
        I1=head.inertia_kg_m2,
        I2=tail.inertia_kg_m2,
        g=robot.g_m_s2,
        Cd1=head.drag_kg_m,
        Cd2=tail.drag_kg_m,
        mu_k=robot.mu_k,
        eps_v=robot.eps_v_m_s,
        c1=head.viscous_n_s_m,
        c2=tail.viscous_n_s_m,
        k1=robot.head_spring_n_m_rad,
    )


def _drive_limits(robot: Robot) -> list[tuple[int, float, float]]:
    """(joint index, stall torque, no-load speed) of every driven joint."""
    motor = gearmotor_joint_defaults(_reference_params())
    out = []
    for j, joint in enumerate(robot.joints):
        if joint.type == "imposed":
            out.append((j, motor["stall_torque_n_m"], motor["no_load_speed_rad_s"]))
        elif joint.type == "torque":
            out.append((j, joint.stall_torque_n_m, joint.no_load_speed_rad_s))
    return out


def run_robot_trial(spec: RobotSweepSpec, values: Sequence[float]) -> RobotTrial:
    """Simulate one trial from rest and measure it."""
    robot = spec.robot
    for path, value in zip(spec.paths, values):
        robot = robot.with_value(path, value)
    params = todays_params(robot, spec.params)
    if params is not None:  # today's generated code: the same model (tests/test_robot_model.py), 2.8x faster
        joint = robot.joints[0]
        run = simulate(params, SinePhi(joint.amp_rad, robot.freq_hz, joint.phase_rad, spec.ramp_s), spec.duration_s)
        t, x, xdot, singular = run.t_s, run.x_m, run.xdot_m_s, None
        tau, phid = run.tau_n_m[:, None], run.phid_rad_s[:, None]
    else:
        run = simulate_robot(robot, spec.duration_s, ramp_s=spec.ramp_s)
        t, x, xdot, singular = run.t_s, run.x_m, run.xdot_m_s, run.singular_at_s
        tau, phid = run.tau_n_m, run.phid_rad_s
    nan = math.nan
    if singular is not None:
        return RobotTrial(tuple(values), nan, False, 0, nan, nan, singular, math.inf, math.inf)
    ss = steady_state_velocity(t, x, robot.period_s, spec.window_s, xdot_m_s=xdot)
    window = (t >= ss.t_start_s - 1e-9) & (t <= ss.t_end_s + 1e-9)
    work = load = 0.0
    for j, stall, no_load in _drive_limits(robot):
        power = tau[window, j] * phid[window, j]
        work += float(np.trapezoid(np.maximum(power, 0.0), t[window]))
        available = stall * (1.0 - np.abs(phid[window, j]) / no_load)
        ratio = np.where(available > 0, np.abs(tau[window, j]) / np.maximum(available, 1e-300), math.inf)
        load = max(load, float(ratio.max()))
    distance = ss.v_ss_m_s * (ss.t_end_s - ss.t_start_s)
    cost = work / distance if distance > 0 else math.inf
    return RobotTrial(
        tuple(values), ss.v_ss_m_s, ss.steady, ss.n_periods, ss.v_first_half_m_s, ss.v_second_half_m_s, None, cost, load
    )


def _run_chunk(spec: RobotSweepSpec, trials: list[tuple[float, ...]]) -> list[RobotTrial]:
    """A list of trials in one worker."""
    return [run_robot_trial(spec, values) for values in trials]


def validate(spec: RobotSweepSpec, grid: Sequence[Sequence[float]]) -> list[tuple[float, ...]]:
    """Check every path, value and the window before any work; return the trials in grid order."""
    if len(spec.paths) != len(grid) or not spec.paths:
        raise InputError("give at least one variable, each with its list of values")
    for path, values in zip(spec.paths, grid):
        if len(values) == 0:
            raise InputError(f"--vary {path}: no values")
        for value in values:
            spec.robot.with_value(path, value)  # RobotError names the path and the problem
    check_window(spec.window_s, spec.duration_s)
    return [tuple(float(v) for v in combo) for combo in itertools.product(*grid)]


def run_robot_sweep(
    spec: RobotSweepSpec,
    grid: Sequence[Sequence[float]],
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> list[RobotTrial]:
    """Every combination of the grid's values, in grid order (the last path varying fastest)."""
    trials = validate(spec, grid)
    run_robot_trial(dataclasses.replace(spec, duration_s=spec.window_s[1]), trials[0])  # compile before forking
    order = {values: k for k, values in enumerate(trials)}
    rows = parallel_map(_run_chunk, spec, trials, workers=workers, scheduler=scheduler, progress=progress)
    return sorted(rows, key=lambda row: order[row.values])
