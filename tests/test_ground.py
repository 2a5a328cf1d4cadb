"""Ground perturbations (hil_sim.plant.ground): reproducible, off by default, a true Wiener walk, bumps, veering."""

import math

import numpy as np
import pytest

from hil_sim.errors import InputError, ParameterError
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.params import load_params
from hil_sim.plant.ground import GroundPerturbations
from host.analysis.window import detrend

PARAMS = load_params()


def _kicks(ground, times):
    return [ground.heading_kick_rad(t0, t1) for t0, t1 in zip(times[:-1], times[1:])]


def test_the_same_seed_gives_the_same_kicks_and_bumps():
    times = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(1e-4, 2e-3, 200)])
    make = dict(heading_rate_sigma_rad_s=0.02, bump_rate_hz=5.0, bump_accel_m_s2=1.5)
    a, b = GroundPerturbations(4, **make), GroundPerturbations(4, **make)
    assert _kicks(a, times) == _kicks(b, times)
    assert _kicks(GroundPerturbations(5, **make), times) != _kicks(GroundPerturbations(4, **make), times)
    probe = np.linspace(0.0, 5.0, 5001)
    forward = [a.bump_m_s2(t) for t in probe]
    backward = [b.bump_m_s2(t) for t in probe[::-1]][::-1]
    assert forward == backward  # a pure function of t, whatever the order of the queries
    assert any(forward)
    # The two streams are independent: switching the heading walk off leaves the bumps as they were.
    c = GroundPerturbations(4, bump_rate_hz=5.0, bump_accel_m_s2=1.5)
    assert [c.bump_m_s2(t) for t in probe] == forward


def test_off_means_zero():
    for ground in (GroundPerturbations.off(), GroundPerturbations(3)):
        assert not ground.enabled
        assert ground.heading_kick_rad(0.0, 10.0) == 0.0
        assert all(ground.bump_m_s2(t) == 0.0 for t in np.linspace(0, 10, 101))
    on = GroundPerturbations(3, heading_rate_sigma_rad_s=0.1)
    assert on.enabled and on.heading_kick_rad(1.0, 1.0) == 0.0
    with pytest.raises(InputError):
        on.heading_kick_rad(2.0, 1.0)
    with pytest.raises(ParameterError):
        GroundPerturbations(1, heading_rate_sigma_rad_s=-0.1)
    with pytest.raises(ParameterError):
        GroundPerturbations(1, bump_duration_s=0.0)


@pytest.mark.parametrize("step_s", [0.5, 0.047])
def test_the_heading_walk_has_variance_sigma_squared_t_whatever_the_step(step_s):
    sigma, total_s, seeds = 0.03, 4.0, 20000
    times = np.r_[np.arange(0.0, total_s, step_s), total_s]
    ends = np.array([sum(_kicks(GroundPerturbations(seed, heading_rate_sigma_rad_s=sigma), times)) for seed in range(seeds)])
    # The sample variance of 20,000 normals has a relative standard error of sqrt(2 / 20000) = 1 %.
    assert ends.var() == pytest.approx(sigma**2 * total_s, rel=0.04)
    assert abs(ends.mean()) < 4 * sigma * math.sqrt(total_s / seeds)


def test_bumps_are_poisson_half_sines():
    rate, accel, duration = 2.0, 1.5, 0.04
    ground = GroundPerturbations(11, bump_rate_hz=rate, bump_accel_m_s2=accel, bump_duration_s=duration)
    starts = ground.bump_times_s(2000.0)
    assert len(starts) == pytest.approx(rate * 2000.0, rel=4 / math.sqrt(rate * 2000.0))
    gaps = np.diff(starts)
    assert gaps.mean() == pytest.approx(1 / rate, rel=0.05) and gaps.std() == pytest.approx(1 / rate, rel=0.05)
    lone = [t for t, before, after in zip(starts[1:-1], gaps[:-1], gaps[1:]) if before > duration and after > duration]
    t = lone[0]
    peak = ground.bump_m_s2(t + duration / 2)
    assert abs(peak) == pytest.approx(accel)
    assert ground.bump_m_s2(t + duration / 4) == pytest.approx(peak * math.sin(math.pi / 4))
    assert ground.bump_m_s2(t - 1e-6) == 0.0 and ground.bump_m_s2(t + duration + 1e-6) == 0.0
    signs = np.sign([ground.bump_m_s2(s + duration / 2) for s in lone[:400]])
    assert 0.3 < (signs > 0).mean() < 0.7  # ridges and dips


def _veering_run(ground, duration_s=40.0, segment_s=0.25, amp_deg=25.0, freq_hz=1.5):
    """The model run in segments, the heading kicked between them; the head's and tail's paths at 20 Hz."""
    x = y = theta = u = 0.0
    rows = []
    for k in range(round(duration_s / segment_s)):
        t0 = k * segment_s
        phi = SinePhi(math.radians(amp_deg), freq_hz, 2 * math.pi * freq_hz * t0)
        traj = simulate(PARAMS, phi, segment_s, rate_hz=20.0, start=(x, y, theta), u0_m_s=u)
        rows.append(np.column_stack((t0 + traj.t_s, traj.x_m, traj.y_m, traj.x2_m, traj.y2_m))[:-1])
        x, y, theta, u = traj.x_m[-1], traj.y_m[-1], traj.theta_rad[-1], traj.u_m_s[-1]
        theta += ground.heading_kick_rad(t0, t0 + segment_s)
    return np.vstack(rows)


def _lateral_rms(path, window_s=(15.0, 35.0)):
    det = detrend(path[:, 0], path[:, 1], path[:, 2], path[:, 3], path[:, 4], window_s)
    return float(np.sqrt(np.mean(det.y_m**2)))


def test_perturbations_make_the_model_veer():
    flat = _lateral_rms(_veering_run(GroundPerturbations.off()))
    spread = {
        sigma: np.mean(
            [_lateral_rms(_veering_run(GroundPerturbations(seed, heading_rate_sigma_rad_s=sigma))) for seed in range(6)]
        )
        for sigma in (0.02, 0.06)
    }
    # Flat ground: the detrended path is the gait's sway alone. A heading walk bends the path, and the bend left
    # after detrending grows with sigma (as sigma for a path v sigma t^1.5).
    assert spread[0.02] > 1.5 * flat
    assert spread[0.06] > 2.0 * spread[0.02]
