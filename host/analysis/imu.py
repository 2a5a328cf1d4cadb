"""IMU bias at rest: the still start of a trial found from the wheels and the IMUs, and each axis's offset there.

The paper's accelerometers read "non-zero acceleration values in all three axes even when the system was
completely at rest", so it took the path from the encoders alone. This module measures that offset, per sensor
axis, from the part of a trial before the robot moves:

1. The still period runs from the first IMU sample until the earliest of: the start of motion (the drive's first
   RUN edge, when the log has one), the first wheel count that differs from the first by more than
   WHEEL_STILL_COUNTS, and the first IMU sample whose gyro (or accelerometer) leaves its starting level by more than
   GYRO_QUIET_RAD_S (ACCEL_QUIET_M_S2) on any axis of any body. The starting level is the median of the first
   REFERENCE_S, so a large constant bias does not count as motion. When a change ended the period, GUARD_S before
   it is dropped as well, the onset of the motion that tripped the threshold.
2. Over that period, per sensor axis: accel bias = mean - (0, 0, g) and gyro bias = mean (the Earth's rotation,
   7e-5 rad/s, is below the resolution), each with its standard error: the sample standard deviation over the
   square root of an effective sample count n (1 - r) / (1 + r), r the lag-1 autocorrelation (corrected for its
   small-sample bias and clipped to [0, 0.99]: filtered, correlated samples count for less), combined with a
   quantisation term LSB / sqrt(12) that averaging cannot remove.
3. The estimate is `reliable` when the period lasts at least MIN_STILL_S, the mean specific force's norm is within
   ACCEL_NORM_TOL_M_S2 of g, and the signals were quiet: every axis's gyro standard deviation below
   GYRO_STILL_STD_RAD_S and accelerometer's below ACCEL_STILL_STD_M_S2. `reasons` says which test failed.

The axes are the sensor's own: x and y read gravity's component along them too, so a board (or floor) tilted by
1 deg reads 0.17 m/s^2 more on x or y. A bias found at rest in one orientation cannot tell the two apart; it is
what a reading at rest is off by, which is what the paper saw.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from hil_sim.errors import InputError

G0_M_S2 = 9.80665
MIN_STILL_S = 0.5  # a shorter still period gives no reliable estimate
REFERENCE_S = 0.2  # the starting level is the median over this long
GUARD_S = 0.1  # dropped before the change that ended the still period
WHEEL_STILL_COUNTS = 2  # wheel counts within this many of the first are still (an encoder at an edge flickers)
GYRO_QUIET_RAD_S = 0.05  # 3 dps from the starting level: motion (the LSM9DS1's noise is about 0.16 dps RMS)
ACCEL_QUIET_M_S2 = 0.5  # the same for the specific force
GYRO_STILL_STD_RAD_S = 0.02  # standard deviations above these are not a still signal
ACCEL_STILL_STD_M_S2 = 0.2
ACCEL_NORM_TOL_M_S2 = 1.0  # about 0.1 g; the datasheet's typical zero-g offset is 90 mg per axis


@dataclasses.dataclass(frozen=True)
class ImuSamples:
    """One body's IMU record: times (s, on the trial's clock, negative before the start of motion), specific force
    (n, 3) m/s^2 and angular rate (n, 3) rad/s in sensor axes, and each one's resolution (0: unknown)."""

    t_s: np.ndarray
    accel_m_s2: np.ndarray
    gyro_rad_s: np.ndarray
    accel_lsb_m_s2: float = 0.0
    gyro_lsb_rad_s: float = 0.0

    def __post_init__(self):
        t = np.asarray(self.t_s, float)
        a, w = np.asarray(self.accel_m_s2, float), np.asarray(self.gyro_rad_s, float)
        if t.ndim != 1 or a.shape != (t.size, 3) or w.shape != (t.size, 3):
            raise InputError(f"IMU samples need t (n,), accel (n, 3) and gyro (n, 3); got {t.shape}, {a.shape}, {w.shape}")
        if t.size > 1 and np.any(np.diff(t) < 0):
            raise InputError("IMU sample times must not decrease")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "accel_m_s2", a)
        object.__setattr__(self, "gyro_rad_s", w)


