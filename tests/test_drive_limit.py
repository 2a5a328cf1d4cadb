"""The drive at the motor's limit, in the emulator: the real RedBoard ELF in lock step with the gearmotor and tail.

Over the paper's grid on the landfish load (1, 1.5, 2 Hz x 15..35 deg), with and without asymmetric gearmotor
friction: the tail never comes within 1 deg of a hard stop; where the motor can follow, the realized amplitude is
within 0.5 deg of the command; where it cannot, the drive said so before the run, with the amplitude it reaches;
the flattened troughs of the paper's Fig. 6 are tracked within 1 deg RMS. Everything is measured in emulated
time (host.drive_gait.run_gait_virtual, on the virtual clock), so the figures are the same on any machine.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hil_sim.plant.tail_drive import TailDriveParams
from hil_sim.rig.drive_rig import DriveRig
from host.drive_gait import run_gait_virtual

pytestmark = pytest.mark.emu

GRID = [(f, a) for f in (1.0, 1.5, 2.0) for a in (15.0, 20.0, 25.0, 30.0, 35.0)]
ASYMMETRY = 0.6  # Coulomb friction 1.6x turning forward, 0.4x back: the troughs flatten without correction
DURATION_S = 8.0
MIN_STOP_CLEARANCE_DEG = 1.0
AMPLITUDE_TOL_DEG = 0.5
TROUGH_TRACKING_RMS_DEG = 1.0
LANDFISH = str(Path(sys.executable).with_name("landfish"))


def gait(load: str, freq_hz: float, amp_deg: float, asymmetry: float = 0.0) -> dict:
    rig = DriveRig(TailDriveParams(load=load, friction_asymmetry=asymmetry))
    try:
        return run_gait_virtual(rig, freq_hz, amp_deg, DURATION_S)
    finally:
        rig.close()


def check_gait(result: dict, freq_hz: float, amp_deg: float) -> None:
    limit, truth, seen = result["motor_limit"], result["truth"], result["gait"]
    assert result["status"]["state"] == "READY"  # no fault, ramped out
    assert truth["stop_clearance_deg"] >= MIN_STOP_CLEARANCE_DEG
    needed = math.radians(amp_deg) * 2 * math.pi * freq_hz
    assert limit["needed_rad_s"] == pytest.approx(needed)
    # The governor's rule, checked from the reported figures: limited exactly when a omega exceeds 0.95 x top.
    assert limit["limited"] == (needed > 0.95 * limit["top_rad_s"] + 1e-3)
    target = limit["reach_amp_deg"]
    if limit["limited"]:
        assert target < amp_deg
        assert target == pytest.approx(math.degrees(0.95 * limit["top_rad_s"] / (2 * math.pi * freq_hz)), abs=0.02)
    else:
        assert target == amp_deg
    # The realized amplitude (the tail's fundamental, true and as the drive's telemetry saw it) is the one reported.
    assert abs(truth["realized_amp_deg"] - target) <= AMPLITUDE_TOL_DEG
    assert abs(seen["realized_amp_deg"] - target) <= AMPLITUDE_TOL_DEG
    # The phase lag is measured (the drive's view agrees with the truth's within the 1 ms control period).
    assert math.isfinite(seen["phase_lag_deg"])
    assert abs(seen["phase_lag_deg"] - truth["phase_lag_deg"]) <= 360.0 * freq_hz * 1e-3


@pytest.mark.parametrize("freq_hz, amp_deg", GRID, ids=[f"{f:g}Hz-{a:g}deg" for f, a in GRID])
def test_landfish_grid_off_the_stops_amplitude_within_half_a_degree(freq_hz, amp_deg):
    result = gait("landfish", freq_hz, amp_deg)
    check_gait(result, freq_hz, amp_deg)
    if (freq_hz, amp_deg) == (2.0, 35.0):
        assert result["motor_limit"]["limited"]  # 7.68 rad/s: beyond the motor, reported before the run
    if freq_hz < 2.0 or amp_deg <= 25.0:
        assert not result["motor_limit"]["limited"]


@pytest.mark.parametrize("freq_hz, amp_deg", GRID, ids=[f"{f:g}Hz-{a:g}deg" for f, a in GRID])
def test_landfish_grid_with_asymmetric_friction_tracks_the_troughs(freq_hz, amp_deg):
    result = gait("landfish", freq_hz, amp_deg, ASYMMETRY)
    check_gait(result, freq_hz, amp_deg)
    truth = result["truth"]
    assert truth["shape_tracking_rms_deg"] <= TROUGH_TRACKING_RMS_DEG
    assert abs(truth["trough_flattening"]) <= 0.02  # troughs as deep as the peaks are high (the paper's were not)
    assert abs(truth["offset_deg"]) <= 0.25
    if not result["motor_limit"]["limited"]:
        assert truth["tracking_rms_deg"] <= TROUGH_TRACKING_RMS_DEG  # against the drive's reference, lag included


@pytest.mark.parametrize("freq_hz, amp_deg, asymmetry", [(2.0, 35.0, 0.0), (2.0, 30.0, 0.0), (1.5, 25.0, -0.6)])
def test_bench_load(freq_hz, amp_deg, asymmetry):
    result = gait("bench", freq_hz, amp_deg, asymmetry)
    check_gait(result, freq_hz, amp_deg)


def test_the_slower_direction_sets_the_top_speed():
    forward = gait("landfish", 2.0, 35.0, ASYMMETRY)["motor_limit"]
    backward = gait("landfish", 2.0, 35.0, -ASYMMETRY)["motor_limit"]
    even = gait("landfish", 2.0, 35.0)["motor_limit"]
    assert forward["top_rad_s"] == pytest.approx(backward["top_rad_s"], rel=0.01)
    assert forward["top_rad_s"] < 0.97 * even["top_rad_s"]
    # A lower bound of the motor's full-duty speed (7.3 rad/s on the landfish at 12 V), not far below it.
    assert 0.9 * 7.3 <= even["top_rad_s"] <= 7.3


def test_drive_run_reports_the_motor_limit_before_and_the_amplitude_and_lag_after():
    env = dict(os.environ)
    result = subprocess.run(
        [
            LANDFISH,
            "drive",
            "run",
            "--rig",
            "virtual",
            "--rig-set",
            "load=landfish",
            "--freq",
            "2",
            "--amp-deg",
            "35",
            "--duration",
            "6",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "motor-limited" in lines[0] and "the run reaches" in lines[0]  # before the run
    assert "phase lag" in lines[-1] and "amplitude" in lines[-1]
    result = subprocess.run(
        [
            LANDFISH,
            "drive",
            "run",
            "--rig",
            "virtual",
            "--rig-set",
            "load=landfish",
            "--freq",
            "1",
            "--amp-deg",
            "20",
            "--duration",
            "6",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["motor_limit"]["limited"] is False and report["motor_limit"]["reach_amp_deg"] == 20.0
    assert abs(report["realized_amp_deg"] - 20.0) <= AMPLITUDE_TOL_DEG
    assert math.isfinite(report["phase_lag_deg"])
