"""The imposed joint angle phi(t): a sine with an optional smooth amplitude ramp, samples from a CSV, or a
measured joint angle smoothed for the model (quantized encoder samples)."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline, make_lsq_spline

from hil_sim.errors import InputError


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 10s^3 - 15s^4 + 6s^5 clipped to [0, 1], and its first two derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    value = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    first = 30.0 * s**2 * (1.0 - s) ** 2
    second = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return value, first, second


@dataclasses.dataclass(frozen=True)
class SinePhi:
    """phi(t) = r(t) a sin(2 pi f t + beta), r a quintic ramp from 0 to 1 over ramp_s (0: no ramp)."""

    amp_rad: float
    freq_hz: float
    beta_rad: float = 0.0
    ramp_s: float = 0.0

    def __post_init__(self):
        for name in ("amp_rad", "freq_hz", "beta_rad", "ramp_s"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"phi input: {name} must be finite")
        if self.freq_hz <= 0:
            raise InputError(f"phi input: frequency must be > 0 Hz, not {self.freq_hz}")
        if not 0 <= abs(self.amp_rad) < math.pi / 2:
            raise InputError(f"phi input: amplitude must be below 90 deg, not {math.degrees(self.amp_rad):.1f} deg")
        if self.ramp_s < 0:
            raise InputError(f"phi input: ramp must be >= 0 s, not {self.ramp_s}")

    @property
    def period_s(self) -> float:
        """One tail period."""
        return 1.0 / self.freq_hz

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi, phidot, phiddot (rad, rad/s, rad/s^2) at the times t_s."""
        t_s = np.asarray(t_s, dtype=np.float64)
        omega = 2.0 * math.pi * self.freq_hz
        arg = omega * t_s + self.beta_rad
        s, c = np.sin(arg), np.cos(arg)
        wave, wave_d, wave_dd = self.amp_rad * s, self.amp_rad * omega * c, -self.amp_rad * omega**2 * s
        if self.ramp_s <= 0:
            return wave, wave_d, wave_dd
        r, r_d, r_dd = _smoothstep(t_s / self.ramp_s)
        r_d, r_dd = r_d / self.ramp_s, r_dd / self.ramp_s**2
        return r * wave, r_d * wave + r * wave_d, r_dd * wave + 2.0 * r_d * wave_d + r * wave_dd


