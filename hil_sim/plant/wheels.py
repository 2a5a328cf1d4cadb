"""The logger's three wheel encoders: scripted wheel motions (speed profiles with reversals) as exact edge times.

20,480 counts per wheel revolution at 4x decoding (hil_sim/reference_rig.toml). A wheel's speed is
piecewise linear in time between knots (constant acceleration in each piece; constant speed before
the first knot and after the last), so its angle is piecewise quadratic and every quadrature edge
has a closed-form time. The encoder conventions are the motor encoder's (encoder.py): count k covers
the angles [(k - 1/2) d, (k + 1/2) d), its A/B levels are count_levels(k), and turning forward A
leads B. An edge at time t reaches the chip at the first CPU cycle at or after t (ceil), so the
count at cycle c is the count of the angle at c / f_cpu: exactly what the edges up to c add up to.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from hil_sim.board_pins import LOGGER_PINS, wheel_pins
from hil_sim.errors import InputError
from hil_sim.model.jit import njit
from hil_sim.plant.encoder import CHANNEL_A, CHANNEL_B

WHEEL_COUNTS_PER_REV = 20480
WHEEL_NAMES = ("fl", "fr", "r")  # front left, front right, rear: the log's wheel_<name>_counts


class SpeedProfile:
    """A wheel's angular speed, piecewise linear through knots (t_s, rad/s), constant outside them.

    Parameters
    ----------
    knots : sequence of (t_s, speed_rad_s)
        Times non-decreasing and >= 0 (two knots at one time make a step in speed).
    angle0_rad : float
        The wheel's angle at t = 0.
    """

    def __init__(self, knots: Sequence[tuple[float, float]], angle0_rad: float = 0.0):
        pts = [(float(t), float(w)) for t, w in knots]
        if not pts or any(not (math.isfinite(t) and math.isfinite(w)) for t, w in pts):
            raise InputError("a speed profile needs at least one knot of finite (t_s, rad/s)")
        if pts[0][0] < 0 or any(b[0] < a[0] for a, b in zip(pts, pts[1:])):
            raise InputError(f"speed profile knot times must start at >= 0 and never decrease: {knots!r}")
        self.knots = tuple(pts)
        self.angle0_rad = float(angle0_rad)
        # Monotone segments: start time, start angle, start speed, acceleration (a piece whose speed changes sign is
        # split at its turning point, so the angle never turns back inside a segment).
        t0s, a0s, w0s, accs = [], [], [], []

        def add(t, a, w, acc):
            t0s.append(t)
            a0s.append(a)
            w0s.append(w)
            accs.append(acc)

        t, a = 0.0, self.angle0_rad
        if pts[0][0] > 0:
            add(0.0, a, pts[0][1], 0.0)
            t, a = pts[0][0], a + pts[0][1] * pts[0][0]
        for (ta, wa), (tb, wb) in zip(pts, pts[1:]):
            if tb == ta:
                continue
            acc = (wb - wa) / (tb - ta)
            if wa * wb < 0:
                tz = ta - wa / acc
                add(ta, a, wa, acc)
                a += wa * (tz - ta) + 0.5 * acc * (tz - ta) ** 2
                add(tz, a, 0.0, acc)
                a += 0.5 * acc * (tb - tz) ** 2
            else:
                add(ta, a, wa, acc)
                a += wa * (tb - ta) + 0.5 * acc * (tb - ta) ** 2
            t = tb
        add(t, a, pts[-1][1], 0.0)
        self._t0 = np.array(t0s)
        self._a0 = np.array(a0s)
        self._w0 = np.array(w0s)
        self._acc = np.array(accs)
        self._t1 = np.append(self._t0[1:], math.inf)

    @classmethod
    def constant(cls, speed_rad_s: float, angle0_rad: float = 0.0) -> SpeedProfile:
        """One speed for all time."""
        return cls([(0.0, speed_rad_s)], angle0_rad)

    @classmethod
    def trapezoids(cls, moves: Sequence[tuple[float, float]], start_s: float = 0.0, ramp_s: float = 0.1) -> SpeedProfile:
        """Moves one after another, each (duration_s, speed_rad_s), ramping ramp_s between speeds; at rest around them.

        A negative speed reverses: [(1, 10), (1, -6)] rolls forward at 10 rad/s then back at 6 rad/s.
        """
        knots, t, w = [(start_s, 0.0)], start_s, 0.0
        for duration_s, speed in moves:
            if duration_s <= ramp_s:
                raise InputError(f"a move of {duration_s} s is shorter than its {ramp_s} s ramp")
            knots += [(t + ramp_s, speed), (t + duration_s, speed)]
            t, w = t + duration_s, speed
        if w:
            knots.append((t + ramp_s, 0.0))
        return cls(knots)

    def _segment(self, t):
        i = np.searchsorted(self._t0, t, side="right") - 1
        return np.maximum(i, 0)

    def angle_rad(self, t_s):
        """The wheel's angle at t_s (scalar or array)."""
        t = np.asarray(t_s, dtype=np.float64)
        i = self._segment(t)
        dt = t - self._t0[i]
        angle = self._a0[i] + self._w0[i] * dt + 0.5 * self._acc[i] * dt * dt
        return float(angle) if angle.ndim == 0 else angle

    def speed_rad_s(self, t_s):
        """The wheel's angular speed at t_s (scalar or array)."""
        t = np.asarray(t_s, dtype=np.float64)
        i = self._segment(t)
        speed = self._w0[i] + self._acc[i] * (t - self._t0[i])
        return float(speed) if speed.ndim == 0 else speed

    def max_speed_rad_s(self) -> float:
        """The highest |speed| anywhere (at a knot)."""
        return max(abs(w) for _, w in self.knots)


