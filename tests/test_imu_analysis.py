"""IMU bias at rest (host/analysis/imu.py): synthetic records with known offsets, the still period, a native log."""

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.params import load_params
from hil_sim.plant.body_imu import BodyImus, noise_sigmas
from hil_sim.plant.body_wheels import encoder_counts, wheel_distances
from host.analysis.imu import ImuSamples, imu_bias, imu_biases, still_period
from host.analysis.inputs import load_trial
from host.analysis.trial import TrialData, analyze_trial, trial_imu_biases

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # for tools/
from tools.logfmt_tool import sample_logs  # noqa: E402

PARAMS = load_params()
G = PARAMS.g
RATE_HZ = 100.0
ACCEL_SIGMA, GYRO_SIGMA = noise_sigmas(238.0)
ACCEL_BIAS = np.array([0.12, -0.07, 0.18])
GYRO_BIAS = np.array([0.011, -0.004, 0.008])


def _record(rng, still_s, moving_s=3.0, accel_bias=ACCEL_BIAS, gyro_bias=GYRO_BIAS, correlation=0.0):
    """An IMU at rest for still_s, then turning and surging, with white (or AR(1)-filtered) noise; t = 0 at motion."""
    t = np.arange(-still_s, moving_s, 1 / RATE_HZ)
    moving = t >= 0
    noise = rng.standard_normal((t.size, 6))
    if correlation:
        for k in range(1, t.size):  # unit variance AR(1)
            noise[k] = correlation * noise[k - 1] + math.sqrt(1 - correlation**2) * noise[k]
    accel = np.tile([0.0, 0.0, G], (t.size, 1)) + accel_bias + ACCEL_SIGMA * noise[:, :3]
    gyro = np.tile(gyro_bias, (t.size, 1)) + GYRO_SIGMA * noise[:, 3:]
    gyro[moving, 2] += 0.8 * np.sin(2 * math.pi * 1.5 * t[moving])
    accel[moving, 0] += 0.5 * np.cos(2 * math.pi * 3.0 * t[moving])
    return ImuSamples(t, accel, gyro)


def _wheels(t_s):
    """Counts that stand still until t = 0, then roll at 3,000 counts/s."""
    roll = np.where(t_s > 0, 3000 * t_s, 0.0).astype(np.int64)
    return np.column_stack((roll, roll, roll))


def test_a_known_bias_is_recovered_within_three_standard_errors():
    rng = np.random.default_rng(1)
    imu = _record(rng, still_s=2.0)
    wt = np.arange(-2.0, 3.0, 0.005)
    bias = imu_biases({"head": imu}, wt, _wheels(wt), motion_start_s=0.0, gravity_m_s2=G)["head"]
    assert bias.reliable and bias.reasons == ()
    assert bias.still.ended_by == "motion start" and bias.still.duration_s == pytest.approx(2.0, abs=0.02)
    assert np.all(np.abs(bias.accel_bias_m_s2 - ACCEL_BIAS) < 3 * bias.accel_stderr_m_s2)
    assert np.all(np.abs(bias.gyro_bias_rad_s - GYRO_BIAS) < 3 * bias.gyro_stderr_rad_s)
    assert bias.accel_stderr_m_s2 == pytest.approx(np.full(3, ACCEL_SIGMA / math.sqrt(bias.samples)), rel=0.25)
    as_json = bias.as_dict()
    assert as_json["reliable"] is True and len(as_json["accel_bias_m_s2"]) == 3


@pytest.mark.parametrize("correlation", [0.0, 0.8])
def test_the_standard_errors_cover_the_truth_as_often_as_they_should(correlation):
    # 200 records, 6 axes each: about 95 % of the errors fall within 2 standard errors, also when the samples are
    # correlated (a filtered sensor), where the naive sigma / sqrt(n) would be too small by a factor of 3.
    z = []
    for seed in range(200):
        imu = _record(np.random.default_rng(seed), still_s=1.5, correlation=correlation)
        bias = imu_bias(imu, still_period({"head": imu}, motion_start_s=0.0), G)
        z += list((bias.accel_bias_m_s2 - ACCEL_BIAS) / bias.accel_stderr_m_s2)
        z += list((bias.gyro_bias_rad_s - GYRO_BIAS) / bias.gyro_stderr_rad_s)
    inside = np.mean(np.abs(z) < 2)
    assert 0.92 < inside < 0.98
    assert np.std(z) == pytest.approx(1.0, abs=0.1)