@dataclasses.dataclass(frozen=True)
class SampledPhi:
    """phi(t) from samples, interpolated by a C2 cubic spline (derivatives from the spline)."""

    t_s: np.ndarray
    phi_rad: np.ndarray
    freq_hz: float | None = None

    def __post_init__(self):
        t_s, phi = np.asarray(self.t_s, float), np.asarray(self.phi_rad, float)
        if t_s.ndim != 1 or t_s.shape != phi.shape or t_s.size < 4:
            raise InputError("phi samples: need at least 4 (t, phi) pairs of equal length")
        if not (np.all(np.isfinite(t_s)) and np.all(np.isfinite(phi))):
            raise InputError("phi samples: times and angles must be finite numbers")
        if np.any(np.diff(t_s) <= 0):
            raise InputError("phi samples: times must be strictly increasing")
        if np.any(np.abs(phi) >= math.pi / 2):
            raise InputError("phi samples: |phi| must stay below 90 deg")
        object.__setattr__(self, "_spline", CubicSpline(t_s, phi))

    @property
    def period_s(self) -> float | None:
        """The tail period if a frequency was given, else None."""
        return None if self.freq_hz is None else 1.0 / self.freq_hz

    @property
    def end_s(self) -> float:
        """The last sample time: simulations may not run past it."""
        return float(self.t_s[-1])

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi, phidot, phiddot at the times t_s, which must lie within the samples."""
        t_s = np.asarray(t_s, dtype=np.float64)
        if t_s.size and (t_s.min() < self.t_s[0] - 1e-9 or t_s.max() > self.t_s[-1] + 1e-9):
            raise InputError(f"phi samples cover {self.t_s[0]:g} to {self.t_s[-1]:g} s, not {t_s.min():g} to {t_s.max():g} s")
        spline = self._spline
        return spline(t_s), spline(t_s, 1), spline(t_s, 2)


SMOOTH_KNOTS_PER_PERIOD = 40  # knots of the smoothed phi per tail period: 25 ms at 1 Hz, 12.5 ms at 2 Hz (docs/study.md)
SMOOTH_DEGREE = 5  # quintic: phidd is C3


@dataclasses.dataclass(frozen=True)
class SmoothedPhi:
    """phi(t) from a joint encoder's samples: a least-squares quintic spline with knots_per_period knots per
    tail period, and its derivatives.

    A spline through quantized samples (SampledPhi) puts the quantization into phid and phidd, and the
    model's thrust, which grows with phid^2, takes their variance as speed: the virtual rig's 12-bit
    encoder at 200 Hz drives the model 0.5 to 0.9 % fast. Knots far apart lose the drive's own tracking
    ripple, which is real motion with thrust in it. The first weighs most at small amplitudes, the second
    at large ones; 40 knots per period balances them on the virtual rig (docs/study.md).
    rms_residual_rad says how far the samples are from the spline: the quantization's 0.03 deg, more where
    the joint moved faster than the knots can follow (a stop).
    """

    t_s: np.ndarray
    phi_rad: np.ndarray
    freq_hz: float
    knots_per_period: float = SMOOTH_KNOTS_PER_PERIOD

    def __post_init__(self):
        t_s, phi = np.asarray(self.t_s, float), np.asarray(self.phi_rad, float)
        if not (math.isfinite(self.freq_hz) and self.freq_hz > 0):
            raise InputError(f"phi samples: the tail frequency must be > 0 Hz, not {self.freq_hz}")
        if not (math.isfinite(self.knots_per_period) and self.knots_per_period > 0):
            raise InputError(f"phi samples: knots per period must be > 0, not {self.knots_per_period}")
        if t_s.ndim != 1 or t_s.shape != phi.shape or t_s.size < 4 * (SMOOTH_DEGREE + 1):
            raise InputError(f"phi samples: need at least {4 * (SMOOTH_DEGREE + 1)} (t, phi) pairs of equal length")
        if not (np.all(np.isfinite(t_s)) and np.all(np.isfinite(phi))):
            raise InputError("phi samples: times and angles must be finite numbers")
        if np.any(np.diff(t_s) <= 0):
            raise InputError("phi samples: times must be strictly increasing")
        step = 1.0 / (self.freq_hz * self.knots_per_period)
        inner = np.arange(t_s[0] + step, t_s[-1] - 0.5 * step, step)
        k = SMOOTH_DEGREE
        knots = np.concatenate([np.full(k + 1, t_s[0]), inner, np.full(k + 1, t_s[-1])])
        try:
            spline = make_lsq_spline(t_s, phi, knots, k=k)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise InputError(f"phi samples: too sparse for knots every {1000 * step:g} ms ({exc})") from None
        object.__setattr__(self, "_splines", (spline, spline.derivative(1), spline.derivative(2)))
        object.__setattr__(self, "rms_residual_rad", float(np.sqrt(np.mean((spline(t_s) - phi) ** 2))))

    @property
    def period_s(self) -> float:
        """One tail period."""
        return 1.0 / self.freq_hz

    @property
    def end_s(self) -> float:
        """The last sample time: simulations may not run past it."""
        return float(self.t_s[-1])

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi, phidot, phiddot at the times t_s, which must lie within the samples."""
        t_s = np.asarray(t_s, dtype=np.float64)
        if t_s.size and (t_s.min() < self.t_s[0] - 1e-9 or t_s.max() > self.t_s[-1] + 1e-9):
            raise InputError(f"phi samples cover {self.t_s[0]:g} to {self.t_s[-1]:g} s, not {t_s.min():g} to {t_s.max():g} s")
        t_s = np.clip(t_s, self.t_s[0], self.t_s[-1])
        value, first, second = self._splines
        return value(t_s), first(t_s), second(t_s)


def read_phi_csv(path: str | Path, freq_hz: float | None = None) -> SampledPhi:
    """Read a CSV with a header naming columns `t` (s) and `phi` (rad), as measured joint angles."""
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is None or not {"t", "phi"} <= set(reader.fieldnames):
                raise InputError(f"{path}: needs a header with columns 't' (s) and 'phi' (rad)")
            rows = [(row["t"], row["phi"]) for row in reader]
    except FileNotFoundError:
        raise InputError(f"phi CSV not found: {path}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: not a readable CSV ({exc})") from None
    try:
        t_s = np.array([float(t) for t, _ in rows])
        phi = np.array([float(p) for _, p in rows])
    except (TypeError, ValueError):
        raise InputError(f"{path}: every 't' and 'phi' value must be a number") from None
    return SampledPhi(t_s, phi, freq_hz)
