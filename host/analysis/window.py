"""The paper's cleaning: keep the steady part of a run (a time window) and detrend its path.

Detrending fits a straight line y = a x + b to the head's windowed path and rotates and shifts the
path (and the tail's, by the same transform) so that line becomes y = 0: veering and the start
heading no longer matter, and the forward progress is along +x.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hil_sim.errors import InputError

DEFAULT_WINDOW_S = (15.0, 35.0)


@dataclasses.dataclass(frozen=True)
class Detrended:
    """A windowed path after detrending: x' = p . e(angle) (along the fitted line), y' = the signed distance
    from it (left positive), for both bodies."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    x2_m: np.ndarray
    y2_m: np.ndarray
    angle_rad: float  # the fitted line's direction, from +x
    offset_m: float  # its intercept with x = 0


def window_mask(t_s, window_s: tuple[float, float] = DEFAULT_WINDOW_S) -> np.ndarray:
    """The samples with t0 <= t <= t1; InputError when the window is empty or does not fit the run."""
    t = np.asarray(t_s, float)
    t0, t1 = (float(v) for v in window_s)
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
        raise InputError(f"window {t0:g} to {t1:g} s: the end must come after the start")
    if t.size == 0 or t0 < t[0] - 1e-9 or t1 > t[-1] + 1e-9:
        span = f"{t[0]:g} to {t[-1]:g} s" if t.size else "no samples"
        raise InputError(f"window {t0:g} to {t1:g} s does not fit in the run ({span})")
    mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if mask.sum() < 3:
        raise InputError(f"window {t0:g} to {t1:g} s holds fewer than 3 samples")
    return mask


def detrend(t_s, x_m, y_m, x2_m, y2_m, window_s: tuple[float, float] = DEFAULT_WINDOW_S) -> Detrended:
    """The window of both bodies' paths, rotated and shifted so the head's fitted line lies on y = 0.

    The line is fitted by total least squares (the principal direction of the points), which also
    works for a path that runs along y; its direction is taken to point the way the head went.
    """
    mask = window_mask(t_s, window_s)
    t = np.asarray(t_s, float)[mask]
    x, y = np.asarray(x_m, float)[mask], np.asarray(y_m, float)[mask]
    x2, y2 = np.asarray(x2_m, float)[mask], np.asarray(y2_m, float)[mask]
    cx, cy = x.mean(), y.mean()
    _, _, vt = np.linalg.svd(np.column_stack((x - cx, y - cy)), full_matrices=False)
    direction = vt[0]
    if np.dot(direction, (x[-1] - x[0], y[-1] - y[0])) < 0:
        direction = -direction
    angle = math.atan2(direction[1], direction[0])
    c, s = math.cos(angle), math.sin(angle)
    # The line through (cx, cy) along `direction`; its y at x = 0 (infinite for a vertical line).
    offset = cy - cx * math.tan(angle) if abs(c) > 1e-12 else math.inf

    def rotate(px, py):
        dx, dy = px - cx, py - cy
        return c * dx + s * dy + (c * cx + s * cy), -s * dx + c * dy

    xr, yr = rotate(x, y)
    x2r, y2r = rotate(x2, y2)
    return Detrended(t, xr, yr, x2r, y2r, angle, offset)
