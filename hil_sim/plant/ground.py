"""Ground perturbations that make the landfish veer and its IMUs jolt: a random walk of the heading, and bumps.

The paper's prototype veered ("ground irregularities ... caused the robot to veer during extended trials") on a
hallway floor the model takes as perfectly flat. Two seeded perturbations, both off by default:

- **Heading walk.** heading_kick_rad(t0, t1) is a Wiener increment sigma (W(t1) - W(t0)): normal, mean 0, variance
  sigma^2 (t1 - t0), independent of every other interval. The rig adds it to the plant's theta after each step, so
  the heading's spread after T seconds is sigma sqrt(T) whatever the step size. sigma (heading_rate_sigma_rad_s) is
  the intensity of a white heading-rate disturbance, in rad/s per sqrt(Hz) (= rad per sqrt(s)). The same sequence of
  intervals gives the same increments.
- **Bumps.** Poisson-timed (bump_rate_hz on average) half-sine pulses of vertical specific force,
  +-bump_accel_m_s2 sin(pi (t - t_k) / bump_duration_s) for t_k <= t < t_k + bump_duration_s, the sign drawn
  evenly (a ridge lifts, a dip drops). bump_m_s2(t) is a pure function of t for a given seed, whatever the order of
  the queries. Overlapping pulses add.

The two draw from independent streams of one seed, so turning one on or off leaves the other's realisation as it was.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from hil_sim.errors import InputError, ParameterError

DEFAULT_BUMP_DURATION_S = 0.03  # a 70 mm wheel over a millimetre ridge at a few tenths of a m/s


class GroundPerturbations:
    """A seeded heading walk and bump train (see the module docstring); GroundPerturbations.off() is neither.

    Parameters
    ----------
    seed : int
        Seeds both streams.
    heading_rate_sigma_rad_s : float >= 0
        The heading walk's intensity: Var(heading after T s) = sigma^2 T.
    bump_rate_hz : float >= 0
        Mean bumps per second.
    bump_accel_m_s2 : float >= 0
        Each pulse's peak vertical specific force.
    bump_duration_s : float > 0
        Each pulse's length.
    """

    def __init__(
        self,
        seed: int = 0,
        heading_rate_sigma_rad_s: float = 0.0,
        bump_rate_hz: float = 0.0,
        bump_accel_m_s2: float = 0.0,
        bump_duration_s: float = DEFAULT_BUMP_DURATION_S,
    ):
        self.seed = int(seed)
        self.heading_rate_sigma_rad_s = _nonnegative("heading_rate_sigma_rad_s", heading_rate_sigma_rad_s)
        self.bump_rate_hz = _nonnegative("bump_rate_hz", bump_rate_hz)
        self.bump_accel_m_s2 = _nonnegative("bump_accel_m_s2", bump_accel_m_s2)
        self.bump_duration_s = _nonnegative("bump_duration_s", bump_duration_s)
        if self.bump_duration_s == 0:
            raise ParameterError("bump_duration_s must be > 0")
        heading_seq, bump_seq = np.random.SeedSequence(self.seed).spawn(2)
        self._heading_rng = np.random.default_rng(heading_seq)
        self._bump_rng = np.random.default_rng(bump_seq)
        self._bump_t_s: list[float] = []  # pulse starts, increasing, generated up to _bumps_until_s
        self._bump_sign: list[float] = []
        self._bumps_until_s = 0.0

    @classmethod
    def off(cls) -> GroundPerturbations:
        """No perturbation: every kick and bump is 0."""
        return cls()

    @property
    def enabled(self) -> bool:
        """True when either perturbation can be non-zero."""
        return self.heading_rate_sigma_rad_s > 0 or self.bumps_enabled

    @property
    def bumps_enabled(self) -> bool:
        return self.bump_rate_hz > 0 and self.bump_accel_m_s2 > 0

    def heading_kick_rad(self, t0_s: float, t1_s: float) -> float:
        """The heading walk's increment over [t0_s, t1_s] (rad), to add to theta; 0 when off or t1 = t0."""
        t0_s, t1_s = float(t0_s), float(t1_s)
        if not (math.isfinite(t0_s) and math.isfinite(t1_s)) or t1_s < t0_s:
            raise InputError(f"heading_kick_rad needs finite times with t1 >= t0, not {t0_s} to {t1_s}")
        if self.heading_rate_sigma_rad_s == 0 or t1_s == t0_s:
            return 0.0
        return float(self.heading_rate_sigma_rad_s * math.sqrt(t1_s - t0_s) * self._heading_rng.standard_normal())

    def bump_m_s2(self, t_s: float) -> float:
        """The bumps' vertical specific force at t_s (m/s^2, up positive; add it to each IMU's z); 0 when off."""
        if not self.bumps_enabled:
            return 0.0
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise InputError(f"bump_m_s2 needs a finite time, not {t_s}")
        self._extend(t_s)
        d = self.bump_duration_s
        first = bisect.bisect_right(self._bump_t_s, t_s - d)
        last = bisect.bisect_right(self._bump_t_s, t_s)
        total = 0.0
        for k in range(first, last):
            total += self._bump_sign[k] * math.sin(math.pi * (t_s - self._bump_t_s[k]) / d)
        return self.bump_accel_m_s2 * total

    def bump_times_s(self, until_s: float) -> np.ndarray:
        """The pulse start times up to until_s (for plots and tests)."""
        if not self.bumps_enabled:
            return np.empty(0)
        self._extend(float(until_s))
        return np.array(self._bump_t_s[: bisect.bisect_right(self._bump_t_s, until_s)])

    def _extend(self, t_s: float) -> None:
        """Draw pulse starts (exponential gaps from t = 0) until one lies beyond t_s."""
        while self._bumps_until_s <= t_s:
            self._bumps_until_s += self._bump_rng.exponential(1.0 / self.bump_rate_hz)
            self._bump_t_s.append(self._bumps_until_s)
            self._bump_sign.append(1.0 if self._bump_rng.random() < 0.5 else -1.0)


def _nonnegative(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name} must be a finite number >= 0, not {value!r}")
    return float(value)