@dataclasses.dataclass(frozen=True)
class StillPeriod:
    """The still start of a trial: [t0_s, t1_s) on the trial's clock, and what ended it."""

    t0_s: float
    t1_s: float
    ended_by: str  # "motion start", "wheels", "<body> gyro", "<body> accel", "end of data" or "no data"

    @property
    def duration_s(self) -> float:
        return max(0.0, self.t1_s - self.t0_s)


@dataclasses.dataclass(frozen=True)
class ImuBias:
    """One body's offsets at rest, per sensor axis, with their standard errors; see the module docstring."""

    accel_bias_m_s2: np.ndarray
    accel_stderr_m_s2: np.ndarray
    gyro_bias_rad_s: np.ndarray
    gyro_stderr_rad_s: np.ndarray
    accel_std_m_s2: np.ndarray
    gyro_std_rad_s: np.ndarray
    accel_norm_m_s2: float
    still: StillPeriod
    samples: int
    reliable: bool
    reasons: tuple[str, ...]

    def as_dict(self) -> dict:
        """JSON fields (NaN as None)."""

        def listed(v):
            return [None if not math.isfinite(x) else float(x) for x in v]

        def number(x):
            return None if not math.isfinite(x) else float(x)

        return {
            "accel_bias_m_s2": listed(self.accel_bias_m_s2),
            "accel_stderr_m_s2": listed(self.accel_stderr_m_s2),
            "gyro_bias_rad_s": listed(self.gyro_bias_rad_s),
            "gyro_stderr_rad_s": listed(self.gyro_stderr_rad_s),
            "accel_std_m_s2": listed(self.accel_std_m_s2),
            "gyro_std_rad_s": listed(self.gyro_std_rad_s),
            "accel_norm_m_s2": number(self.accel_norm_m_s2),
            "still_s": [number(self.still.t0_s), number(self.still.t1_s)],
            "still_duration_s": number(self.still.duration_s),
            "still_ended_by": self.still.ended_by,
            "samples": self.samples,
            "reliable": self.reliable,
            "reasons": list(self.reasons),
        }


def _first_departure(t, values, tol, start) -> float:
    """The time of the first sample (at or after t[start]) whose value leaves the median of the reference samples
    t[start] .. t[start] + REFERENCE_S by more than tol on any column; inf when none does."""
    ref = (t >= t[start]) & (t <= t[start] + REFERENCE_S)
    level = np.median(values[ref], axis=0)
    off = np.any(np.abs(values - level) > tol, axis=1) & (np.arange(t.size) >= start)
    return float(t[np.argmax(off)]) if off.any() else math.inf


def still_period(
    imus: Mapping[str, ImuSamples], wheel_t_s=None, wheel_counts=None, motion_start_s: float | None = None
) -> StillPeriod:
    """The still start common to every body (see the module docstring, step 1).

    imus: body name -> ImuSamples; wheel_t_s (m,) and wheel_counts (m, k): the encoders over the same clock
    (None: not used); motion_start_s: when the robot was told to move (None: unknown).
    """
    present = {name: imu for name, imu in imus.items() if imu is not None and imu.t_s.size}
    if not present:
        return StillPeriod(math.nan, math.nan, "no data")
    t0 = min(float(imu.t_s[0]) for imu in present.values())
    last = max(float(imu.t_s[-1]) for imu in present.values())
    ends = [(math.inf, "end of data")]
    if motion_start_s is not None and math.isfinite(motion_start_s):
        ends.append((float(motion_start_s), "motion start"))
    if wheel_t_s is not None and wheel_counts is not None:
        wt = np.asarray(wheel_t_s, float)
        counts = np.asarray(wheel_counts, float).reshape(wt.size, -1)
        if wt.size:
            first = counts[np.argmin(np.abs(wt - t0))] if wt[0] <= t0 else counts[0]
            moved = np.any(np.abs(counts - first) > WHEEL_STILL_COUNTS, axis=1) & (wt >= t0)
            if moved.any():
                ends.append((float(wt[np.argmax(moved)]), "wheels"))
    for name, imu in present.items():
        start = int(np.searchsorted(imu.t_s, t0))
        ends.append((_first_departure(imu.t_s, imu.gyro_rad_s, GYRO_QUIET_RAD_S, start), f"{name} gyro"))
        ends.append((_first_departure(imu.t_s, imu.accel_m_s2, ACCEL_QUIET_M_S2, start), f"{name} accel"))
    t1, why = min(ends)
    if why == "end of data":
        return StillPeriod(t0, last + _spacing(present), why)
    if why != "motion start":
        t1 -= GUARD_S
    return StillPeriod(t0, max(t0, t1), why)


