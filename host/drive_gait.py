"""One gait on the drive, measured: the motor limit before it, the realized amplitude and phase lag after it.

run_gait is what `landfish drive run` does, callable from tests and benchmarks. On a virtual rig it also reads
the plant's truth: the tail's true amplitude and phase lag, and its nearest approach to either hard stop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hil_sim.rig.drive_rig import DriveRig
from host.analysis.phi import fit_phi
from host.board_session import connect_drive
from host.digest import run_digest
from host.drive_client import DriveClient, RunRecord, gait_summary
from host.protocol import Telemetry

SETTLE_S = 3.0  # after the ramp-in, before the steady window (the amplitude loop takes a few periods)
RUN_SETTLE_S = 1.0  # `landfish drive run`: its tracking figures start this long after the ramp-in


def run_gait(
    client: DriveClient,
    duration_s: float,
    freq_hz: float | None = None,
    amp_deg: float | None = None,
    beta_rad: float | None = None,
    telemetry_hz: int = 100,
    rig=None,
    settle_s: float = SETTLE_S,
) -> dict:
    """Set the gait (None keeps the drive's value), run it for duration_s of the drive's clock, and measure it.

    The drive must be READY (calibrated). Returns motor_limit (DriveClient.motor_limit, read before the run), the
    record, gait (host.drive_client.gait_summary over the steady window: from ramp_s + settle_s after the start to
    the end) and, with a virtual rig (hil_sim.rig.drive_rig.DriveRig), truth (true_gait).
    """
    for name, value in (("freq_hz", freq_hz), ("amp_deg", amp_deg), ("beta_rad", beta_rad)):
        if value is not None:
            client.set(name, value)
    record = client.run(duration_s, telemetry_hz=telemetry_hz)
    limit = record.motor_limit
    ramp_s = float(client.get("ramp_s")["ramp_s"])
    window_ms = (record.start_ms + int(1000 * (ramp_s + settle_s)), record.end_ms)
    result = {
        "motor_limit": limit,
        "record": record,
        "window_ms": window_ms,
        "gait": gait_summary(record.telemetry, limit["freq_hz"], *window_ms),
    }
    if rig is not None:
        result["truth"] = true_gait(rig, record, limit["freq_hz"], window_ms)
    return result


def measure_run(
    client: DriveClient, record: RunRecord, freq_hz: float, rig: DriveRig | None = None, settle_s: float = RUN_SETTLE_S
) -> dict:
    """What `landfish drive run` reports of a finished run: the samples, the tracking error (phi - phi_ref, deg) over
    the steady part (from ramp_s + settle_s after the start to the end), gait_summary there, the drive's status
    after the run and, with a virtual rig, the true tracking error. digest: the telemetry and (virtual) the plant's
    truth at the end (host.digest.run_digest); equal digests, equal runs."""
    samples = record.telemetry
    ramp_s = float(client.get("ramp_s")["ramp_s"])
    start_ms, end_ms = record.start_ms + int(1000 * (ramp_s + settle_s)), record.end_ms
    steady = [s for s in samples if start_ms <= s.t_ms <= end_ms]
    errors = [s.phi_deg - s.phi_ref_deg for s in steady]
    gait = gait_summary(samples, freq_hz, start_ms, end_ms)
    result = {
        "samples": len(samples),
        "steady_samples": len(steady),
        "tracking_rms_deg": _rms(errors),
        "tracking_max_deg": max((abs(e) for e in errors), default=math.nan),
        "motor_limit": record.motor_limit,
        "realized_amp_deg": gait["realized_amp_deg"],
        "phase_lag_deg": gait["phase_lag_deg"],
        "gait": gait,
        "status": client.status(),
    }
    arrays = {f"telemetry_{f.name}": np.array([getattr(s, f.name) for s in samples]) for f in dataclasses.fields(Telemetry)}
    if rig is not None:
        result["truth_tracking_rms_deg"] = _rms(rig.true_tracking_errors_deg([(s.t_ms, s.phi_ref_deg) for s in steady]))
        arrays.update({f"truth_{k}": np.asarray(v) for k, v in rig.truth().items() if isinstance(v, (int, float))})
    result["digest"] = run_digest(arrays=arrays)
    return result


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else math.nan


def true_gait(rig, record, freq_hz: float, window_ms: tuple[int, int]) -> dict:
    """The plant's view of a run: the true tail angle's fundamental and lag over the window, its nearest approach to a stop.

    stop_clearance_deg is the smallest distance of the true tail angle from either hard stop from the run's start
    to the end of the rig's history (the ramp-out included); realized_amp_deg and phase_lag_deg are those of the
    true phi (from the stops' middle) against the drive's reference, both fitted over the window (emulated time).
    tracking_rms_deg is the RMS of true phi - phi_ref (the lag included); shape_tracking_rms_deg the RMS of true phi
    less the sine the run should reach (the motor limit's amplitude, no offset) at the tail's own phase: how far the
    motion is from that sine once the lag is taken out (flattened troughs, an offset or a short amplitude show here).
    """
    history = np.array(rig.history)
    t_s, phi_deg = history[:, 0], np.degrees(history[:, 1])
    params = rig.plant.params
    after = t_s >= record.start_ms / 1000.0
    clearance = float(min(np.min(params.stop_pos_deg - phi_deg[after]), np.min(phi_deg[after] - params.stop_neg_deg)))
    lo, hi = window_ms[0] / 1000.0, window_ms[1] / 1000.0
    sel = (t_s >= lo) & (t_s <= hi)
    phi = fit_phi(t_s[sel], np.radians(phi_deg[sel] - rig.true_center_deg), freq_hz, fit_frequency=False)
    refs = [s for s in record.telemetry if window_ms[0] <= s.t_ms <= window_ms[1]]
    ref = fit_phi([s.t_ms / 1000.0 for s in refs], [math.radians(s.phi_ref_deg) for s in refs], freq_hz, fit_frequency=False)
    errors = rig.true_tracking_errors_deg([(s.t_ms, s.phi_ref_deg) for s in refs])
    reach = math.radians(record.motor_limit["reach_amp_deg"]) if record.motor_limit else phi.amplitude_rad
    shape = np.radians(phi_deg[sel] - rig.true_center_deg) - reach * np.sin(2 * math.pi * freq_hz * t_s[sel] + phi.phase_rad)
    return {
        "shape_tracking_rms_deg": math.degrees(float(np.sqrt(np.mean(shape**2)))),
        "stop_clearance_deg": clearance,
        "realized_amp_deg": math.degrees(phi.amplitude_rad),
        "phase_lag_deg": math.degrees((ref.phase_rad - phi.phase_rad + math.pi) % (2 * math.pi) - math.pi),
        "offset_deg": math.degrees(phi.offset_rad),
        "shape_rms_deg": math.degrees(phi.rms_residual_rad),
        "trough_flattening": phi.trough_flattening,
        "tracking_rms_deg": float(np.sqrt(np.mean(np.square(errors)))) if errors else math.nan,
    }


def run_gait_virtual(
    rig, freq_hz: float, amp_deg: float, duration_s: float, settle_s: float = SETTLE_S, telemetry_hz: int = 100
) -> dict:
    """Calibrate an emulated drive (hil_sim.rig.drive_rig.DriveRig) in this process and run_gait it, on the rig's own
    clock (host.transport.RigLine): every time is emulated time, so the figures are the same on any machine.

    Returns run_gait's keys, truth included, plus the final status.
    """
    with connect_drive(rig) as session:
        client = session.client
        client.calibrate()
        result = run_gait(client, duration_s, freq_hz, amp_deg, telemetry_hz=telemetry_hz, rig=rig, settle_s=settle_s)
        result["status"] = client.status()
    return result
