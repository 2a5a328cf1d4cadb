"""One trial analysed as the paper did it, better: odometry, window, detrend, steady state, phi, and the
model run with the commanded sine and with the measured phi, compared.

Works on any trial's arrays (a native log, a CSV from another rig, a virtual trial); see
docs/analysis.md for the processing and its choices.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hil_sim.errors import InputError
from hil_sim.model.phi_input import SampledPhi, SinePhi
from hil_sim.model.simulate import Trajectory, simulate
from hil_sim.model.steady_state import SteadyState, steady_state_velocity
from hil_sim.params import Params
from host.analysis.imu import ImuBias, ImuSamples, imu_biases
from host.analysis.odometry import Odometry, odometry
from host.analysis.phi import PhiFit, estimate_frequency, fit_phi
from host.analysis.window import DEFAULT_WINDOW_S, Detrended, detrend, window_mask
from host.protocol import SPEC

DEFAULT_RAMP_S = SPEC.params["ramp_s"].default  # the drive's amplitude ramp-in, used for the commanded model run
AMPLITUDE_SHORT_DEG = 1.0  # a realized amplitude this far below (or above) the commanded one is reported


@dataclasses.dataclass(frozen=True)
class TrialData:
    """A trial's measurements: times (s, from the start of motion), encoder counts, joint angle (rad),
    and what was commanded when known.

    Optional IMU data (host/analysis/imu.py): each body's ImuSamples (their times may start before 0), and the
    wheel counts (m, 3: front left, front right, rear) at the encoder samples before the start of motion, given when
    the log marks that start (its first RUN edge). With IMU data the analysis adds each body's bias at rest.
    """

    t_s: np.ndarray
    wheel_fl_counts: np.ndarray
    wheel_fr_counts: np.ndarray
    joint_rad: np.ndarray
    wheel_rear_counts: np.ndarray | None = None
    amp_deg: float | None = None
    freq_hz: float | None = None
    beta_rad: float = 0.0
    head_imu: ImuSamples | None = None
    tail_imu: ImuSamples | None = None
    pre_motion_t_s: np.ndarray | None = None
    pre_motion_wheel_counts: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class ModelRun:
    """The model driven like the trial, and how far its result is from the trial's."""

    label: str
    trajectory: Trajectory
    detrended: Detrended
    steady: SteadyState
    velocity_error: float  # (trial v_ss - model v_ss) / model v_ss
    trajectory_rms_m: float  # RMS lateral distance between the detrended paths over the window

    def as_dict(self) -> dict:
        """JSON fields."""
        return {
            "v_ss_m_s": self.steady.v_ss_m_s,
            "steady": self.steady.steady,
            "velocity_error": self.velocity_error,
            "trajectory_rms_m": self.trajectory_rms_m,
        }


@dataclasses.dataclass(frozen=True)
class TrialAnalysis:
    """Everything analyze_trial found."""

    freq_hz: float
    freq_source: str
    window_s: tuple[float, float]
    odometry: Odometry
    detrended: Detrended
    steady: SteadyState
    phi: PhiFit
    amp_deg: float | None
    models: dict[str, ModelRun]
    imu: dict[str, ImuBias] | None = None  # per body, when the trial has IMU data

    def as_dict(self) -> dict:
        """The analysis JSON."""
        phi = self.phi.as_dict()
        out = {
            "v_ss_m_s": self.steady.v_ss_m_s,
            "steady": self.steady.steady,
            "steady_state": self.steady.as_dict(),
            "freq_hz": self.freq_hz,
            "freq_source": self.freq_source,
            "window_s": list(self.window_s),
            "distance_m": self.odometry.distance_m,
            "rear_wheel_mismatch_m": self.odometry.rear_mismatch_m,
            "phi": {"realized": phi, "commanded_amp_deg": self.amp_deg},
        }
        if self.amp_deg is not None:
            out["phi"]["amplitude_error_deg"] = phi["amplitude_deg"] - self.amp_deg
            out["phi"]["amplitude_short"] = bool(self.amp_deg - phi["amplitude_deg"] > AMPLITUDE_SHORT_DEG)
            out["phi"]["amplitude_over"] = bool(phi["amplitude_deg"] - self.amp_deg > AMPLITUDE_SHORT_DEG)
            out["phi"]["follows_command"] = not (out["phi"]["amplitude_short"] or out["phi"]["amplitude_over"])
        out["model"] = {name: run.as_dict() for name, run in self.models.items()}
        if "commanded" in self.models:
            out["model"]["v_ss_m_s"] = self.models["commanded"].steady.v_ss_m_s
        if self.imu is not None:
            out["imu"] = {name: bias.as_dict() for name, bias in self.imu.items()}
        return out


