"""A study's trials as the loss fit takes them (hil_sim/model/fit.py): each ok trial's log read back, its
joint angle smoothed for the model, its head speed measured; the trials left out, each with its reason.

The rules for leaving a trial out, in the order they are checked (LEAVE_OUT_RULES names them):
- its status is not ok (failed, never ran): the trial has no data to trust;
- it carries warnings (records lost, wheels faster than the logger counts): its odometry is doubtful;
- it was not steady over its window: the model's steady state is not what it measured;
- its log is missing or unreadable, or has no RUN edge (the start of motion, the model's t = 0);
- the smoothed phi misses the joint's samples by more than PHI_RESIDUAL_LIMIT_DEG RMS: the joint moved
  in ways the model's phi cannot follow (stop contacts, a slipping magnet).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError, LandfishError, ParameterError
from hil_sim.model.fit import LOSS_NAMES, FitResult, FitTrial, fit_losses, head_speed
from hil_sim.model.phi_input import SinePhi, SmoothedPhi
from hil_sim.params import Params, load_params
from host.analysis.inputs import trial_from_log
from host.analysis.odometry import counts_to_metres
from host.analysis.trial import DEFAULT_RAMP_S
from host.analysis.window import DEFAULT_WINDOW_S
from host.study import load_study

PHI_SOURCES = ("measured", "commanded")
PHI_RESIDUAL_LIMIT_DEG = 0.25  # 12-bit quantization alone is 0.025 deg RMS
U0_SPAN_S = 0.1  # the head's speed at the RUN edge: a line through the wheels' last 0.1 s before it
LEAVE_OUT_RULES = ("status", "warnings", "not steady", "log", "phi")


@dataclasses.dataclass(frozen=True)
class LeftOut:
    """A trial the fit did not use: its id, the rule (LEAVE_OUT_RULES) and the reason in words."""

    trial_id: str
    rule: str
    reason: str


@dataclasses.dataclass(frozen=True)
class StudyFit:
    """A study's fit: the result, the trials left out, the phi source, and on a virtual rig the plant's values."""

    study: Path
    phi_source: str
    result: FitResult
    left_out: list[LeftOut]
    plant: dict[str, float] | None  # the virtual plant's loss coefficients (study.json's params), else None

    def as_dict(self) -> dict:
        """JSON fields: the fit's, plus phi, trials_used, left_out and plant (with each fitted value's error)."""
        out = {
            **self.result.as_dict(),
            "study": str(self.study),
            "phi": self.phi_source,
            "trials_used": len(self.result.trials),
            "left_out": [dataclasses.asdict(x) for x in self.left_out],
            "plant": self.plant,
        }
        if self.plant is not None:
            out["plant_relative_error"] = {
                n: v / self.plant[n] - 1 if self.plant[n] else None for n, v in self.result.values.items()
            }
        return out


def study_fit_trials(
    study_dir: str | Path, params: Params, phi_source: str = "measured", window_s: tuple[float, float] | None = None
) -> tuple[list[FitTrial], list[LeftOut]]:
    """The trials of a study folder the fit can use, and those it leaves out with why (the module docstring).

    window_s: the steady window (default: each trial's own, from its trial.json). Raises InputError for a
    folder that holds no study or an unknown phi source.
    """
    if phi_source not in PHI_SOURCES:
        raise InputError(f"--phi must be one of {', '.join(PHI_SOURCES)}, not {phi_source!r}")
    study = load_study(study_dir)
    used, left = [], []
    for outcome in study.trials:
        record, tid = outcome.record or {}, outcome.spec.trial_id
        if outcome.status != "ok":
            why = f": {outcome.reason}" if outcome.reason else ""
            left.append(LeftOut(tid, "status", f"{outcome.status}{why}"))
            continue
        if record.get("warnings"):
            left.append(LeftOut(tid, "warnings", "; ".join(str(w) for w in record["warnings"])))
            continue
        if not record.get("steady", False):
            left.append(LeftOut(tid, "not steady", str((record.get("steady_state") or {}).get("reason") or "not steady")))
            continue
        window = window_s or tuple(record.get("window_s") or DEFAULT_WINDOW_S)
        try:
            trial = _fit_trial(outcome.folder, record, params, phi_source, (float(window[0]), float(window[1])))
        except _LeaveOut as exc:
            left.append(LeftOut(tid, exc.rule, str(exc)))
            continue
        used.append(trial)
    return used, left


class _LeaveOut(LandfishError):
    """A trial the fit cannot use, with the rule that says so."""

    def __init__(self, rule: str, reason: str):
        super().__init__(reason)
        self.rule = rule


def _fit_trial(folder: Path, record: dict, params: Params, phi_source: str, window_s: tuple[float, float]) -> FitTrial:
    """One ok trial's FitTrial from its log; _LeaveOut when the log cannot carry it."""
    log_name = record.get("log")
    if not log_name or not (folder / log_name).is_file():
        raise _LeaveOut("log", f"no log in {folder}")
    try:
        data = trial_from_log(folder / log_name)
    except LandfishError as exc:
        raise _LeaveOut("log", f"{log_name}: {exc}") from None
    if data.pre_motion_t_s is None or len(data.pre_motion_t_s) < 2:
        raise _LeaveOut("log", f"{log_name} has no RUN edge with samples before it: the start of motion is unknown")
    freq = float(record.get("freq_hz") or data.freq_hz)
    amp = float(record.get("amp_deg") or data.amp_deg)
    t = np.asarray(data.t_s, float)
    head_m = 0.5 * (
        counts_to_metres(data.wheel_fl_counts, params.wheel_counts_per_rev, params.wheel_diameter)
        + counts_to_metres(data.wheel_fr_counts, params.wheel_counts_per_rev, params.wheel_diameter)
    )
    pre_t = np.asarray(data.pre_motion_t_s, float)
    pre_counts = np.asarray(data.pre_motion_wheel_counts)
    pre_m = 0.5 * (
        counts_to_metres(pre_counts[:, 0], params.wheel_counts_per_rev, params.wheel_diameter)
        + counts_to_metres(pre_counts[:, 1], params.wheel_counts_per_rev, params.wheel_diameter)
    )
    near = pre_t >= -U0_SPAN_S
    if near.sum() < 2:
        near = np.arange(pre_t.size) >= pre_t.size - 2
    u0 = float(np.polyfit(pre_t[near], pre_m[near], 1)[0])
    try:
        measured = head_speed(t, head_m, freq, window_s)
    except InputError as exc:
        raise _LeaveOut("log", f"{log_name}: {exc}") from None
    if phi_source == "commanded":
        phi = SinePhi(math.radians(amp), freq, float(record.get("beta_rad") or 0.0), DEFAULT_RAMP_S)
    else:
        # The model starts at the RUN edge (t = 0); the joint holds still until its first sample after it.
        t_phi = np.concatenate([[0.0], t]) if t[0] > 0 else t
        phi_samples = np.concatenate([[data.joint_rad[0]], data.joint_rad]) if t[0] > 0 else np.asarray(data.joint_rad)
        try:
            phi = SmoothedPhi(t_phi, np.asarray(phi_samples, float), freq)
        except InputError as exc:
            raise _LeaveOut("phi", f"{log_name}: {exc}") from None
        residual_deg = math.degrees(phi.rms_residual_rad)
        if residual_deg > PHI_RESIDUAL_LIMIT_DEG:
            raise _LeaveOut(
                "phi",
                f"the smoothed phi misses the joint's samples by {residual_deg:.2f} deg RMS "
                f"(limit {PHI_RESIDUAL_LIMIT_DEG:g}): the joint moved faster than the model's phi "
                "can follow (a stop contact?)",
            )
        if phi.end_s < window_s[0] + measured.n_periods / freq:
            raise _LeaveOut("log", f"{log_name}: the joint's samples end at {phi.end_s:g} s, inside the window")
    return FitTrial(str(record.get("trial_id") or folder.name), freq, amp, phi, u0, window_s, measured)


def study_params(study_dir: str | Path) -> Params:
    """The parameters a study's model ran with (study.json's params over the reference rig's)."""
    values = load_study(study_dir).record.get("params") or {}
    try:
        return load_params().replace(**{k: v for k, v in values.items() if isinstance(v, (int, float))})
    except (TypeError, ParameterError) as exc:
        raise InputError(f"{study_dir}: study.json's params are not the rig's ({exc})") from None


def plant_losses(study_dir: str | Path) -> dict[str, float] | None:
    """The virtual plant's loss coefficients, from study.json (its rig and the parameters the plant ran with);
    None for a real robot's study."""
    record = load_study(study_dir).record
    if (record.get("rig") or {}).get("rig") != "virtual":
        return None
    values = record.get("params") or {}
    defaults = load_params()
    return {n: float(values.get(n, getattr(defaults, n))) for n in LOSS_NAMES}


def fit_study(
    study_dir: str | Path,
    params: Params,
    names: Sequence[str],
    phi_source: str = "measured",
    window_s: tuple[float, float] | None = None,
) -> StudyFit:
    """Fit the named loss coefficients to a study folder's usable trials (study_fit_trials) and say which were left
    out; InputError when too few trials remain."""
    trials, left = study_fit_trials(study_dir, params, phi_source, window_s)
    if not trials:
        why = "; ".join(f"{x.trial_id}: {x.rule}" for x in left) or "it has no trials"
        raise InputError(f"{study_dir}: no trial the fit can use ({why})")
    return StudyFit(Path(study_dir), phi_source, fit_losses(params, trials, names), left, plant_losses(study_dir))
