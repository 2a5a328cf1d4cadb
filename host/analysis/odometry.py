"""Where the bodies went, from the wheel encoders and the joint angle alone (as the paper did: its IMUs
were biased at rest), and how well the tail's own wheel agrees.

The head is a differential drive: between two samples its front wheels roll dl and dr, so its
centre of mass moves ds = (dl + dr) / 2 along the mean heading and turns dtheta = (dr - dl) / w
(w the track width). The tail's centre of mass follows from the head's pose and the joint angle,
r2 = r1 - l1 e(theta) - l2 e(theta + phi); its wheel should then roll the tail's speed along the
tail's heading, which `rear_mismatch_m` checks.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hil_sim.errors import InputError
from hil_sim.model.simulate import tail_position
from hil_sim.params import Params


@dataclasses.dataclass(frozen=True)
class Odometry:
    """Poses at the sample times; SI units. x2, y2: the tail's centre of mass."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    phi_rad: np.ndarray
    x2_m: np.ndarray
    y2_m: np.ndarray
    rear_mismatch_m: float | None  # RMS of (rear wheel's path - the tail's path along its heading); None without it

    @property
    def distance_m(self) -> float:
        """Length of the head's path."""
        return float(np.sum(np.hypot(np.diff(self.x_m), np.diff(self.y_m))))


def counts_to_metres(counts, counts_per_rev: float, diameter_m: float) -> np.ndarray:
    """Rolled distance of a wheel from its encoder counts."""
    return np.asarray(counts, float) * (math.pi * diameter_m / counts_per_rev)


def head_pose(
    left_m, right_m, track_width_m: float, x0_m: float = 0.0, y0_m: float = 0.0, theta0_rad: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, theta of the head's centre of mass from the front wheels' rolled distances (midpoint rule)."""
    left, right = np.asarray(left_m, float), np.asarray(right_m, float)
    d_left, d_right = np.diff(left, prepend=left[:1]), np.diff(right, prepend=right[:1])
    ds = 0.5 * (d_left + d_right)
    dtheta = (d_right - d_left) / track_width_m
    theta = theta0_rad + np.cumsum(dtheta)
    mid = theta - 0.5 * dtheta
    return x0_m + np.cumsum(ds * np.cos(mid)), y0_m + np.cumsum(ds * np.sin(mid)), theta


def odometry(params: Params, t_s, wheel_fl_counts, wheel_fr_counts, joint_rad, wheel_rear_counts=None) -> Odometry:
    """Both bodies' paths from the three wheel encoders (counts) and the joint (rad), starting at the origin.

    Raises InputError for arrays of different lengths, non-increasing times or fewer than 2 samples.
    """
    t = np.asarray(t_s, float)
    arrays = [np.asarray(a) for a in (wheel_fl_counts, wheel_fr_counts, joint_rad)]
    if t.ndim != 1 or t.size < 2 or any(a.shape != t.shape for a in arrays):
        raise InputError("odometry needs time, both front wheels and the joint as equal-length series of 2 or more samples")
    if np.any(np.diff(t) <= 0):
        raise InputError("odometry: sample times must be strictly increasing")
    cpr, diameter = params.wheel_counts_per_rev, params.wheel_diameter
    left = counts_to_metres(arrays[0], cpr, diameter)
    right = counts_to_metres(arrays[1], cpr, diameter)
    phi = np.asarray(arrays[2], float)
    x, y, theta = head_pose(left, right, params.track_width)
    x2, y2 = tail_position(params, x, y, theta, phi)
    mismatch = None
    if wheel_rear_counts is not None:
        rear = counts_to_metres(np.asarray(wheel_rear_counts), cpr, diameter)
        if rear.shape != t.shape:
            raise InputError("odometry: the rear wheel series must match the others in length")
        heading2 = theta + phi
        step = np.diff(x2) * np.cos(heading2[1:]) + np.diff(y2) * np.sin(heading2[1:])
        expected = np.concatenate(([0.0], np.cumsum(step)))
        mismatch = float(np.sqrt(np.mean((rear - rear[0] - expected) ** 2)))
    return Odometry(t, x, y, theta, phi, x2, y2, mismatch)
