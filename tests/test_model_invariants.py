"""Properties any correct landfish model must have, each checked on the integrated model."""

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from hil_sim.model import generated_rhs as rhs
from hil_sim.model.phi_input import SampledPhi, SinePhi
from hil_sim.model.simulate import simulate, simulate_scipy, simulate_torque
from hil_sim.model.steady_state import steady_state_velocity


def constant_phi(phi_rad, duration_s):
    t = np.linspace(0.0, duration_s, 50)
    return SampledPhi(t, np.full_like(t, phi_rad))


def energy(run, params):
    p = params.model_vector()
    return np.array(
        [rhs.kinetic_energy(a, b, c, d, p) for a, b, c, d in zip(run.theta_rad, run.u_m_s, run.phi_rad, run.phid_rad_s)]
    )


def test_constant_phi_lossless_keeps_speed_energy_and_circles(lossless):
    phi = 0.3
    run = simulate(lossless, constant_phi(phi, 20.0), 20.0, u0_m_s=0.5)
    assert np.ptp(run.u_m_s) < 1e-10
    e = energy(run, lossless)
    assert np.ptp(e) / e[0] < 1e-10
    radius = (lossless.l1 * math.cos(phi) + lossless.l2) / abs(math.sin(phi))
    thetad = np.gradient(run.theta_rad, run.t_s)
    signed = run.u_m_s / thetad  # signed turning radius: the centre is at r1 + rho n(theta)
    cx = run.x_m - signed * np.sin(run.theta_rad)
    cy = run.y_m + signed * np.cos(run.theta_rad)
    dist = np.hypot(run.x_m - cx.mean(), run.y_m - cy.mean())
    assert np.max(np.abs(dist - radius)) < 1e-6
    assert run.theta_rad[-1] != pytest.approx(0.0)  # it really went around


def test_phi_zero_lossless_goes_straight_at_constant_speed(lossless):
    run = simulate(lossless, constant_phi(0.0, 10.0), 10.0, u0_m_s=0.7)
    assert np.max(np.abs(run.y_m)) == 0.0 and np.max(np.abs(run.theta_rad)) == 0.0
    assert np.allclose(run.x_m, 0.7 * run.t_s, rtol=0, atol=1e-12)


def test_zero_amplitude_from_rest_stays_at_rest(params):
    run = simulate(params, SinePhi(0.0, 1.5), 10.0)
    for arr in (run.x_m, run.y_m, run.theta_rad, run.u_m_s):
        assert np.max(np.abs(arr)) == 0.0


def test_constant_phi_with_losses_decays_to_rest(params):
    run = simulate(params, constant_phi(0.3, 120.0), 120.0, u0_m_s=0.5)
    assert abs(run.u_m_s[-1]) < 1e-4 * 0.5
    assert np.all(np.diff(np.abs(run.u_m_s)) <= 1e-12)


def test_mirror_symmetry_beta_plus_pi(params):
    a = simulate(params, SinePhi(math.radians(25), 1.5, 0.3), 20.0)
    b = simulate(params, SinePhi(math.radians(25), 1.5, 0.3 + math.pi), 20.0)
    assert np.allclose(b.x_m, a.x_m, atol=1e-9)
    assert np.allclose(b.y_m, -a.y_m, atol=1e-9)
    assert np.allclose(b.theta_rad, -a.theta_rad, atol=1e-9)


def test_rotating_and_shifting_the_start_moves_the_path_rigidly(params):
    phi = SinePhi(math.radians(30), 2.0, 0.5)
    a = simulate(params, phi, 15.0)
    x0, y0, th0 = 1.5, -2.0, 0.8
    b = simulate(params, phi, 15.0, start=(x0, y0, th0))
    c, s = math.cos(th0), math.sin(th0)
    assert np.allclose(b.x_m, x0 + c * a.x_m - s * a.y_m, atol=1e-9)
    assert np.allclose(b.y_m, y0 + s * a.x_m + c * a.y_m, atol=1e-9)
    assert np.allclose(b.theta_rad, th0 + a.theta_rad, atol=1e-12)


def test_lossless_frequency_scaling_doubles_velocity(lossless):
    slow = simulate(lossless, SinePhi(math.radians(20), 1.0), 40.0, rate_hz=400)
    fast = simulate(lossless, SinePhi(math.radians(20), 2.0), 20.0, rate_hz=400)
    v_slow = steady_state_velocity(slow.t_s, slow.x_m, 1.0, (15, 35), xdot_m_s=slow.xdot_m_s).v_ss_m_s
    v_fast = steady_state_velocity(fast.t_s, fast.x_m, 0.5, (7.5, 17.5), xdot_m_s=fast.xdot_m_s).v_ss_m_s
    assert v_fast == pytest.approx(2 * v_slow, rel=1e-6)
    assert np.allclose(fast.x_m, slow.x_m[::2][: fast.x_m.size], atol=1e-6)


