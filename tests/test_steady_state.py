"""The steady-state estimator: whole periods from the window's start, and honest 'not steady' flags."""

import math

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.model.steady_state import steady_state_velocity


def test_constant_speed_with_a_periodic_wobble_is_exact():
    t = np.linspace(0, 45, 9001)
    x = 0.4 * t + 0.05 * np.sin(2 * math.pi * 1.5 * t)
    ss = steady_state_velocity(t, x, 1 / 1.5, (15, 35))
    assert ss.steady and ss.n_periods == 30
    assert ss.v_ss_m_s == pytest.approx(0.4, rel=1e-9)
    assert ss.t_end_s == pytest.approx(35.0)


def test_largest_whole_number_of_periods_from_the_window_start():
    t = np.linspace(0, 45, 4501)
    ss = steady_state_velocity(t, 0.2 * t, 1 / 1.3, (15, 35))
    assert ss.n_periods == 26 and ss.t_start_s == 15.0
    assert ss.t_end_s == pytest.approx(15 + 26 / 1.3)


def test_accelerating_run_is_flagged_not_steady():
    t = np.linspace(0, 45, 4501)
    ss = steady_state_velocity(t, 0.01 * t**2, 1.0, (15, 35))
    assert not ss.steady and "halves differ" in ss.reason
    assert ss.v_second_half_m_s > ss.v_first_half_m_s


def test_at_rest_is_steady_at_zero():
    t = np.linspace(0, 45, 451)
    ss = steady_state_velocity(t, np.zeros_like(t), 1.0)
    assert ss.steady and ss.v_ss_m_s == 0.0


def test_one_period_cannot_be_judged():
    t = np.linspace(0, 10, 1001)
    ss = steady_state_velocity(t, t, 2.0, (5, 8))
    assert ss.n_periods == 1 and not ss.steady


@pytest.mark.parametrize(
    "window, message",
    [((15, 50), "does not fit"), ((20, 10), "end must come after"), ((15, 15.5), "shorter than one tail period")],
)
def test_bad_windows_are_refused(window, message):
    t = np.linspace(0, 45, 451)
    with pytest.raises(InputError, match=message):
        steady_state_velocity(t, t, 1.0, window)