def test_a_short_still_period_is_unreliable():
    imu = _record(np.random.default_rng(2), still_s=0.3)
    bias = imu_biases({"tail": imu}, motion_start_s=0.0, gravity_m_s2=G)["tail"]
    assert not bias.reliable
    assert bias.still.duration_s < 0.5 and "under 0.5 s" in bias.reasons[0]
    assert np.all(np.isfinite(bias.accel_bias_m_s2))  # still estimated, only flagged


def test_the_still_period_ends_where_the_wheels_or_the_gyro_first_move():
    rng = np.random.default_rng(3)
    imu = _record(rng, still_s=3.0)
    wt = np.arange(-3.0, 3.0, 0.005)
    early = _wheels(wt + 1.0)  # the wheels roll from t = -1 s (the drive's centering nudged the robot)
    still = still_period({"head": imu}, wt, early, motion_start_s=0.0)
    assert still.ended_by == "wheels" and still.t1_s == pytest.approx(-1.1, abs=0.01)
    # No RUN edge, no wheels: the gyro's departure from its starting level ends it, a large bias does not.
    biased = _record(rng, still_s=3.0, gyro_bias=np.array([0.4, -0.3, 0.5]))
    still = still_period({"head": biased})
    assert still.ended_by == "head gyro" and -0.15 < still.t1_s < 0.0
    assert imu_bias(biased, still, G).reliable


def test_a_signal_that_is_not_still_is_unreliable():
    rng = np.random.default_rng(4)
    heavy = _record(rng, still_s=2.0, accel_bias=np.array([0.0, 0.0, 1.5]))  # |f| far from g
    bias = imu_biases({"head": heavy}, motion_start_s=0.0, gravity_m_s2=G)["head"]
    assert not bias.reliable and "not g" in bias.reasons[0]
    imu = _record(rng, still_s=2.0)
    shaking = ImuSamples(imu.t_s, imu.accel_m_s2, imu.gyro_rad_s + 0.03 * rng.standard_normal(imu.gyro_rad_s.shape))
    bias = imu_bias(shaking, still_period({"head": imu}, motion_start_s=0.0), G)
    assert not bias.reliable and "gyro not quiet" in bias.reasons[0]


def test_trials_without_imu_data_are_analysed_as_before():
    t = np.arange(0, 40, 0.005)
    data = TrialData(t, (3000 * t).astype(int), (3000 * t).astype(int), 0.3 * np.sin(2 * math.pi * 1.5 * t))
    assert trial_imu_biases(data, PARAMS) is None
    assert "imu" not in analyze_trial(data, PARAMS, with_model=False).as_dict()


def test_the_golden_sample_log_carries_imu_data_that_is_not_still():
    data = load_trial(ROOT / "tests" / "data" / "log_small.bin")
    assert data.head_imu.accel_m_s2.shape == (len(data.head_imu.t_s), 3) and len(data.head_imu.t_s) > 20
    assert data.head_imu.t_s[0] < 0 < data.head_imu.t_s[-1]  # the IMUs ran before the RUN edge
    assert data.head_imu.accel_lsb_m_s2 == pytest.approx(0.122e-3 * 9.80665)
    assert data.pre_motion_wheel_counts.shape == (len(data.pre_motion_t_s), 3)
    biases = trial_imu_biases(data, PARAMS)
    assert set(biases) == {"head", "tail"} and not biases["head"].reliable  # its wheels turn from the first sample


# ---- a native log written by the firmware's own encoder

STILL_S = 2.5  # before the RUN edge
RUN_S = 38.0  # the gait after it
TICK_US = 5000  # 200 Hz
ACCEL_LSB = 0.122e-3 * 9.80665  # +-4 g
GYRO_LSB = math.radians(70e-3)  # 2000 dps
UNITS = {
    "imu_head": (np.array([0.09, -0.15, 0.06]), np.array([-0.012, 0.006, 0.009])),
    "imu_tail": (np.array([-0.18, 0.05, -0.11]), np.array([0.004, -0.010, -0.007])),
}