def _spacing(imus: Mapping[str, ImuSamples]) -> float:
    """The typical sample spacing (to close a period that runs to the end of the data)."""
    gaps = [np.median(np.diff(imu.t_s)) for imu in imus.values() if imu.t_s.size > 1]
    return float(min(gaps)) if gaps else 0.0


def _stderr(x: np.ndarray, lsb: float) -> np.ndarray:
    """The standard error of each column's mean: AR(1)-corrected statistics plus quantisation (module docstring)."""
    n = x.shape[0]
    if n < 2:
        return np.full(x.shape[1], math.nan)
    d = x - x.mean(axis=0)
    var = (d**2).sum(axis=0) / (n - 1)
    num = (d[1:] * d[:-1]).sum(axis=0)
    den = (d**2).sum(axis=0)
    r = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    r = np.clip(r + (1 + 4 * r) / n, 0.0, 0.99)  # less Kendall's small-sample bias of the estimate, -(1 + 4r) / n
    n_eff = n * (1 - r) / (1 + r)
    return np.sqrt(var / n_eff + lsb**2 / 12.0)


def imu_bias(imu: ImuSamples, still: StillPeriod, gravity_m_s2: float = G0_M_S2, min_still_s: float = MIN_STILL_S) -> ImuBias:
    """One body's offsets over a still period (module docstring, steps 2 and 3)."""
    inside = (imu.t_s >= still.t0_s) & (imu.t_s < still.t1_s) if math.isfinite(still.t0_s) else np.zeros(0, bool)
    a, w = imu.accel_m_s2[inside], imu.gyro_rad_s[inside]
    n = int(inside.sum())
    reasons = []
    if still.duration_s < min_still_s or not math.isfinite(still.duration_s):
        reasons.append(f"still for {still.duration_s:.3g} s, under {min_still_s:g} s (ended by {still.ended_by})")
    if n < 2:
        nan3 = np.full(3, math.nan)
        reasons.append(f"{n} sample(s) at rest")
        return ImuBias(nan3, nan3, nan3, nan3, nan3, nan3, math.nan, still, n, False, tuple(reasons))
    mean_a, mean_w = a.mean(axis=0), w.mean(axis=0)
    std_a, std_w = a.std(axis=0, ddof=1), w.std(axis=0, ddof=1)
    norm = float(np.linalg.norm(mean_a))
    if abs(norm - gravity_m_s2) > ACCEL_NORM_TOL_M_S2:
        reasons.append(f"specific force {norm:.3g} m/s^2 at rest, not g = {gravity_m_s2:.4g}")
    if np.any(std_w > GYRO_STILL_STD_RAD_S):
        reasons.append(f"gyro not quiet (std up to {std_w.max():.3g} rad/s)")
    if np.any(std_a > ACCEL_STILL_STD_M_S2):
        reasons.append(f"accelerometer not quiet (std up to {std_a.max():.3g} m/s^2)")
    return ImuBias(
        mean_a - np.array([0.0, 0.0, gravity_m_s2]),
        _stderr(a, imu.accel_lsb_m_s2),
        mean_w,
        _stderr(w, imu.gyro_lsb_rad_s),
        std_a,
        std_w,
        norm,
        still,
        n,
        not reasons,
        tuple(reasons),
    )


def imu_biases(
    imus: Mapping[str, ImuSamples | None],
    wheel_t_s=None,
    wheel_counts=None,
    motion_start_s: float | None = None,
    gravity_m_s2: float = G0_M_S2,
) -> dict[str, ImuBias]:
    """Each present body's offsets at rest over their common still start (still_period, then imu_bias)."""
    present = {name: imu for name, imu in imus.items() if imu is not None}
    still = still_period(present, wheel_t_s, wheel_counts, motion_start_s)
    return {name: imu_bias(imu, still, gravity_m_s2) for name, imu in present.items()}
