"""Trial analysis on data made from known model runs: odometry, detrending, steady state, phi fits."""

import inspect
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.model.steady_state import steady_state_velocity
from hil_sim.params import load_params
from hil_sim.plant.body_wheels import encoder_counts, wheel_distances
from host.analysis.odometry import head_pose, odometry
from host.analysis.phi import estimate_frequency, fit_phi
from host.analysis.trial import DEFAULT_RAMP_S, TrialData, analyze_trial
from host.analysis.window import detrend

PARAMS = load_params()
AS5600_RAD = 2 * math.pi / 4096  # the joint encoder's resolution


def _model_trial(amp_deg=25.0, freq_hz=1.5, duration_s=45.0, rate_hz=200.0, ramp_s=1.0):
    """A model run and the trial data its encoders would report (counts and the joint quantized)."""
    traj = simulate(PARAMS, SinePhi(math.radians(amp_deg), freq_hz, 0.0, ramp_s), duration_s, rate_hz)
    dist = wheel_distances(PARAMS, traj.t_s, traj.u_m_s, traj.theta_rad, traj.phi_rad, traj.x2_m, traj.y2_m)
    joint = np.round(traj.phi_rad / AS5600_RAD) * AS5600_RAD
    data = TrialData(
        traj.t_s,
        encoder_counts(PARAMS, dist.front_left_m),
        encoder_counts(PARAMS, dist.front_right_m),
        joint,
        encoder_counts(PARAMS, dist.rear_m),
        amp_deg,
        freq_hz,
    )
    return traj, data


@pytest.fixture(scope="module")
def trial():
    return _model_trial()


def test_odometry_retraces_the_model_path(trial):
    traj, data = trial
    odo = odometry(PARAMS, data.t_s, data.wheel_fl_counts, data.wheel_fr_counts, data.joint_rad, data.wheel_rear_counts)
    travelled = odo.distance_m
    assert travelled > 10
    error = np.hypot(odo.x_m - traj.x_m, odo.y_m - traj.y_m)
    assert error.max() < 0.01 * travelled  # within 1 % of the distance travelled, over the whole run
    assert np.max(np.abs(odo.theta_rad - traj.theta_rad)) < math.radians(1.0)
    assert odo.rear_mismatch_m < 0.01  # the tail's own wheel agrees with the head's pose and the joint


def test_head_pose_of_a_circle():
    # Right wheel rolling more: a left turn of known radius.
    radius, track = 1.0, 0.08
    angle = np.linspace(0, math.pi, 500)
    x, y, theta = head_pose((radius - track / 2) * angle, (radius + track / 2) * angle, track)
    assert theta[-1] == pytest.approx(math.pi)
    assert x[-1] == pytest.approx(0.0, abs=1e-4) and y[-1] == pytest.approx(2 * radius, rel=1e-4)


def test_detrending_lays_a_veering_path_along_x():
    t = np.linspace(0, 40, 4001)
    heading = math.radians(30)
    along = 0.4 * t
    lateral = 0.02 * np.sin(2 * math.pi * 1.5 * t)
    x = 3 + along * math.cos(heading) - lateral * math.sin(heading)
    y = -2 + along * math.sin(heading) + lateral * math.cos(heading)
    det = detrend(t, x, y, x, y, (15, 35))
    assert math.degrees(det.angle_rad) == pytest.approx(30, abs=0.1)
    assert np.max(np.abs(det.y_m - lateral[(t >= 15) & (t <= 35)])) < 1e-3
    assert np.all(np.diff(det.x_m) > 0)
    with pytest.raises(InputError, match="does not fit"):
        detrend(t, x, y, x, y, (30, 50))


def test_analysis_recovers_the_model_steady_state_within_half_a_percent(trial):
    traj, data = trial
    truth = steady_state_velocity(traj.t_s, traj.x_m, 1 / 1.5, (15, 35), traj.xdot_m_s)
    result = analyze_trial(data, PARAMS).as_dict()
    assert result["steady"] and truth.steady
    assert result["v_ss_m_s"] == pytest.approx(truth.v_ss_m_s, rel=0.005)
    # The model driven the same way agrees with the trial it made, and the path lies on top of it.
    assert abs(result["model"]["commanded"]["velocity_error"]) < 0.005
    assert abs(result["model"]["measured_phi"]["velocity_error"]) < 0.005
    assert result["model"]["commanded"]["trajectory_rms_m"] < 0.005
    assert result["phi"]["realized"]["amplitude_deg"] == pytest.approx(25.0, abs=0.1)
    assert not result["phi"]["amplitude_short"]


