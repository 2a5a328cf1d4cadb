"""The realized tail angle against the commanded one: fitted sine, offset, frequency, and trough flattening.

The paper (Fig. 6) found the realized phi shifted upward with flattened troughs (asymmetric gearmotor
friction saturating the controller). A least-squares fit of

    phi(t) = offset + a1 sin(2 pi f t + b1) + a2 sin(4 pi f t + b2) + a3 sin(6 pi f t + b3)

gives the amplitude a1, the offset and the harmonics that distort the shape. `trough_flattening`
compares the mean depth of the troughs with the mean height of the peaks, both from the offset:
0 for a clean sine, > 0 when the troughs are shallower than the peaks (flattened), < 0 for the peaks.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from hil_sim.errors import InputError

HARMONICS = 3


@dataclasses.dataclass(frozen=True)
class PhiFit:
    """A fitted tail angle; angles in rad (degrees in as_dict)."""

    freq_hz: float
    amplitude_rad: float
    offset_rad: float
    phase_rad: float
    harmonic_ratio: float  # sqrt(a2^2 + a3^2) / a1: 0 for a pure sine
    trough_flattening: float
    rms_residual_rad: float

    def as_dict(self) -> dict:
        """JSON fields in degrees."""
        return {
            "freq_hz": self.freq_hz,
            "amplitude_deg": math.degrees(self.amplitude_rad),
            "offset_deg": math.degrees(self.offset_rad),
            "phase_rad": self.phase_rad,
            "harmonic_ratio": self.harmonic_ratio,
            "trough_flattening": self.trough_flattening,
            "rms_residual_deg": math.degrees(self.rms_residual_rad),
        }


def estimate_frequency(t_s, phi_rad) -> float:
    """The dominant frequency of phi (Hz): the peak of its periodogram, refined by a parabola through it."""
    t, phi = np.asarray(t_s, float), np.asarray(phi_rad, float)
    if t.size < 16:
        raise InputError("phi: at least 16 samples are needed to estimate the tail frequency")
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)
    values = np.interp(grid, t, phi - phi.mean()) * np.hanning(grid.size)
    spectrum = np.abs(np.fft.rfft(values, n=8 * grid.size))
    freqs = np.fft.rfftfreq(8 * grid.size, dt)
    k = int(np.argmax(spectrum[1:]) + 1)
    if k + 1 >= spectrum.size or spectrum[k] <= 0:
        raise InputError("phi: no oscillation found to estimate the tail frequency from")
    a, b, c = np.log(spectrum[k - 1 : k + 2] + 1e-300)
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    return float(freqs[k] + shift * (freqs[1] - freqs[0]))


def _design(t: np.ndarray, freq: float) -> np.ndarray:
    columns = [np.ones_like(t)]
    for k in range(1, HARMONICS + 1):
        w = 2 * math.pi * k * freq
        columns += [np.sin(w * t), np.cos(w * t)]
    return np.column_stack(columns)


def fit_phi(t_s, phi_rad, freq_hz: float | None = None, fit_frequency: bool = True) -> PhiFit:
    """Fit the tail angle over the given samples (use a steady window). freq_hz starts the fit (estimated
    from the data when None); with fit_frequency the frequency is refined by least squares."""
    t, phi = np.asarray(t_s, float), np.asarray(phi_rad, float)
    if t.shape != phi.shape or t.size < 16:
        raise InputError("phi: need at least 16 (t, phi) samples of equal length")
    freq = estimate_frequency(t, phi) if freq_hz is None else float(freq_hz)
    if not (math.isfinite(freq) and freq > 0):
        raise InputError(f"phi: the tail frequency must be > 0 Hz, not {freq}")

    def linear(f):
        design = _design(t - t[0], f)
        coef, *_ = np.linalg.lstsq(design, phi, rcond=None)
        return coef, phi - design @ coef

    if fit_frequency:
        freq = float(least_squares(lambda f: linear(f[0])[1], [freq], x_scale=[freq * 1e-2]).x[0])
    coef, residual = linear(freq)
    a1 = math.hypot(coef[1], coef[2])
    higher = math.sqrt(sum(coef[2 * k + 1] ** 2 + coef[2 * k + 2] ** 2 for k in range(1, HARMONICS)))
    offset = float(coef[0])
    period = 1.0 / freq
    peaks, troughs = [], []
    start = t[0]
    while start + period <= t[-1] + 1e-9:
        sel = (t >= start) & (t < start + period)
        if sel.any():
            peaks.append(phi[sel].max() - offset)
            troughs.append(offset - phi[sel].min())
        start += period
    flattening = 1.0 - float(np.mean(troughs)) / float(np.mean(peaks)) if peaks and np.mean(peaks) > 0 else 0.0
    phase = math.atan2(coef[2], coef[1]) - 2 * math.pi * freq * t[0]  # of a1 sin(2 pi f t + phase), absolute t
    phase = (phase + math.pi) % (2 * math.pi) - math.pi
    return PhiFit(freq, a1, offset, phase, higher / a1 if a1 > 0 else math.inf, flattening, float(np.sqrt(np.mean(residual**2))))