def _levels(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) levels of counts' quadrature states, as encoder.count_levels."""
    q = counts & 3
    return ((q == 1) | (q == 2)).astype(np.uint8), (q >= 2).astype(np.uint8)


# The edge that leaves count k (by k & 3) going forward (+1) or backward (-1): the channel that changes and its new
# level. Forward: (0,0) -> A rises -> (1,0) -> B rises -> (1,1) -> A falls -> (0,1) -> B falls; backward the reverse.
_EDGE_CHANNEL = {
    1: np.array([CHANNEL_A, CHANNEL_B, CHANNEL_A, CHANNEL_B]),
    -1: np.array([CHANNEL_B, CHANNEL_A, CHANNEL_B, CHANNEL_A]),
}
_EDGE_LEVEL = {1: np.array([1, 1, 0, 0]), -1: np.array([1, 0, 0, 1])}
_EDGE_LEVELS = np.array([_EDGE_LEVEL[1], _EDGE_LEVEL[-1]], dtype=np.uint8)  # [forward, backward][k & 3]


@dataclasses.dataclass
class WheelEncoder:
    """One wheel's incremental encoder on two input pins, driven by a speed profile.

    direction: +1 when the encoder counts up as the wheel rolls forward, -1 when it is mounted the other way.
    """

    profile: SpeedProfile
    counts_per_rev: int = WHEEL_COUNTS_PER_REV
    direction: int = 1

    def __post_init__(self):
        if self.direction not in (1, -1) or int(self.counts_per_rev) < 4:
            raise InputError("direction is +1 or -1 and counts_per_rev at least 4")
        self._width = 2.0 * math.pi / self.counts_per_rev
        p = self.profile
        self._segments = list(zip(p._t0.tolist(), p._a0.tolist(), p._w0.tolist(), p._acc.tolist()))
        self._starts = p._t0.tolist()

    def counts_at(self, t_s):
        """The count (4x decoded, 0 at angle 0) at t_s: what a decoder that saw every edge holds."""
        if np.ndim(t_s) == 0:
            return self._count(float(t_s))
        x = self.direction * np.asarray(self.profile.angle_rad(t_s)) / self._width + 0.5
        return np.floor(x).astype(np.int64)

    def _count(self, t: float) -> int:
        i = max(0, bisect.bisect_right(self._starts, t) - 1)
        t0, a0, w0, acc = self._segments[i]
        dt = t - t0
        return math.floor(self.direction * (a0 + w0 * dt + 0.5 * acc * dt * dt) / self._width + 0.5)

    def levels_at(self, t_s: float) -> tuple[int, int]:
        """(A, B) pin levels at t_s."""
        a, b = _levels(np.array([self.counts_at(t_s)]))
        return int(a[0]), int(b[0])

    def edges(self, c0: int, c1: int, f_cpu_hz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges that reach the chip in cycles (c0, c1]: (cycles int64, channels, new levels), in time order.

        Consecutive windows chain exactly: the edges of (c0, c1] take the count from counts_at(c0 / f) to
        counts_at(c1 / f), each edge changing it by one.
        """
        ta, tb = c0 / f_cpu_hz, c1 / f_cpu_hz
        first = max(0, bisect.bisect_right(self._starts, ta) - 1)
        last = max(0, bisect.bisect_right(self._starts, tb) - 1)
        bounds = [ta, *self._starts[first + 1 : last + 1], tb]
        ks = [self._count(t) for t in bounds]
        cycles, channels, levels = [], [], []
        for j, seg in enumerate(range(first, last + 1)):
            k_start, k_end = ks[j], ks[j + 1]
            if k_start == k_end:
                continue
            s = 1 if k_end > k_start else -1
            t0, a0, w0, acc = self._segments[seg]
            k = np.arange(k_start, k_end, s, dtype=np.int64)  # the counts each edge leaves
            delta = (k + 0.5 * s) * (self._width * self.direction) - a0  # wheel angles of the edges, from a0
            motion = 1.0 if delta[-1] >= 0 else -1.0  # the wheel's direction in this segment
            denom = w0 + motion * np.sqrt(np.maximum(0.0, w0 * w0 + 2.0 * acc * delta))
            denom[denom == 0.0] = 1.0  # only where delta is 0 too: the edge is at the segment's start
            dt = 2.0 * delta / denom  # the stable root of a0 + w0 dt + acc dt^2 / 2 = boundary
            cycles.append(np.ceil((t0 + dt) * f_cpu_hz))
            q = k & 3
            channels.append(_EDGE_CHANNEL[s][q])
            levels.append(_EDGE_LEVEL[s][q])
        if not cycles:
            empty = np.empty(0, dtype=np.int64)
            return empty, empty.copy(), empty.copy()
        if len(cycles) == 1:
            cyc, ch, lv = cycles[0], channels[0], levels[0]
        else:
            cyc, ch, lv = np.concatenate(cycles), np.concatenate(channels), np.concatenate(levels)
        cyc = np.maximum.accumulate(np.minimum(np.maximum(cyc, c0 + 1), c1).astype(np.int64))
        return cyc, ch, lv


class WheelSet:
    """The three wheel encoders of the logger and their pins: [(port, pin A, pin B)] in WHEEL_NAMES order.

    The default pins are logger_hw.h's (port K on the reference logger: front left A=PK0 B=PK1, front right
    A=PK2 B=PK3, rear A=PK4 B=PK5).
    """

    PINS = wheel_pins(LOGGER_PINS)

    def __init__(self, encoders: Sequence[WheelEncoder], pins: Sequence[tuple[str, int, int]] = PINS):
        if len(encoders) != len(pins):
            raise InputError(f"{len(encoders)} encoders for {len(pins)} pin pairs")
        self.encoders = tuple(encoders)
        self.pins = tuple(pins)

    @classmethod
    def at_rest(cls, counts_per_rev: int = WHEEL_COUNTS_PER_REV) -> WheelSet:
        return cls([WheelEncoder(SpeedProfile.constant(0.0), counts_per_rev) for _ in WHEEL_NAMES])

    def counts_at(self, t_s) -> tuple:
        """Each wheel's count at t_s (ints, or arrays for an array of times)."""
        return tuple(e.counts_at(t_s) for e in self.encoders)

    def levels_at(self, t_s: float) -> list[tuple[str, int, int]]:
        """[(port, pin, level)] of every encoder pin at t_s."""
        out = []
        for enc, (port, pin_a, pin_b) in zip(self.encoders, self.pins):
            a, b = enc.levels_at(t_s)
            out += [(port, pin_a, a), (port, pin_b, b)]
        return out

    def edges(self, c0: int, c1: int, f_cpu_hz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every encoder's edges in cycles (c0, c1], merged in time order: (cycles, port bytes, pins, levels)."""
        parts = []
        for enc, (port, pin_a, pin_b) in zip(self.encoders, self.pins):
            cycles, channels, levels = enc.edges(c0, c1, f_cpu_hz)
            if cycles.size:
                pins = np.where(channels == CHANNEL_A, pin_a, pin_b)
                parts.append((cycles, np.full(cycles.size, ord(port), dtype=np.uint8), pins, levels))
        if not parts:
            empty = np.empty(0, dtype=np.int64)
            return empty, empty.astype(np.uint8), empty, empty
        cycles, ports, pins, levels = (np.concatenate(x) for x in zip(*parts))
        order = np.argsort(cycles, kind="stable")
        return cycles[order], ports[order], pins[order], levels[order]


@njit
def _rolled_edges(times, pos, edge_pin, edge_level, c0, c1, f_cpu_hz, out_cycles, out_pins, out_levels, out_wheel):
    """The quadrature edges of wheels whose positions (counts, float) are linear between times (s): one row of pos
    per time, one column per wheel. Each wheel's edges in (c0, c1], then all merged by cycle keeping each wheel's
    order. edge_pin[w, d, q] / edge_level[d, q]: the pin and new level of the edge that leaves count k (q = k & 3)
    forward (d = 0) or backward (d = 1). Returns the number of edges, or -1 when the outputs are too short."""
    n_wheels = pos.shape[1]
    cap = out_cycles.size
    starts = np.zeros(n_wheels + 1, np.int64)
    n = 0
    for w in range(n_wheels):  # each wheel's edges, in time order, one after the other
        starts[w] = n
        for seg in range(times.size - 1):
            pa, pb = pos[seg, w], pos[seg + 1, w]
            k_start, k_end = np.floor(pa + 0.5), np.floor(pb + 0.5)
            if k_start == k_end:
                continue
            t0, scale = times[seg], (times[seg + 1] - times[seg]) / (pb - pa)
            step = 1 if k_end > k_start else -1
            d = 0 if step > 0 else 1
            k = int(k_start)
            while k != int(k_end):
                if n >= cap:
                    return -1
                cycle = np.ceil((t0 + (k + 0.5 * step - pa) * scale) * f_cpu_hz)
                cycle = min(max(cycle, c0 + 1), c1)
                q = k & 3
                out_cycles[n] = int(cycle)
                out_pins[n] = edge_pin[w, d, q]
                out_levels[n] = edge_level[d, q]
                out_wheel[n] = w
                n += 1
                k += step
    starts[n_wheels] = n
    if n_wheels > 1 and n > 0:  # merge: stable by cycle (insertion sort; each wheel's run is sorted already)
        for i in range(1, n):
            c, p, lv, wh = out_cycles[i], out_pins[i], out_levels[i], out_wheel[i]
            j = i - 1
            while j >= 0 and out_cycles[j] > c:
                out_cycles[j + 1], out_pins[j + 1], out_levels[j + 1], out_wheel[j + 1] = (
                    out_cycles[j],
                    out_pins[j],
                    out_levels[j],
                    out_wheel[j],
                )
                j -= 1
            out_cycles[j + 1], out_pins[j + 1], out_levels[j + 1], out_wheel[j + 1] = c, p, lv, wh
    return n


class RolledWheels:
    """The three wheel encoders driven by the distances their contact points have rolled, appended as a plant moves.

    The rig appends (time, three distances) after every plant step; between two such knots each distance is linear
    in time, so every edge has a closed-form time, as for WheelEncoder. Count k covers the distances
    [(k - 1/2), (k + 1/2)) / counts_per_metre: the same convention as a wheel turned by a speed profile. It offers
    WheelSet's interface (counts_at, levels_at, edges), in WHEEL_NAMES order on WheelSet.PINS.

    """

    def __init__(self, counts_per_metre: float, pins: Sequence[tuple[str, int, int]] = WheelSet.PINS):
        if not counts_per_metre > 0:
            raise InputError(f"counts_per_metre must be > 0, not {counts_per_metre!r}")
        self.counts_per_metre = float(counts_per_metre)
        self.pins = tuple(pins)
        self._t = [0.0]
        self._p = [(0.0,) * len(self.pins)]  # distances in counts (floats), at each knot
        self._arrays: tuple[np.ndarray, np.ndarray] | None = None
        # The pin of the edge that leaves count k (by k & 3) going forward / backward, for each wheel.
        self._edge_pin = np.array(
            [[[pa if _EDGE_CHANNEL[s][q] == CHANNEL_A else pb for q in range(4)] for s in (1, -1)] for _, pa, pb in self.pins],
            dtype=np.uint8,
        )
        self._port = np.array([ord(port) for port, _, _ in self.pins], dtype=np.uint8)
        self._grow(1024)

    def append(self, t_s: float, distances_m) -> None:
        """The distances rolled (m, signed, one per wheel) at t_s, later than the last knot's time."""
        if not t_s > self._t[-1]:
            raise InputError(f"wheel knots must move forward in time ({t_s} after {self._t[-1]})")
        cpm = self.counts_per_metre
        self._t.append(float(t_s))
        self._p.append(tuple(float(d) * cpm for d in distances_m))

    def _knots(self) -> tuple[np.ndarray, np.ndarray]:
        if self._arrays is None or self._arrays[0].size != len(self._t):
            self._arrays = (np.array(self._t), np.array(self._p))
        return self._arrays

    def distances_m(self, t_s) -> np.ndarray:
        """The distances rolled at t_s: shape (3,), or (n, 3) for n times (linear between knots, held after the last)."""
        t, p = self._knots()
        return np.stack([np.interp(t_s, t, p[:, j]) for j in range(p.shape[1])], axis=-1) / self.counts_per_metre

    def last_distances_m(self) -> tuple[float, ...]:
        """The distances at the last knot."""
        return tuple(v / self.counts_per_metre for v in self._p[-1])

    def counts_at(self, t_s) -> tuple:
        """Each wheel's count at t_s: ints, or int64 arrays for an array of times."""
        k = np.floor(self.distances_m(t_s) * self.counts_per_metre + 0.5).astype(np.int64)
        return tuple(int(v) for v in k) if np.ndim(t_s) == 0 else tuple(k[:, j] for j in range(k.shape[1]))

    def levels_at(self, t_s: float) -> list[tuple[str, int, int]]:
        """[(port, pin, level)] of every encoder pin at t_s."""
        a, b = _levels(np.array(self.counts_at(t_s), dtype=np.int64))
        out = []
        for j, (port, pin_a, pin_b) in enumerate(self.pins):
            out += [(port, pin_a, int(a[j])), (port, pin_b, int(b[j]))]
        return out

    def _at(self, i: int, t: float) -> tuple[float, ...]:
        """Positions at time t, which lies in knot segment [i - 1, i] (or at/after the last knot)."""
        ts, ps = self._t, self._p
        if i >= len(ts):
            return ps[-1]
        if i == 0 or t >= ts[i]:
            return ps[i]
        w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        return tuple(a + w * (b - a) for a, b in zip(ps[i - 1], ps[i]))

    def edges(self, c0: int, c1: int, f_cpu_hz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every edge in cycles (c0, c1], merged in time order: (cycles, port bytes, pins, levels), as WheelSet.edges.

        The knots must already cover c1 / f_cpu_hz. The edges come from a compiled kernel (_rolled_edges): at the
        robot's top speed the three wheels make over 100 edges a millisecond, where Python's per-edge cost would be
        most of the rig's own time.
        """
        ta, tb = c0 / f_cpu_hz, c1 / f_cpu_hz
        ts = self._t
        lo, hi = bisect.bisect_right(ts, ta), bisect.bisect_left(ts, tb)
        times = np.array([ta, *ts[lo:hi], tb])
        pos = np.array([self._at(lo, ta), *self._p[lo:hi], self._at(hi, tb)])
        while True:
            n = _rolled_edges(
                times,
                pos,
                self._edge_pin,
                _EDGE_LEVELS,
                c0,
                c1,
                float(f_cpu_hz),
                self._cycles,
                self._pins_out,
                self._levels_out,
                self._wheel_out,
            )
            if n >= 0:
                break
            self._grow(2 * self._cycles.size)
        return (
            self._cycles[:n].copy(),
            self._port[self._wheel_out[:n]],
            self._pins_out[:n].astype(np.int64),
            self._levels_out[:n].astype(np.int64),
        )

    def _grow(self, size: int) -> None:
        self._cycles = np.empty(size, np.int64)
        self._pins_out = np.empty(size, np.uint8)
        self._levels_out = np.empty(size, np.uint8)
        self._wheel_out = np.empty(size, np.int64)
