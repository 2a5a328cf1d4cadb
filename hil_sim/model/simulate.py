"""Simulations of the landfish model: form (a) with phi imposed, form (b) driven by the joint torque."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from hil_sim.errors import InputError
from hil_sim.model import generated_rhs as rhs
from hil_sim.model.integrate import half_step_times, rk4_imposed, rk4_torque
from hil_sim.params import Params

STEPS_PER_PERIOD = 64  # RK4 steps per tail period at least
MAX_STEP_S = 0.005  # and never longer than this
COULOMB_STEP_FACTOR = 4.0  # h <= eps_v / (COULOMB_STEP_FACTOR mu_k g): the smoothed sign is stiff
BYTES_PER_STEP = 88  # the input (phi, phid, phidd at every half step) and the state, float64
MAX_RUN_BYTES = 2 << 30  # a run needing more memory than this is refused before it starts


@dataclasses.dataclass
class Trajectory:
    """A simulated run, one row per output time; SI units. x2, y2: the tail's centre of mass."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    u_m_s: np.ndarray
    phi_rad: np.ndarray
    phid_rad_s: np.ndarray
    tau_n_m: np.ndarray
    x2_m: np.ndarray
    y2_m: np.ndarray

    @property
    def xdot_m_s(self) -> np.ndarray:
        """The head's velocity along x."""
        return self.u_m_s * np.cos(self.theta_rad)

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns: t, x, y, theta, phi, u, x2, y2, phid, tau."""
        return {
            "t": self.t_s,
            "x": self.x_m,
            "y": self.y_m,
            "theta": self.theta_rad,
            "phi": self.phi_rad,
            "u": self.u_m_s,
            "x2": self.x2_m,
            "y2": self.y2_m,
            "phid": self.phid_rad_s,
            "tau": self.tau_n_m,
        }


def tail_position(params: Params, x_m, y_m, theta_rad, phi_rad) -> tuple[np.ndarray, np.ndarray]:
    """The tail's centre of mass: r2 = r1 - l1 e(theta) - l2 e(theta + phi)."""
    x2 = x_m - params.l1 * np.cos(theta_rad) - params.l2 * np.cos(theta_rad + phi_rad)
    y2 = y_m - params.l1 * np.sin(theta_rad) - params.l2 * np.sin(theta_rad + phi_rad)
    return x2, y2