def _path_rms(a: Detrended, b: Detrended) -> float:
    """RMS of the lateral offset between two detrended paths, compared at equal progress along x."""
    xa, xb = a.x_m - a.x_m[0], b.x_m - b.x_m[0]
    order = np.argsort(xb)
    inside = (xa >= xb.min()) & (xa <= xb.max())
    if inside.sum() < 3:
        return math.nan
    yb = np.interp(xa[inside], xb[order], b.y_m[order])
    return float(np.sqrt(np.mean((a.y_m[inside] - yb) ** 2)))


def _model_run(
    label: str, params: Params, phi_input, duration_s: float, trial: Detrended, trial_v: float, window_s, period_s: float
) -> ModelRun:
    traj = simulate(params, phi_input, duration_s)
    det = detrend(traj.t_s, traj.x_m, traj.y_m, traj.x2_m, traj.y2_m, window_s)
    steady = steady_state_velocity(det.t_s, det.x_m, period_s, (det.t_s[0], det.t_s[-1]))
    error = (trial_v - steady.v_ss_m_s) / steady.v_ss_m_s if steady.v_ss_m_s else math.nan
    return ModelRun(label, traj, det, steady, float(error), _path_rms(trial, det))


def trial_imu_biases(data: TrialData, params: Params) -> dict[str, ImuBias] | None:
    """Each body's IMU bias at rest (host/analysis/imu.py), or None when the trial has no IMU data."""
    if data.head_imu is None and data.tail_imu is None:
        return None
    t = np.asarray(data.t_s, float)
    counts = [np.asarray(data.wheel_fl_counts), np.asarray(data.wheel_fr_counts)]
    if data.wheel_rear_counts is not None:
        counts.append(np.asarray(data.wheel_rear_counts))
    wheels = np.column_stack(counts)
    motion_start = None
    if data.pre_motion_t_s is not None and data.pre_motion_wheel_counts is not None:
        pre = np.asarray(data.pre_motion_wheel_counts).reshape(len(data.pre_motion_t_s), -1)[:, : wheels.shape[1]]
        t = np.concatenate([np.asarray(data.pre_motion_t_s, float), t])
        wheels = np.vstack([pre, wheels])
        motion_start = 0.0
    return imu_biases({"head": data.head_imu, "tail": data.tail_imu}, t, wheels, motion_start, params.g)


def analyze_trial(
    data: TrialData,
    params: Params,
    window_s: tuple[float, float] = DEFAULT_WINDOW_S,
    freq_hz: float | None = None,
    with_model: bool = True,
    ramp_s: float = DEFAULT_RAMP_S,
) -> TrialAnalysis:
    """Analyse one trial. The tail frequency is freq_hz, else the trial's commanded one, else estimated
    from the joint signal. Raises InputError when the data cannot carry the analysis (too short, the
    window outside the run, no oscillation)."""
    t = np.asarray(data.t_s, float)
    odo = odometry(params, t, data.wheel_fl_counts, data.wheel_fr_counts, data.joint_rad, data.wheel_rear_counts)
    mask = window_mask(t, window_s)
    if freq_hz is not None:
        freq, source = float(freq_hz), "--freq"
    elif data.freq_hz:
        freq, source = float(data.freq_hz), "log metadata"
    else:
        freq, source = estimate_frequency(t[mask], odo.phi_rad[mask]), "estimated from the joint"
    if not (math.isfinite(freq) and freq > 0):
        raise InputError(f"tail frequency must be > 0 Hz, not {freq}")
    period = 1.0 / freq
    det = detrend(t, odo.x_m, odo.y_m, odo.x2_m, odo.y2_m, window_s)
    steady = steady_state_velocity(det.t_s, det.x_m, period, (det.t_s[0], det.t_s[-1]))
    phi_fit = fit_phi(t[mask], odo.phi_rad[mask], freq, fit_frequency=freq_hz is None and not data.freq_hz)
    models: dict[str, ModelRun] = {}
    if with_model:
        duration = float(t[-1] - t[0])
        if data.amp_deg is not None:
            commanded = SinePhi(math.radians(data.amp_deg), freq, data.beta_rad, ramp_s)
            models["commanded"] = _model_run("commanded", params, commanded, duration, det, steady.v_ss_m_s, window_s, period)
        measured = SampledPhi(t - t[0], odo.phi_rad, freq)
        models["measured_phi"] = _model_run("measured_phi", params, measured, duration, det, steady.v_ss_m_s, window_s, period)
    return TrialAnalysis(
        freq,
        source,
        (float(window_s[0]), float(window_s[1])),
        odo,
        det,
        steady,
        phi_fit,
        data.amp_deg,
        models,
        trial_imu_biases(data, params),
    )