def test_phi_fit_reports_offset_flattening_and_a_short_amplitude():
    t = np.arange(0, 20, 0.005)
    w = 2 * math.pi * 1.5
    clean = math.radians(25) * np.sin(w * t)
    fit = fit_phi(t, clean)
    assert fit.freq_hz == pytest.approx(1.5, rel=1e-4)
    assert math.degrees(fit.amplitude_rad) == pytest.approx(25, abs=0.01)
    assert abs(fit.trough_flattening) < 0.01 and fit.harmonic_ratio < 1e-3
    # Troughs clipped at -15 deg and the whole curve shifted up, as the paper's Fig. 6.
    flattened = np.maximum(clean, math.radians(-15)) + math.radians(2)
    fit = fit_phi(t, flattened, 1.5)
    assert math.degrees(fit.offset_rad) > 2
    assert fit.trough_flattening > 0.2 and fit.harmonic_ratio > 0.05
    assert estimate_frequency(t, flattened) == pytest.approx(1.5, rel=1e-3)


def test_bad_inputs_are_one_clear_error():
    t = np.linspace(0, 1, 10)
    with pytest.raises(InputError, match="equal-length"):
        odometry(PARAMS, t, np.zeros(9), np.zeros(10), np.zeros(10))
    with pytest.raises(InputError, match="increasing"):
        odometry(PARAMS, t[::-1], np.zeros(10), np.zeros(10), np.zeros(10))
    with pytest.raises(InputError, match="oscillation|16 samples"):
        estimate_frequency(t, np.zeros(10))


def test_landfish_analyze_on_a_csv_recovers_the_model_velocity(trial, tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from host.tables import write_csv_columns

    traj, data = trial
    csv_path = write_csv_columns(
        tmp_path / "trial.csv",
        {
            "t": data.t_s,
            "wheel_fl": data.wheel_fl_counts,
            "wheel_fr": data.wheel_fr_counts,
            "wheel_rear": data.wheel_rear_counts,
            "joint": data.joint_rad,
        },
    )
    landfish = Path(sys.executable).with_name("landfish")
    result = subprocess.run(
        [str(landfish), "analyze", str(csv_path), "--out", str(tmp_path / "out"), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    truth = steady_state_velocity(traj.t_s, traj.x_m, 1 / 1.5, (15, 35), traj.xdot_m_s)
    assert report["steady"] is True
    assert report["v_ss_m_s"] == pytest.approx(truth.v_ss_m_s, rel=0.005)
    assert report["freq_source"] == "estimated from the joint" and report["freq_hz"] == pytest.approx(1.5, rel=1e-3)
    assert json.loads((tmp_path / "out" / "analysis.json").read_text())["v_ss_m_s"] == report["v_ss_m_s"]
    for name in ("trajectory.png", "paths_raw.png", "paths_detrended.png", "phi.png"):
        assert (tmp_path / "out" / name).stat().st_size > 10_000
    bad = tmp_path / "bad.csv"
    bad.write_text("t,wheel_fl\n0,1\n")
    result = subprocess.run([str(landfish), "analyze", str(bad), "--out", str(tmp_path / "o2")], capture_output=True, text=True)
    assert result.returncode == 1 and result.stderr.count("\n") == 1 and "missing wheel_fr, joint" in result.stderr


def test_a_logs_wheel_signs_turn_its_counts_into_forward_rolling():
    from host.analysis.inputs import trial_from_log
    from host.logs import read_log

    path = Path(__file__).parent / "data" / "log_small.bin"
    log = read_log(path)
    assert log.header.cal["wheel_fr_sign"] == "-1"  # the sample's right encoder is mounted the other way round
    data = trial_from_log(path)
    raw = log["enc"].raw
    n = data.t_s.size
    assert np.array_equal(data.wheel_fr_counts, -raw["wheel_fr_counts"][-n:])
    assert np.array_equal(data.wheel_fl_counts, raw["wheel_fl_counts"][-n:])


def test_the_commanded_model_run_ramps_in_as_the_drive_does():
    spec = tomllib.loads((Path(__file__).resolve().parents[1] / "firmware" / "protocol" / "drive_protocol.toml").read_text())
    ramp_s = next(p["default"] for p in spec["param"] if p["name"] == "ramp_s")
    assert DEFAULT_RAMP_S == ramp_s == inspect.signature(analyze_trial).parameters["ramp_s"].default
