"""Method 4, an independent cross-check: sympy.physics.mechanics' KanesMethod with nonholonomic constraints."""

from __future__ import annotations

import sympy as sp
from sympy.physics import mechanics as me

from hil_sim.model.derivation.kinematics import (
    I1,
    I2,
    DerivedSystem,
    head_loss,
    heading_rate,
    k1,
    l1,
    l2,
    m1,
    m2,
    phi,
    phid,
    phidd,
    tail_loss,
    tau,
    theta,
    u,
    udot,
)


def derive() -> DerivedSystem:
    """Bodies, frames and loads handed to KanesMethod; speeds u1 (forward), u2 (lateral), u3 (yaw), u4 (joint)."""
    x, y, th, ph = me.dynamicsymbols("x y theta phi")
    u1, u2, u3, u4 = me.dynamicsymbols("u1:5")
    ground = me.ReferenceFrame("N")
    head = ground.orientnew("H", "Axis", [th, ground.z])
    tail = head.orientnew("T", "Axis", [ph, head.z])
    head.set_ang_vel(ground, u3 * ground.z)
    tail.set_ang_vel(head, u4 * head.z)
    origin = me.Point("O")
    origin.set_vel(ground, 0)
    head_com = origin.locatenew("P1", x * ground.x + y * ground.y)
    head_com.set_vel(ground, u1 * head.x + u2 * head.y)
    joint = head_com.locatenew("J", -l1 * head.x)
    joint.v2pt_theory(head_com, ground, head)
    tail_com = joint.locatenew("P2", -l2 * tail.x)
    tail_com.v2pt_theory(joint, ground, tail)

    kinematic = [
        x.diff() - (u1 * sp.cos(th) - u2 * sp.sin(th)),
        y.diff() - (u1 * sp.sin(th) + u2 * sp.cos(th)),
        th.diff() - u3,
        ph.diff() - u4,
    ]
    no_slip = [head_com.vel(ground).dot(head.y), tail_com.vel(ground).dot(tail.y)]
    kane = me.KanesMethod(
        ground,
        q_ind=[x, y, th, ph],
        u_ind=[u1, u4],
        kd_eqs=kinematic,
        u_dependent=[u2, u3],
        velocity_constraints=no_slip,
    )
    bodies = [
        me.RigidBody("head", head_com, head, m1, (me.inertia(head, 0, 0, I1), head_com)),
        me.RigidBody("tail", tail_com, tail, m2, (me.inertia(tail, 0, 0, I2), tail_com)),
    ]
    loads = [
        (head_com, -head_loss(head_com.vel(ground).dot(head.x)) * head.x),
        (tail_com, -tail_loss(tail_com.vel(ground).dot(tail.x)) * tail.x),
        (head, (-tau - k1 * th) * ground.z),
        (tail, tau * ground.z),
    ]
    kane.kanes_equations(bodies, loads)
    # mass_matrix [u1', u4', u2', u3'] = forcing: Kane's equations plus the constraints' time derivatives.
    u2dot, u3dot = sp.symbols("u2dot u3dot", real=True)
    residual = kane.mass_matrix * sp.Matrix([udot, phidd, u2dot, u3dot]) - kane.forcing
    on_manifold = {u2: 0, u3: heading_rate(u1, ph, u4)}
    plain = {u1: u, u4: phid, th: theta, ph: phi}
    equations = [residual[i].subs(on_manifold).subs(plain) for i in range(residual.rows)]
    return DerivedSystem(
        name="sympy_kane",
        equations=equations,
        unknowns_imposed=[udot, tau, u2dot, u3dot],
        unknowns_torque=[udot, phidd, u2dot, u3dot],
        udot=udot,
    )
