"""Steady-state velocity over whole tail periods, and the test that says whether a run was steady at all."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from hil_sim.errors import InputError

DEFAULT_WINDOW_S = (15.0, 35.0)
STEADY_TOLERANCE = 0.05  # halves of the window may differ by this fraction of their mean speed
STEADY_ABS_TOL_M_S = 1e-6  # below this both halves count as at rest


@dataclasses.dataclass(frozen=True)
class SteadyState:
    """v_ss over n whole periods from the window's start, with the two halves it is judged by."""

    v_ss_m_s: float
    steady: bool
    n_periods: int
    t_start_s: float
    t_end_s: float
    v_first_half_m_s: float
    v_second_half_m_s: float
    reason: str

    def as_dict(self) -> dict:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


def check_window(window_s: tuple[float, float], duration_s: float, longest_period_s: float | None = None) -> None:
    """Refuse a steady window that a run of duration_s cannot hold (InputError, one line): its end before its start,
    outside 0..duration_s, or shorter than the longest period it must average over."""
    t0, t1 = window_s
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise InputError(f"window {t0:g} to {t1:g} s: the end must come after the start")
    if t0 < 0 or t1 > duration_s:
        raise InputError(f"window {t0:g} to {t1:g} s does not fit in a {duration_s:g} s run")
    if longest_period_s is not None and t1 - t0 < longest_period_s:
        raise InputError(f"window {t0:g} to {t1:g} s is shorter than one period ({longest_period_s:g} s)")


def _position_at(t_s: np.ndarray, x_m: np.ndarray, xdot_m_s: np.ndarray | None, times: np.ndarray) -> np.ndarray:
    """x at `times`: cubic Hermite when the velocity is known (model runs), linear otherwise (measurements)."""
    if xdot_m_s is not None:
        return CubicHermiteSpline(t_s, x_m, xdot_m_s)(times)
    return np.interp(times, t_s, x_m)


def steady_state_velocity(
    t_s,
    x_m,
    period_s: float,
    window_s: tuple[float, float] = DEFAULT_WINDOW_S,
    xdot_m_s=None,
    tolerance: float = STEADY_TOLERANCE,
) -> SteadyState:
    """Mean of xdot over the largest whole number n of tail periods T in the window, from its start.

    v_ss = (x(t0 + nT) - x(t0)) / (nT). The run counts as steady when the mean velocities of the
    first and last floor(n/2) periods differ by at most `tolerance` of the larger one; with fewer
    than two periods it cannot be judged and is reported not steady.
    Raises InputError when the window does not fit in the run or holds no whole period.
    """
    t_s, x_m = np.asarray(t_s, float), np.asarray(x_m, float)
    t0, t1 = (float(v) for v in window_s)
    if not (math.isfinite(period_s) and period_s > 0):
        raise InputError(f"tail period must be > 0 s, not {period_s}")
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
        raise InputError(f"window {t0:g} to {t1:g} s: the end must come after the start")
    if t0 < t_s[0] - 1e-9 or t1 > t_s[-1] + 1e-9:
        raise InputError(f"window {t0:g} to {t1:g} s does not fit in the run ({t_s[0]:g} to {t_s[-1]:g} s)")
    n = int(math.floor((t1 - t0) / period_s + 1e-9))
    if n < 1:
        raise InputError(f"window {t0:g} to {t1:g} s is shorter than one tail period ({period_s:g} s)")
    half = n // 2
    marks = t0 + period_s * np.array([0, half, n - half, n])
    x0, x_half, x_second, x_end = _position_at(t_s, x_m, xdot_m_s, np.minimum(marks, t_s[-1]))
    v_ss = (x_end - x0) / (n * period_s)
    if half == 0:
        return SteadyState(
            float(v_ss), False, n, t0, float(marks[-1]), math.nan, math.nan, "window holds fewer than two tail periods"
        )
    v1 = (x_half - x0) / (half * period_s)
    v2 = (x_end - x_second) / (half * period_s)
    spread = abs(v1 - v2)
    steady = bool(spread <= tolerance * max(abs(v1), abs(v2)) or max(abs(v1), abs(v2)) < STEADY_ABS_TOL_M_S)
    if steady:
        reason = "halves agree"
    else:
        reason = f"halves differ by {100 * spread / max(abs(v1), abs(v2)):.1f} % (limit {100 * tolerance:g} %)"
    return SteadyState(float(v_ss), steady, n, t0, float(marks[-1]), float(v1), float(v2), reason)
