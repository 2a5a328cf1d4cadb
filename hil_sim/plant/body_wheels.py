"""The landfish's wheels as the bodies move: how far each wheel rolls, and the encoder counts that makes.

The head's two front wheels sit at +-track_width/2 across its centre of mass (left at +, as y is to
the left of the heading); the tail's one wheel sits under its centre of mass. Each rolls along its
body's heading without slip, so a wheel's path length grows by the dot product of its contact
point's velocity with its body's heading:

    front left / right:  v = u -+ (track_width / 2) thetadot   (u: the head's forward speed)
    rear:                v = xdot2 cos(theta + phi) + ydot2 sin(theta + phi)

Counts are what a 4x-decoded incremental encoder reports: the rolled distance in counts, truncated
toward zero as a counter that started at 0 would hold it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import cumulative_trapezoid

from hil_sim.params import Params


@dataclasses.dataclass(frozen=True)
class WheelDistances:
    """Distances rolled since t_s[0] (m, signed: negative when rolling backwards), one row per time."""

    t_s: np.ndarray
    front_left_m: np.ndarray
    front_right_m: np.ndarray
    rear_m: np.ndarray


def counts_per_metre(params: Params) -> float:
    """Encoder counts per metre of rolling: counts per revolution over the wheel's circumference."""
    return params.wheel_counts_per_rev / (math.pi * params.wheel_diameter)


def wheel_distances(params: Params, t_s, u_m_s, theta_rad, phi_rad, x2_m, y2_m) -> WheelDistances:
    """The three wheels' rolled distances for a trajectory sampled at t_s (the model's Trajectory fields).

    Rates are differentiated from the samples (second-order central differences), then integrated
    with the trapezoid rule: sample finely (the model's 200 Hz or more) for sub-millimetre accuracy.
    """
    t = np.asarray(t_s, float)
    theta = np.asarray(theta_rad, float)
    thetadot = np.gradient(theta, t)
    half = 0.5 * params.track_width
    u = np.asarray(u_m_s, float)
    heading2 = theta + np.asarray(phi_rad, float)
    x2dot, y2dot = np.gradient(np.asarray(x2_m, float), t), np.gradient(np.asarray(y2_m, float), t)
    v_rear = x2dot * np.cos(heading2) + y2dot * np.sin(heading2)
    return WheelDistances(
        t,
        cumulative_trapezoid(u - half * thetadot, t, initial=0.0),
        cumulative_trapezoid(u + half * thetadot, t, initial=0.0),
        cumulative_trapezoid(v_rear, t, initial=0.0),
    )


def encoder_counts(params: Params, distance_m) -> np.ndarray:
    """The counts a 4x encoder that started at 0 reports after rolling distance_m (int64)."""
    return np.trunc(np.asarray(distance_m, float) * counts_per_metre(params)).astype(np.int64)


def peak_edge_rate(params: Params, t_s, u_m_s, theta_rad, phi_rad, x2_m, y2_m) -> float:
    """The fastest any of the three wheels turns over a trajectory, in 4x encoder edges per second."""
    rolled = wheel_distances(params, t_s, u_m_s, theta_rad, phi_rad, x2_m, y2_m)
    t = rolled.t_s
    speeds = [np.abs(np.gradient(d, t)) for d in (rolled.front_left_m, rolled.front_right_m, rolled.rear_m)]
    return float(max(s.max(initial=0.0) for s in speeds)) * counts_per_metre(params)