def step_plan(params: Params, period_s: float | None, duration_s: float, rate_hz: float) -> tuple[float, int, int]:
    """(step h, steps per output sample, output samples): h divides the output interval exactly."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration must be > 0 s, not {duration_s}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"output rate must be > 0 Hz, not {rate_hz}")
    h_max = MAX_STEP_S if period_s is None else min(MAX_STEP_S, period_s / STEPS_PER_PERIOD)
    if params.mu_k > 0:
        h_max = min(h_max, params.eps_v / (COULOMB_STEP_FACTOR * params.mu_k * params.g))
    interval = 1.0 / rate_hz
    substeps = max(1, math.ceil(interval / h_max - 1e-9))
    samples = int(math.floor(duration_s * rate_hz + 1e-9))
    if samples < 1:
        raise InputError(f"duration {duration_s} s is shorter than one output interval ({interval} s)")
    need = (samples * substeps + 1) * BYTES_PER_STEP
    if need > MAX_RUN_BYTES:
        longest_s = MAX_RUN_BYTES / BYTES_PER_STEP / substeps / rate_hz
        raise InputError(
            f"a {duration_s:g} s run needs about {need / 2**30:.1f} GiB of memory (at most "
            f"{MAX_RUN_BYTES / 2**30:g} GiB: up to about {longest_s:,.0f} s of this gait)"
        )
    return interval / substeps, substeps, samples


def _check_input_covers(phi_input, duration_s: float) -> None:
    """Refuse a run longer than sampled phi data."""
    end = getattr(phi_input, "end_s", None)
    if end is not None and duration_s > end + 1e-9:
        raise InputError(f"the phi samples end at {end:g} s, before the run's {duration_s:g} s")


def simulate(
    params: Params,
    phi_input,
    duration_s: float,
    rate_hz: float = 200.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    u0_m_s: float = 0.0,
) -> Trajectory:
    """Form (a): integrate with phi(t) imposed, from `start` = (x, y, theta) and forward speed u0.

    Returns the trajectory sampled at rate_hz (RK4 with a step that divides 1/rate_hz).
    """
    _check_input_covers(phi_input, duration_s)
    h, substeps, samples = step_plan(params, phi_input.period_s, duration_s, rate_hz)
    n_steps = samples * substeps
    phi, phid, phidd = phi_input.evaluate(half_step_times(h, n_steps))
    out = np.empty((n_steps + 1, 5))
    rk4_imposed(
        float(start[0]), float(start[1]), float(start[2]), float(u0_m_s), phi, phid, phidd, h, n_steps, params.model_vector(), out
    )
    keep = slice(0, n_steps + 1, substeps)
    t = np.arange(samples + 1) / rate_hz
    return _trajectory(
        params, t, out[keep, 0], out[keep, 1], out[keep, 2], out[keep, 3], phi[::2][keep], phid[::2][keep], out[keep, 4]
    )


def simulate_torque(
    params: Params,
    tau_n_m: Callable[[np.ndarray], np.ndarray],
    duration_s: float,
    rate_hz: float = 200.0,
    start: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    period_s: float | None = None,
) -> Trajectory:
    """Form (b): integrate with the joint torque tau(t) (a vectorized function of t) as input.

    `start` is the full state (x, y, theta, u, phi, phid).
    """
    h, substeps, samples = step_plan(params, period_s, duration_s, rate_hz)
    n_steps = samples * substeps
    tau = np.asarray(tau_n_m(half_step_times(h, n_steps)), dtype=np.float64)
    out = np.empty((n_steps + 1, 6))
    rk4_torque(np.asarray(start, dtype=np.float64), tau, h, n_steps, params.model_vector(), out)
    keep = slice(0, n_steps + 1, substeps)
    t = np.arange(samples + 1) / rate_hz
    o = out[keep]
    return _trajectory(params, t, o[:, 0], o[:, 1], o[:, 2], o[:, 3], o[:, 4], o[:, 5], tau[::2][keep])


def simulate_scipy(
    params: Params,
    phi_input,
    duration_s: float,
    rate_hz: float = 200.0,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> Trajectory:
    """Form (a) with SciPy's adaptive solve_ivp on the same generated right-hand side (the cross-check)."""
    _check_input_covers(phi_input, duration_s)
    p = params.model_vector()

    def derivatives(t, state):
        phi, phid, phidd = (float(v[0]) for v in phi_input.evaluate(np.array([t])))
        dx, dy, dth, du, _ = rhs.imposed_rhs(state[2], state[3], phi, phid, phidd, p)
        return (dx, dy, dth, du)

    t = np.arange(int(math.floor(duration_s * rate_hz + 1e-9)) + 1) / rate_hz
    sol = solve_ivp(derivatives, (0.0, t[-1]), [0.0, 0.0, 0.0, 0.0], method=method, t_eval=t, rtol=rtol, atol=atol)
    if not sol.success:
        raise InputError(f"solve_ivp failed: {sol.message}")
    x, y, th, u = sol.y
    phi, phid, phidd = phi_input.evaluate(t)
    tau = np.array([rhs.imposed_accel(a, b, c, d, e, p)[1] for a, b, c, d, e in zip(th, u, phi, phid, phidd)])
    return _trajectory(params, t, x, y, th, u, phi, phid, tau)


def _trajectory(params, t, x, y, theta, u, phi, phid, tau) -> Trajectory:
    """Bundle the arrays (copies, so views of work buffers do not leak) with the tail position."""
    x2, y2 = tail_position(params, x, y, theta, phi)
    return Trajectory(
        t_s=t,
        x_m=np.array(x),
        y_m=np.array(y),
        theta_rad=np.array(theta),
        u_m_s=np.array(u),
        phi_rad=np.array(phi),
        phid_rad_s=np.array(phid),
        tau_n_m=np.array(tau),
        x2_m=x2,
        y2_m=y2,
    )
