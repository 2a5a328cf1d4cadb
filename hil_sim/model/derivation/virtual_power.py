"""Method 3, the principle of virtual power (Kane's method by hand), with generalized speeds u and phidot.

sum_i m_i a_i . dv_i/ds_k + I_i alpha_i domega_i/ds_k = Q_k for s_k in (u, phidot), where the
partial velocities dv_i/ds_k come from the constrained velocities. This is the source of the
generated numeric right-hand sides (see codegen.py).
"""

from __future__ import annotations

import sympy as sp

from hil_sim.model.derivation.kinematics import (
    I1,
    I2,
    DerivedSystem,
    e,
    head_loss,
    heading_rate,
    k1,
    l1,
    l2,
    m1,
    m2,
    n,
    phi,
    phid,
    phidd,
    t,
    tail_loss,
    tau,
    theta,
    u,
    udot,
)


def constrained_velocities(th, ph, speed, rate):
    """Velocities (v1, v2, omega1, omega2) of both bodies from u, phidot with the constraints built in."""
    thd = heading_rate(speed, ph, rate)
    v1 = speed * e(th)
    v2 = speed * e(th) - l1 * thd * n(th) - l2 * (thd + rate) * n(th + ph)
    return v1, v2, thd, thd + rate


def derive() -> DerivedSystem:
    """Kane's equations Fr + Fr* = 0 for the speeds (u, phidot)."""
    th, ph, s, w = (sp.Function(name, real=True)(t) for name in ("theta", "phi", "u", "w"))
    v1, v2, om1, om2 = constrained_velocities(th, ph, s, w)
    rates = {th.diff(t): om1, ph.diff(t): w}
    a1, a2 = v1.diff(t).subs(rates), v2.diff(t).subs(rates)
    al1, al2 = om1.diff(t).subs(rates), om2.diff(t).subs(rates)
    # Applied loads: losses along each heading, spring and joint torque on the head, joint torque on the tail.
    f1 = -head_loss(v1.dot(e(th))) * e(th)
    f2 = -tail_loss(v2.dot(e(th + ph))) * e(th + ph)
    # The spring reads the plain symbol theta: every other term is invariant under rotating the
    # whole robot, so theta(t) is set to 0 in them below, which keeps the generated code short.
    m_head = -tau - k1 * theta
    m_tail = tau
    equations = []
    for speed in (s, w):
        inertial = (
            m1 * a1.dot(v1.diff(speed)) + m2 * a2.dot(v2.diff(speed)) + I1 * al1 * om1.diff(speed) + I2 * al2 * om2.diff(speed)
        )
        active = f1.dot(v1.diff(speed)) + f2.dot(v2.diff(speed)) + m_head * om1.diff(speed) + m_tail * om2.diff(speed)
        equations.append(inertial - active)
    plain = {s.diff(t): udot, w.diff(t): phidd}
    equations = [eq.subs(plain).subs({s: u, w: phid, th: 0, ph: phi}) for eq in equations]
    return DerivedSystem(
        name="virtual_power",
        equations=equations,
        unknowns_imposed=[udot, tau],
        unknowns_torque=[udot, phidd],
        udot=udot,
    )


def tail_wheel_speed(theta_: sp.Symbol, u_: sp.Expr, phi_: sp.Expr, phid_: sp.Expr) -> sp.Expr:
    """The tail's speed along its heading, v2 . e(theta + phi)."""
    _, v2, _, _ = constrained_velocities(theta_, phi_, u_, phid_)
    return sp.simplify(v2.dot(e(theta_ + phi_)).subs(theta_, 0))


def kinetic_energy(theta_: sp.Symbol, u_: sp.Expr, phi_: sp.Expr, phid_: sp.Expr) -> sp.Expr:
    """Total kinetic energy of both bodies on the constraint manifold."""
    v1, v2, om1, om2 = constrained_velocities(theta_, phi_, u_, phid_)
    energy = (m1 * v1.dot(v1) + m2 * v2.dot(v2) + I1 * om1**2 + I2 * om2**2) / 2
    return sp.simplify(energy.subs(theta_, 0))
