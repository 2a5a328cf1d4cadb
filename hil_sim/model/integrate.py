"""Fixed-step classical Runge-Kutta (RK4) integration of both model forms, compiled with numba.

Inputs (phi and its derivatives, or the joint torque) are given as tables sampled every half
step (index 2k is t_k, 2k + 1 is t_k + h/2), which is exactly where RK4 evaluates them; so any
input, analytic or measured, runs through the same compiled loop.
"""

from __future__ import annotations

import numpy as np

from hil_sim.model.generated_rhs import imposed_rhs, torque_rhs
from hil_sim.model.jit import njit


@njit
def rk4_imposed(x0, y0, theta0, u0, phi, phid, phidd, h, n_steps, p, out):
    """Form (a). out, shape (n_steps + 1, 5), receives x, y, theta, u and the joint torque at every step."""
    x, y, th, u = x0, y0, theta0, u0
    for k in range(n_steps + 1):
        i = 2 * k
        dx1, dy1, dth1, du1, tau = imposed_rhs(th, u, phi[i], phid[i], phidd[i], p)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = x, y, th, u, tau
        if k == n_steps:
            break
        dx2, dy2, dth2, du2, _ = imposed_rhs(th + 0.5 * h * dth1, u + 0.5 * h * du1, phi[i + 1], phid[i + 1], phidd[i + 1], p)
        dx3, dy3, dth3, du3, _ = imposed_rhs(th + 0.5 * h * dth2, u + 0.5 * h * du2, phi[i + 1], phid[i + 1], phidd[i + 1], p)
        dx4, dy4, dth4, du4, _ = imposed_rhs(th + h * dth3, u + h * du3, phi[i + 2], phid[i + 2], phidd[i + 2], p)
        x += h / 6.0 * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4)
        y += h / 6.0 * (dy1 + 2.0 * dy2 + 2.0 * dy3 + dy4)
        th += h / 6.0 * (dth1 + 2.0 * dth2 + 2.0 * dth3 + dth4)
        u += h / 6.0 * (du1 + 2.0 * du2 + 2.0 * du3 + du4)


@njit
def rk4_torque(state0, tau, h, n_steps, p, out):
    """Form (b). state0 = (x, y, theta, u, phi, phid); out, shape (n_steps + 1, 6), receives the state."""
    x, y, th, u, ph, phd = state0[0], state0[1], state0[2], state0[3], state0[4], state0[5]
    for k in range(n_steps + 1):
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5] = x, y, th, u, ph, phd
        if k == n_steps:
            break
        i = 2 * k
        a1, b1, c1, d1, e1, f1 = torque_rhs(th, u, ph, phd, tau[i], p)
        a2, b2, c2, d2, e2, f2 = torque_rhs(
            th + 0.5 * h * c1, u + 0.5 * h * d1, ph + 0.5 * h * e1, phd + 0.5 * h * f1, tau[i + 1], p
        )
        a3, b3, c3, d3, e3, f3 = torque_rhs(
            th + 0.5 * h * c2, u + 0.5 * h * d2, ph + 0.5 * h * e2, phd + 0.5 * h * f2, tau[i + 1], p
        )
        a4, b4, c4, d4, e4, f4 = torque_rhs(th + h * c3, u + h * d3, ph + h * e3, phd + h * f3, tau[i + 2], p)
        x += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        y += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        th += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        u += h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
        ph += h / 6.0 * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
        phd += h / 6.0 * (f1 + 2.0 * f2 + 2.0 * f3 + f4)


def half_step_times(h: float, n_steps: int) -> np.ndarray:
    """The 2 n_steps + 1 times at which RK4 evaluates its input: 0, h/2, h, ..."""
    return np.arange(2 * n_steps + 1) * (0.5 * h)