def _native_script(rng) -> str:
    """A trial: still, a RUN edge, the model's 25 deg / 1.5 Hz gait; both IMUs biased and noisy."""
    traj = simulate(PARAMS, SinePhi(math.radians(25), 1.5, 0.0, 1.0), RUN_S, rate_hz=200.0)
    dist = wheel_distances(PARAMS, traj.t_s, traj.u_m_s, traj.theta_rad, traj.phi_rad, traj.x2_m, traj.y2_m)
    counts = [encoder_counts(PARAMS, d) for d in (dist.front_left_m, dist.front_right_m, dist.rear_m)]
    imus = BodyImus(PARAMS)
    moving = [
        imus.sample(*row) for row in zip(traj.t_s, traj.x_m, traj.y_m, traj.theta_rad, traj.u_m_s, traj.phi_rad, traj.phid_rad_s)
    ]
    lines = [
        "log_id 0x00ba5e11",
        "board mega_logger",
        "fw 0.1.0",
        "build imu-test",
        "rtc 2026 12 15 13 26 0 1",
        "t0_us 1000",
        "rate_hz 200",
        "imu_decimation 2",
        "meta amp_deg=25",
        "meta freq_hz=1.5",
    ]
    n_still = round(STILL_S * 200)
    for i in range(n_still + len(traj.t_s)):
        t_us = 1000 + TICK_US * i
        k = i - n_still
        fl, fr, rear = (0, 0, 0) if k < 0 else (int(c[k]) for c in counts)
        phi = 0.0 if k < 0 else traj.phi_rad[k]
        lines.append(f"enc {t_us} {fl} {fr} {rear} {round(phi / (2 * math.pi / 4096)) % 4096} {int(k >= 0)}")
        if k == 0:
            lines.append(f"event {t_us} 1 0 1")
        if i % 2:
            continue
        for n, (stream, (accel_bias, gyro_bias)) in enumerate(UNITS.items()):
            imu = None if k < 0 else (moving[k].head if n == 0 else moving[k].tail)
            force = np.array((0.0, 0.0, G) if imu is None else imu.specific_force_m_s2)
            rate = np.zeros(3) if imu is None else np.array(imu.angular_rate_rad_s)
            a = np.rint((force + accel_bias + ACCEL_SIGMA * rng.standard_normal(3)) / ACCEL_LSB).astype(int)
            w = np.rint((rate + gyro_bias + GYRO_SIGMA * rng.standard_normal(3)) / GYRO_LSB).astype(int)
            lines.append(f"{stream} {t_us + 300} {' '.join(map(str, a))} {' '.join(map(str, w))} 1000 -200 -3000 3")
    lines.append("close 0")
    return "\n".join(lines) + "\n"


def test_a_native_log_analyses_with_an_imu_entry(tmp_path):
    assert shutil.which("g++") is not None, "g++ is not installed: run tools/setup_debian.sh"
    tool = sample_logs.build(tmp_path)
    log = tmp_path / "trial.bin"
    sample_logs.write(tool, _native_script(np.random.default_rng(5)), log)
    data = load_trial(log)
    assert data.head_imu.accel_lsb_m_s2 == pytest.approx(ACCEL_LSB)
    out = analyze_trial(data, PARAMS, with_model=False).as_dict()
    assert out["distance_m"] > 5  # the encoder analysis is as before
    assert set(out["imu"]) == {"head", "tail"}
    for body, (accel_bias, gyro_bias) in zip(("head", "tail"), UNITS.values()):
        entry = out["imu"][body]
        assert entry["reliable"] is True and entry["still_ended_by"] == "motion start"
        assert entry["still_duration_s"] == pytest.approx(STILL_S, abs=0.02)
        for key, truth in (("accel", accel_bias), ("gyro", gyro_bias)):
            unit = "m_s2" if key == "accel" else "rad_s"
            error = np.array(entry[f"{key}_bias_{unit}"]) - truth
            assert np.all(np.abs(error) < 3 * np.array(entry[f"{key}_stderr_{unit}"]))
