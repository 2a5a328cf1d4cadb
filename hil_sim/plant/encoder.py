"""The gearmotor's quadrature encoder: counts, A/B levels and the edges crossed between two shaft angles.

64 counts per motor revolution at 4x decoding (16 cycles per channel). Count k covers the shaft
angles [(k - 1/2) d, (k + 1/2) d), d = 2 pi / 64, so an edge lies half a count from each integer
count and a shaft at rest at 0 rad sits mid-state instead of on an edge. The quadrature state of
count k is k mod 4 -> (A, B) = (0, 0), (1, 0), (1, 1), (0, 1): turning forward (increasing angle)
A leads B (A rises, B rises, A falls, B falls); turning backward B leads A. Every edge changes
exactly one channel and the count by one, so the number of edges between two angles is their
count difference.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hil_sim.model.jit import njit

CHANNEL_A = 0
CHANNEL_B = 1


class EncoderEdge(NamedTuple):
    """One channel transition: when (fraction of the step, in [0, 1]), which channel, new level."""

    t_frac: float
    channel: int
    level: int


@njit
def angle_counts(angle_rad, counts_per_rev):
    """The integer count (4x decoded) at a shaft angle."""
    return int(math.floor(angle_rad * counts_per_rev / (2.0 * math.pi) + 0.5))


@njit
def count_levels(count):
    """(A, B) levels of a count's quadrature state."""
    q = count & 3
    return (1 if q == 1 or q == 2 else 0), (1 if q >= 2 else 0)


@njit
def trace_edges(trace, counts_per_rev, t_frac, channel, level):
    """Edges crossed along a trace of shaft angles at equal time intervals (linear within each).

    Writes up to len(t_frac) edges (time as a fraction of the whole trace) and returns how many
    there are; a return above the capacity asks the caller to retry with larger arrays.
    """
    width = 2.0 * math.pi / counts_per_rev
    intervals = len(trace) - 1
    n = 0
    for j in range(intervals):
        a0, a1 = trace[j], trace[j + 1]
        k = angle_counts(a0, counts_per_rev)
        k_end = angle_counts(a1, counts_per_rev)
        step = 1 if k_end > k else -1
        while k != k_end:
            boundary = (k + 0.5 * step) * width
            f = min(1.0, max(0.0, (boundary - a0) / (a1 - a0)))
            a_old, b_old = count_levels(k)
            k += step
            a_new, b_new = count_levels(k)
            if n < len(t_frac):
                t_frac[n] = (j + f) / intervals
                channel[n] = CHANNEL_A if a_new != a_old else CHANNEL_B
                level[n] = a_new if a_new != a_old else b_new
            n += 1
    return n


class EdgeBuffer:
    """Reusable output arrays for trace_edges, grown on demand."""

    def __init__(self, capacity: int = 256):
        self._alloc(capacity)

    def _alloc(self, capacity: int) -> None:
        self.t_frac = np.empty(capacity)
        self.channel = np.empty(capacity, dtype=np.int64)
        self.level = np.empty(capacity, dtype=np.int64)

    def edges(self, trace: np.ndarray, counts_per_rev: int) -> tuple[EncoderEdge, ...]:
        """The edges along a trace of shaft angles, in time order."""
        n = trace_edges(trace, counts_per_rev, self.t_frac, self.channel, self.level)
        if n > len(self.t_frac):
            self._alloc(2 * n)
            n = trace_edges(trace, counts_per_rev, self.t_frac, self.channel, self.level)
        if n == 0:
            return ()
        return tuple(map(EncoderEdge, self.t_frac[:n].tolist(), self.channel[:n].tolist(), self.level[:n].tolist()))


def encoder_edges(angle0_rad: float, angle1_rad: float, counts_per_rev: int = 64) -> list[EncoderEdge]:
    """The A/B edges crossed as the shaft turns from angle0 to angle1 at constant speed over one step.

    Each edge's t_frac is where in the step it happens, so a caller can schedule it at an exact time.
    """
    return list(
        EdgeBuffer(max(4, abs(angle_counts(angle1_rad, counts_per_rev) - angle_counts(angle0_rad, counts_per_rev)))).edges(
            np.array([angle0_rad, angle1_rad], dtype=np.float64), counts_per_rev
        )
    )
