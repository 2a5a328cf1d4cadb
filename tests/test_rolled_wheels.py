"""The wheels driven by a plant's rolled distances: edges at exact cycles that add up to the true counts."""

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.plant.wheels import RolledWheels, WheelSet

F_CPU = 16_000_000
STATE = {(0, 0): 0, (1, 0): 1, (1, 1): 2, (0, 1): 3}  # quadrature states in forward order


def _replay(wheels: RolledWheels, c_end: int, step: int) -> list[int]:
    """Decode every edge of (0, c_end] in windows of step cycles, as the logger's ISR would; check counts each time."""
    levels = {(port, pin): level for port, pin, level in wheels.levels_at(0.0)}
    counts = list(wheels.counts_at(0.0))
    last = 0
    for c0 in range(0, c_end, step):
        cycles, ports, pins, new = wheels.edges(c0, c0 + step, F_CPU)
        assert np.all(np.diff(cycles) >= 0) and (cycles.size == 0 or (cycles[0] > c0 and cycles[-1] <= c0 + step))
        for cycle, port, pin, level in zip(cycles.tolist(), ports.tolist(), pins.tolist(), new.tolist()):
            j = next(i for i, (p, a, b) in enumerate(wheels.pins) if ord(p) == port and pin in (a, b))
            _, a_pin, b_pin = wheels.pins[j]
            before = (levels[(chr(port), a_pin)], levels[(chr(port), b_pin)])
            assert levels[(chr(port), pin)] != level, "an edge must change its pin"
            levels[(chr(port), pin)] = level
            after = (levels[(chr(port), a_pin)], levels[(chr(port), b_pin)])
            counts[j] += {1: 1, 3: -1}[(STATE[after] - STATE[before]) % 4]
            assert cycle >= last
            last = cycle
        assert tuple(counts) == wheels.counts_at((c0 + step) / F_CPU)
    return counts


def test_edges_of_rolled_paths_add_up_to_their_counts_forward_back_and_still():
    wheels = RolledWheels(counts_per_metre=93_000.0)
    t = np.arange(1, 401) * 500e-6  # 0.2 s of 500 us knots
    paths = np.stack(
        [
            0.02 * np.sin(2 * np.pi * 7.5 * t) + 0.05 * t,  # back and forth, drifting forward
            -0.3 * t,  # backwards
            np.zeros_like(t),
        ],
        axis=1,
    )  # still
    for ti, di in zip(t, paths):
        wheels.append(float(ti), di)
    final = _replay(wheels, round(t[-1] * F_CPU), 16_000)
    assert final == [int(np.floor(d * 93_000.0 + 0.5)) for d in paths[-1]]


def test_an_edge_falls_where_the_linear_path_crosses_its_boundary():
    wheels = RolledWheels(counts_per_metre=1000.0)  # 1 mm per count
    wheels.append(1e-3, (0.003, 0.0, 0.0))  # 3 mm in 1 ms: boundaries at 0.5, 1.5, 2.5 mm
    cycles, ports, pins, levels = wheels.edges(0, 16_000, F_CPU)
    assert cycles.tolist() == [np.ceil(t * 1e-3 / 3 * F_CPU) for t in (0.5, 1.5, 2.5)]
    assert pins.tolist() == [0, 1, 0] and levels.tolist() == [1, 1, 0] and set(ports.tolist()) == {ord("K")}


def test_they_sit_on_the_loggers_wheel_pins():
    assert RolledWheels(1000.0).pins == WheelSet.PINS


def test_knots_must_move_forward_in_time():
    wheels = RolledWheels(1000.0)
    wheels.append(1e-3, (0.0, 0.0, 0.0))
    with pytest.raises(InputError):
        wheels.append(1e-3, (0.1, 0.0, 0.0))