def test_tail_velocity_has_no_sideways_component(params):
    run = simulate(params, SinePhi(math.radians(35), 2.0), 10.0, rate_hz=2000)
    vx, vy = np.gradient(run.x2_m, run.t_s), np.gradient(run.y2_m, run.t_s)
    heading = run.theta_rad + run.phi_rad
    sideways = -vx * np.sin(heading) + vy * np.cos(heading)
    forward = vx * np.cos(heading) + vy * np.sin(heading)
    inner = slice(10, -10)
    assert np.max(np.abs(sideways[inner])) < 1e-4 * np.max(np.abs(forward[inner]))
    # and the head's own side slip is zero likewise
    hx, hy = np.gradient(run.x_m, run.t_s), np.gradient(run.y_m, run.t_s)
    assert np.max(np.abs((-hx * np.sin(run.theta_rad) + hy * np.cos(run.theta_rad))[inner])) < 1e-5


def test_rk4_and_scipy_dop853_agree(params):
    phi = SinePhi(math.radians(25), 1.5)
    a = simulate(params, phi, 45.0)
    b = simulate_scipy(params, phi, 45.0)
    assert np.max(np.hypot(a.x_m - b.x_m, a.y_m - b.y_m)) < 1e-5
    va = steady_state_velocity(a.t_s, a.x_m, phi.period_s, xdot_m_s=a.xdot_m_s).v_ss_m_s
    vb = steady_state_velocity(b.t_s, b.x_m, phi.period_s, xdot_m_s=b.xdot_m_s).v_ss_m_s
    assert va == pytest.approx(vb, rel=1e-6)
    assert np.allclose(a.tau_n_m, b.tau_n_m, atol=1e-6)


def test_torque_form_driven_by_the_reported_torque_reproduces_imposed_form(params):
    phi = SinePhi(math.radians(25), 1.5, 0.0, ramp_s=1.0)
    a = simulate(params, phi, 10.0, rate_hz=2000)
    tau = CubicSpline(a.t_s, a.tau_n_m)
    b = simulate_torque(params, tau, 10.0, rate_hz=2000, period_s=phi.period_s)
    assert np.max(np.abs(b.phi_rad - a.phi_rad)) < 1e-4
    assert np.max(np.hypot(b.x_m - a.x_m, b.y_m - a.y_m)) < 1e-4
    assert np.max(np.abs(b.x_m)) > 0.5  # the run did go somewhere


def test_lossless_thrust_does_not_depend_on_speed(lossless):
    # Without speed-dependent losses the speed gains the same amount every period: no steady state.
    phi = SinePhi(math.radians(25), 1.5)
    run = simulate(lossless, phi, 30.0, rate_hz=300)
    per_period = run.u_m_s[::200]  # 300 Hz / 1.5 Hz = 200 samples per period
    gains = np.diff(per_period)[2:]
    assert gains.min() > 0 and np.ptp(gains) < 1e-6 * gains.mean()
    ss = steady_state_velocity(run.t_s, run.x_m, phi.period_s, (10, 30), xdot_m_s=run.xdot_m_s)
    assert not ss.steady


def test_coulomb_losses_alone_creep_or_run_away(params):
    coulomb = params.replace(Cd1=0.0, c1=0.0, c2=0.0, mu_k=0.01, eps_v=0.01)
    phi = SinePhi(math.radians(30), 2.0)
    runaway = simulate(coulomb, phi, 45.0)
    ss = steady_state_velocity(runaway.t_s, runaway.x_m, phi.period_s, xdot_m_s=runaway.xdot_m_s)
    assert not ss.steady and ss.v_second_half_m_s > 1.05 * ss.v_first_half_m_s
    stuck = simulate(params.replace(Cd1=0.0, c1=0.0, c2=0.0, mu_k=0.5, eps_v=0.01), SinePhi(math.radians(15), 1.0), 45.0)
    assert np.max(np.abs(stuck.u_m_s)) < 0.1 * np.max(np.abs(simulate(params, SinePhi(math.radians(15), 1.0), 45.0).u_m_s))


def test_default_rig_gives_about_the_papers_speed(params):
    # Fig. 5 of the seed paper: about 8 m in the 15-35 s window at 25 deg, 1.5 Hz.
    phi = SinePhi(math.radians(25), 1.5)
    run = simulate(params, phi, 45.0)
    ss = steady_state_velocity(run.t_s, run.x_m, phi.period_s, xdot_m_s=run.xdot_m_s)
    assert ss.steady and 0.35 < ss.v_ss_m_s < 0.45
