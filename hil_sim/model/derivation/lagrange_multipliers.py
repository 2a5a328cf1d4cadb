"""Method 1, Lagrange multipliers: Lagrange's equations in (x, y, theta, phi) plus multipliers for the no-slip constraints."""

from __future__ import annotations

import sympy as sp

from hil_sim.model.derivation.kinematics import (
    DerivedSystem,
    heading_rate,
    phi,
    phid,
    phidd,
    t,
    tau,
    theta,
    to_plain,
    u,
    unconstrained_lagrange,
)


def derive() -> DerivedSystem:
    """Equations d/dt dL/dqdot - dL/dq = Q + sum_j lambda_j a_j, with the constraints at acceleration level."""
    system = unconstrained_lagrange()
    coords, rates = system.coords, system.rates
    x, y, th, ph = coords
    # Pfaffian coefficients: constraint_j = sum_k a_jk qdot_k.
    a = [[sp.expand(c).coeff(rate) for rate in rates] for c in system.constraints]
    lambdas = sp.symbols("lambda1 lambda2", real=True)
    equations = [residual - sum(lam * a[j][k] for j, lam in enumerate(lambdas)) for k, residual in enumerate(system.residuals)]
    equations += [c.diff(t) for c in system.constraints]

    xdd, ydd, thdd = sp.symbols("xdd ydd thdd", real=True)
    plain_coords = {x: sp.Symbol("x", real=True), y: sp.Symbol("y", real=True), th: theta, ph: phi}
    plain_rates = {x: u * sp.cos(th), y: u * sp.sin(th), th: heading_rate(u, ph, phid), ph: phid}
    plain_accels = {x: xdd, y: ydd, th: thdd, ph: phidd}
    equations = [to_plain(eq, plain_coords, plain_rates, plain_accels) for eq in equations]
    return DerivedSystem(
        name="lagrange_multipliers",
        equations=equations,
        unknowns_imposed=[xdd, ydd, thdd, tau, *lambdas],
        unknowns_torque=[xdd, ydd, thdd, phidd, *lambdas],
        # On the constraint manifold -xdot sin(theta) + ydot cos(theta) = 0, so udot has no thetadot term.
        udot=xdd * sp.cos(theta) + ydd * sp.sin(theta),
    )
