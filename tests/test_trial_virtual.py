"""The virtual landfish end to end: both boards' real firmware with the plant, the paper's trial protocol through the
host clients, and the analysis checked against the plant's truth the way a user would check it."""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil_sim.params import load_params
from host.board_session import VirtualRig, robot_on_rig
from host.logs import read_log
from host.trial import TrialSpec, run_trial

ROOT = Path(__file__).resolve().parents[1]
PARAMS = load_params()
SHORT_WINDOW_S = (8.0, 22.0)  # a 24 s gait: the paper's 15-35 s window needs 45 s; the checks need no more


def _trial(tmp_path_factory, name: str, spec: TrialSpec, window_s, **rig_sets) -> dict:
    out = tmp_path_factory.mktemp(name)
    connect = functools.partial(robot_on_rig, VirtualRig(rig_sets), PARAMS)
    result = run_trial(spec, out, connect, PARAMS, window_s=window_s)
    result["_dir"] = out
    return result


@pytest.fixture(scope="module")
def cruise(tmp_path_factory):
    return _trial(tmp_path_factory, "cruise", TrialSpec(1.5, 25.0, duration_s=24.0), SHORT_WINDOW_S)


@pytest.mark.emu
def test_a_virtual_trial_writes_the_whole_trial_folder(cruise):
    assert cruise["status"] == "ok", cruise.get("reason")
    out: Path = cruise["_dir"]
    names = {p.name for p in out.iterdir()}
    assert {"trial.json", "log.csv", "truth.npz", cruise["log"], *cruise["figures"]} <= names
    assert json.loads((out / "trial.json").read_text())["v_ss_m_s"] == pytest.approx(cruise["v_ss_m_s"])
    assert cruise["log_verified"] and cruise["log_overruns"] == 0
    assert {"commanded", "measured_phi", "v_ss_m_s"} <= set(cruise["model"])


@pytest.mark.emu
def test_odometry_steady_velocity_is_within_one_percent_of_the_plants_truth(cruise):
    truth = cruise["truth"]
    assert truth["v_ss_m_s"] > 0.05  # it swims
    assert abs(cruise["v_ss_m_s"] - truth["v_ss_m_s"]) < 0.01 * truth["v_ss_m_s"]


@pytest.mark.emu
def test_odometry_path_stays_within_one_percent_of_the_distance_travelled(cruise):
    truth = cruise["truth"]
    assert truth["distance_m"] > 1.0
    assert truth["path_max_error_m"] < 0.01 * truth["distance_m"]


@pytest.mark.emu
def test_realized_phi_amplitude_is_within_half_a_degree_of_the_true_phi(cruise):
    assert abs(cruise["phi"]["realized"]["amplitude_deg"] - cruise["truth"]["phi_amplitude_deg"]) < 0.5
    assert cruise["phi"]["follows_command"]


@pytest.mark.emu
def test_at_the_motors_limit_the_trial_says_so_and_reaches_the_amplitude_the_drive_reported(tmp_path_factory):
    # a omega = 7.68 rad/s is beyond the motor: the drive's governor lowers the amplitude and says so before the run.
    result = _trial(tmp_path_factory, "limit", TrialSpec(2.0, 35.0, duration_s=12.0), (4.0, 11.0))
    assert result["status"] == "ok", result.get("reason")  # motor-limited, with sound data: ok (no reasons)
    assert result["reasons"] == []
    limit = result["motor_limit"]
    assert limit["limited"] and limit["commanded_amp_deg"] == 35.0 and limit["reach_amp_deg"] < 34.0
    realized = result["phi"]["realized"]["amplitude_deg"]
    assert abs(realized - limit["reach_amp_deg"]) < 0.5
    assert not result["phi"]["follows_command"] and result["phi"]["amplitude_short"]
    assert abs(realized - result["truth"]["phi_amplitude_deg"]) < 0.5


@pytest.mark.emu
def test_a_trial_whose_calibration_fails_is_recorded_as_failed_with_its_reason(tmp_path_factory):
    result = _trial(tmp_path_factory, "nocal", TrialSpec(1.5, 25.0, duration_s=5.0), (1.0, 4.0), encoder_disconnected=True)
    assert result["status"] == "failed"
    assert "calibrat" in result["reason"]
    saved = json.loads((result["_dir"] / "trial.json").read_text())
    assert saved["status"] == "failed" and saved["reason"] == result["reason"]


@pytest.mark.emu
def test_landfish_trial_cli_prints_json_and_a_bad_setting_is_one_line(tmp_path):
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "host.cli",
            "trial",
            "--rig",
            "virtual",
            "--freq",
            "1.5",
            "--amp-deg",
            "25",
            "--rig-set",
            "no_such=1",
            "--out",
            str(tmp_path / "t"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert bad.returncode != 0 and "no_such" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "host.cli",
            "trial",
            "--rig",
            "virtual",
            "--freq",
            "1",
            "--amp-deg",
            "20",
            "--duration",
            "6",
            "--window",
            "2",
            "5.5",
            "--out",
            str(tmp_path / "t"),
            "--json",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["status"] == "ok" and math.isfinite(result["v_ss_m_s"])
    assert math.isfinite(result["model"]["v_ss_m_s"]) and math.isfinite(result["truth"]["v_ss_m_s"])
    assert np.load(tmp_path / "t" / "truth.npz")["t_s"].size > 10_000


def test_a_log_whose_wheels_outrun_the_logger_is_flagged(monkeypatch):
    import host.trial
    from host.trial import log_checks

    sample = ROOT / "tests" / "data" / "log_small.bin"
    log = read_log(sample)
    assert log.report.dropped_records == 5  # the sample has an overrun in it
    reasons, facts = log_checks(log, PARAMS)
    assert [(r.code, r.severity) for r in reasons] == [("records_lost", "doubtful")]
    assert reasons[0].detail.startswith("the log is missing 5 records")
    assert host.trial.wheel_decoder_of(log) == "pcint_x4" == facts["decode_mode"]
    monkeypatch.setitem(host.trial.WHEEL_DECODER_EDGES_PER_S, "pcint_x4", 10)  # as if the pin interrupt counted 10/s
    reason = log_checks(log, PARAMS)[0][-1]
    assert reason.code == "wheels_over_capacity" and "odometry may fall short" in reason.detail
    monkeypatch.setitem(host.trial.WHEEL_DECODER_EDGES_PER_S, "pcint_x4", None)  # a decoder without a limit
    assert [r.code for r in log_checks(log, PARAMS)[0]] == ["records_lost"]
