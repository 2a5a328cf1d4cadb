"""A trial's status tells the truth: logs written by the firmware's own encoder (tools/logfmt_tool) with lost records,
wheels too fast or impossibly fast, wheel-error counters and joint errors; trial.json records whose analysis inputs are
implausible (the issue's 2 Hz / 35 deg trial among them); and `landfish trial`'s exit status for each status."""

from __future__ import annotations

import json
import math
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from host import trial_status
from host.cli import EXIT_DOUBTFUL, EXIT_FAILED, main
from host.logs import read_log
from host.trial_status import DOUBTFUL, FAILED, OK, log_checks, record_checks, status_fields

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # for tools/
from tools.logfmt_tool import sample_logs  # noqa: E402

CPR, DIAMETER_M = 20480, 0.07
COUNTS_PER_M = CPR / (math.pi * DIAMETER_M)


@pytest.fixture(scope="module")
def tool(tmp_path_factory):
    assert shutil.which("g++") is not None, "g++ is not installed: run tools/setup_debian.sh"
    return sample_logs.build(tmp_path_factory.mktemp("logfmt_tool"))


def _log(
    tool,
    tmp_path: Path,
    speed_m_s: float = 0.3,
    seconds: float = 2.0,
    drop_at: int | None = None,
    drop: int = 0,
    jump_at: int | None = None,
    step_at: int | None = None,
    step: int = 0,
    joint_err_every: int = 0,
    cal: tuple[str, ...] = (),
):
    """A 200 Hz log of the three wheels rolling at speed_m_s while the RUN flag is up; optionally records dropped,
    a corrupt spike of a million counts (one record) or a step of `step` counts on the front left wheel, and joint
    read errors."""
    lines = [
        "log_id 0x00c0ffee",
        "board mega_logger",
        "fw 0.1.0",
        "build test",
        "rate_hz 200",
        "imu_decimation 2",
        f"cal wheel_counts_per_rev {CPR}",
        "cal wheel_diameter_um 70000",
        *cal,
        "meta trial_id=status",
        "meta amp_deg=25",
        "meta freq_hz=1.5",
    ]
    n = int(seconds * 200)
    for i in range(n):
        if drop_at is not None and i == drop_at:
            lines.append(f"drop {drop}")
        counts = int(speed_m_s * COUNTS_PER_M * i / 200)
        fl = counts + (1_000_000 if jump_at is not None and i == jump_at else 0)
        fl += step if step_at is not None and i >= step_at else 0
        flags = 1 | (2 if joint_err_every and i % joint_err_every == 0 else 0)
        lines.append(f"enc {5000 * i} {fl} {counts} {counts} {(2000 + i) % 4096} {flags}")
    lines.append("close 0")
    out = tmp_path / "log.bin"
    sample_logs.write(tool, "\n".join(lines) + "\n", out)
    return read_log(out)


def _codes(reasons) -> dict[str, str]:
    return {r.code: r.severity for r in reasons}


def test_a_clean_log_has_no_doubt_and_says_what_its_wheels_did(tool, tmp_path):
    reasons, facts = log_checks(_log(tool, tmp_path, speed_m_s=0.3), CPR, DIAMETER_M)
    assert reasons == []
    assert facts["peak_speed_m_s"]["fl"] == pytest.approx(0.3, rel=0.01)
    assert facts["counts_per_rev"] == CPR and facts["decode_mode"] == "pcint_x4" and facts["errors"] == {}


def test_lost_records_make_a_log_doubtful_and_most_of_it_lost_fails_it(tool, tmp_path):
    reasons, _ = log_checks(_log(tool, tmp_path, drop_at=100, drop=3), CPR, DIAMETER_M)
    assert _codes(reasons) == {"records_lost": DOUBTFUL} and "missing 3 records" in reasons[0].detail
    reasons, _ = log_checks(_log(tool, tmp_path, drop_at=100, drop=200), CPR, DIAMETER_M)
    assert _codes(reasons) == {"records_lost": FAILED}
    reasons, _ = log_checks(_log(tool, tmp_path), CPR, DIAMETER_M, logger_overruns=4)  # the logger's own count
    assert _codes(reasons) == {"records_lost": DOUBTFUL}


def test_wheels_beyond_the_loggers_counting_are_doubtful_and_beyond_any_wheel_fail(tool, tmp_path):
    fast = 1.2 * trial_status.LOGGER_MAX_EDGES_PER_S / COUNTS_PER_M
    reasons, facts = log_checks(_log(tool, tmp_path, speed_m_s=fast), CPR, DIAMETER_M)
    assert _codes(reasons) == {"wheels_over_capacity": DOUBTFUL}
    assert facts["peak_counts_per_s"]["fl"] > trial_status.LOGGER_MAX_EDGES_PER_S
    reasons, _ = log_checks(_log(tool, tmp_path, speed_m_s=fast), CPR, DIAMETER_M, max_counts_per_s=1e6)
    assert reasons == []  # a logger that counts faster (an external counter) gives its own limit
    reasons, facts = log_checks(_log(tool, tmp_path, jump_at=150), CPR, DIAMETER_M)
    assert _codes(reasons) == {"wheel_rate_impossible": FAILED, "wheel_count_jump": FAILED}
    assert "wheel fl" in reasons[0].detail and facts["peak_speed_m_s"]["fl"] > trial_status.WHEEL_MAX_PLAUSIBLE_M_S


def test_counts_that_leap_above_their_neighbours_fail_the_trial(tool, tmp_path):
    # 1,000 counts more in one 5 ms interval at 0.3 m/s: 2.45 m/s for 5 ms, a speed a wheel reaches, but not so
    reasons, facts = log_checks(_log(tool, tmp_path, step_at=150, step=1000), CPR, DIAMETER_M)
    assert _codes(reasons) == {"wheel_count_jump": FAILED, "wheels_over_capacity": DOUBTFUL}
    assert facts["count_jumps"]["fl"]["n"] == 1 and facts["count_jumps"]["fr"]["n"] == 0
    jump = next(r for r in reasons if r.code == "wheel_count_jump")
    assert "wheel fl's counts leapt to 227,800 counts/s (2.45 m/s) where its neighbours read 0.30 m/s" in jump.detail
    assert log_checks(_log(tool, tmp_path, step_at=150, step=20), CPR, DIAMETER_M)[0] == []  # 0.43 m/s: a wheel can


def test_a_logs_wheel_error_counts_and_decode_mode_are_read_whatever_they_are_called(tool, tmp_path):
    log = _log(tool, tmp_path, cal=("meta wheel_decode=2x", "meta wheel_fl_illegal=3"))
    reasons, facts = log_checks(log, CPR, DIAMETER_M)
    assert facts["decode_mode"] == "pcint_x4" and facts["errors"] == {"header.wheel_fl_illegal": 3}
    other = types.SimpleNamespace(header=types.SimpleNamespace(cal={}, meta=dict(log.header.meta), extra={}))
    assert trial_status.decode_mode(other) == "2x"  # another logger's name for it
    assert _codes(reasons) == {"wheel_errors": DOUBTFUL}
    # in the records (a counter since the log started) and in the parse report, as a newer logger may put them
    enc = log.streams["enc"]
    n = len(enc)
    enc.raw["wheel_fr_illegal_counts"] = 3 * np.arange(n)
    log.report.wheel_overflows = {"r": 1}
    reasons, facts = log_checks(log, CPR, DIAMETER_M)
    assert facts["errors"] == {
        "enc.wheel_fr_illegal_counts": 3 * (n - 1),
        "report.wheel_overflows.r": 1,
        "header.wheel_fl_illegal": 3,
    }
    assert _codes(reasons) == {"wheel_errors": FAILED}  # up to 2 counts each: more than 0.5 % of the distance
    enc.raw["wheel_fr_illegal_counts"] = np.zeros(n, np.int64)
    enc.raw["joint_err_count"] = np.arange(n)  # not a wheel's
    enc.bits["joint_magnet_bad"] = np.ones(n, bool)  # nor this
    assert log_checks(log, CPR, DIAMETER_M)[1]["errors"] == {
        "enc.wheel_fr_illegal_counts": 0,
        "report.wheel_overflows.r": 1,
        "header.wheel_fl_illegal": 3,
    }


def test_joint_read_errors_during_the_gait_make_phi_doubtful(tool, tmp_path):
    assert log_checks(_log(tool, tmp_path, joint_err_every=200), CPR, DIAMETER_M)[0] == []  # 0.5 %: tolerated
    reasons, _ = log_checks(_log(tool, tmp_path, joint_err_every=10), CPR, DIAMETER_M)
    assert _codes(reasons) == {"joint_read_errors": DOUBTFUL}


def _record(**changes) -> dict:
    """A sound trial.json at 1.5 Hz / 25 deg, with changes by path (keys joined by "__")."""
    record = {
        "freq_hz": 1.5,
        "amp_deg": 25.0,
        "v_ss_m_s": 0.40,
        "steady": True,
        "distance_m": 12.0,
        "rear_wheel_mismatch_m": 0.004,
        "phi": {"realized": {"amplitude_deg": 25.3, "offset_deg": 0.1}, "commanded_amp_deg": 25.0},
        "model": {"v_ss_m_s": 0.39, "measured_phi": {"v_ss_m_s": 0.405}},
        "truth": {"v_ss_m_s": 0.401, "velocity_error": -0.0025},
    }
    for path, value in changes.items():
        *parents, last = path.split("__")
        node = record
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    return record


def test_a_sound_record_is_ok():
    assert record_checks(_record()) == []
    assert status_fields([]) == {
        "status": OK,
        "reason": None,
        "reasons": [],
        "warnings": [],
        "status_checks": trial_status.CHECKS_VERSION,
    }


def test_the_issues_2hz_35deg_trial_is_not_ok():
    # v_ss 0.411 against 1.671 in the truth, phi read as 12.1 deg with a -4.9 deg offset, the measured-phi model 8.67
    record = _record(
        freq_hz=2.0,
        amp_deg=35.0,
        v_ss_m_s=0.411,
        phi__realized__amplitude_deg=12.1,
        phi__realized__offset_deg=-4.9,
        phi__commanded_amp_deg=35.0,
        model__measured_phi__v_ss_m_s=8.67,
        truth__v_ss_m_s=1.671,
        truth__velocity_error=0.411 / 1.671 - 1,
    )
    reasons = record_checks(record)
    assert _codes(reasons) == {
        "phi_amplitude_implausible": DOUBTFUL,
        "phi_offset_implausible": DOUBTFUL,
        "model_speed_implausible": DOUBTFUL,
        "odometry_off_truth": FAILED,
    }
    fields = status_fields(reasons)
    assert fields["status"] == FAILED and "8.670 m/s" in fields["reason"] and len(fields["warnings"]) == 3
    assert [r["code"] for r in fields["reasons"]] == [r.code for r in reasons]
    assert set(fields["reasons"][0]) == {"code", "severity", "detail", "value", "limit"}


def test_a_motor_limited_trial_is_judged_against_the_amplitude_the_drive_said_it_would_reach():
    short = _record(phi__realized__amplitude_deg=18.0)
    assert _codes(record_checks(short)) == {"phi_amplitude_implausible": DOUBTFUL}
    limited = dict(short, motor_limit={"limited": True, "reach_amp_deg": 18.2})
    assert record_checks(limited) == []  # its data are sound: ok
    missed = dict(short, motor_limit={"limited": True, "reach_amp_deg": 24.0})
    assert _codes(record_checks(missed)) == {"phi_amplitude_implausible": DOUBTFUL}
    assert record_checks(_record(motor_limit={"limited": False, "reach_amp_deg": 25.0})) == []


@pytest.mark.parametrize(
    "changes, code, severity",
    [
        ({"phi__realized__offset_deg": 4.5}, "phi_offset_implausible", DOUBTFUL),
        ({"model__measured_phi__v_ss_m_s": 0.12}, "model_speed_implausible", DOUBTFUL),
        ({"rear_wheel_mismatch_m": 0.5}, "rear_wheel_disagrees", DOUBTFUL),
        ({"truth__velocity_error": -0.03}, "odometry_off_truth", DOUBTFUL),
        ({"truth__velocity_error": 0.2}, "odometry_off_truth", FAILED),
        ({"truth": {"v_ss_m_s": 0.35}}, "odometry_off_truth", FAILED),
    ],
)  # no velocity_error: from v_ss and the truth's
def test_each_implausible_input_is_named(changes, code, severity):
    assert _codes(record_checks(_record(**changes))) == {code: severity}


def test_the_model_check_leaves_a_robot_at_rest_alone():
    assert record_checks(_record(v_ss_m_s=0.001, model__measured_phi__v_ss_m_s=0.004, truth={})) == []


def _cli_trial(monkeypatch, tmp_path, record: dict) -> int:
    from host.cli import trial as cli_trial

    def runner(spec, out, progress=None):
        out.mkdir(parents=True, exist_ok=True)
        return dict(record, trial_id=spec.trial_id)

    monkeypatch.setattr(cli_trial, "trial_runner_from_args", lambda args: runner)
    return main(["trial", "--rig", "virtual", "--freq", "1.5", "--amp-deg", "25", "--out", str(tmp_path / "t"), "--json"])


def test_landfish_trial_exits_0_ok_4_doubtful_1_failed(monkeypatch, tmp_path, capsys):
    sound = dict(_record(), **status_fields([]))
    assert _cli_trial(monkeypatch, tmp_path, sound) == 0
    assert json.loads(capsys.readouterr().out)["status"] == OK
    doubt = record_checks(_record(phi__realized__offset_deg=6.0))
    assert _cli_trial(monkeypatch, tmp_path, dict(_record(), **status_fields(doubt))) == EXIT_DOUBTFUL == 4
    assert json.loads(capsys.readouterr().out)["reasons"][0]["code"] == "phi_offset_implausible"
    failed = [trial_status.failure("rig_fault", "calibrating the drive: end stop not found")]
    assert _cli_trial(monkeypatch, tmp_path, dict(_record(), **status_fields(failed))) == EXIT_FAILED == 1
    assert "end stop not found" in capsys.readouterr().err


def test_a_finished_trial_is_judged_again_from_its_folder(tool, tmp_path, params):
    from host.trial import judge_again

    folder = tmp_path / "trial"
    folder.mkdir()
    _log(tool, folder, drop_at=100, drop=3)  # folder/log.bin
    old = dict(_record(), status="ok", reason=None, log="log.bin", warnings=[])  # from before the status model
    again = judge_again(folder, old, params)
    assert again["status"] == DOUBTFUL and [r["code"] for r in again["reasons"]] == ["records_lost"]
    assert again["wheels"]["counts_per_rev"] == CPR and again["status_checks"] == trial_status.CHECKS_VERSION
    rig_fault = {"status": "failed", "reason": "connecting: no answer"}
    assert judge_again(folder, rig_fault, params)["reasons"][0]["code"] == "rig_fault"
    assert judge_again(tmp_path, dict(_record(), log="gone.bin"), params)["status"] == OK  # the log moved away


def test_a_log_without_encoder_records_has_nothing_to_doubt():
    log = types.SimpleNamespace(
        streams={},
        report=types.SimpleNamespace(dropped_records=0, records={}),
        header=types.SimpleNamespace(cal={}, meta={}, extra={}),
    )
    assert log_checks(log, CPR, DIAMETER_M) == (
        [],
        {
            "decode_mode": None,
            "counts_per_rev": CPR,
            "peak_counts_per_s": {},
            "peak_speed_m_s": {},
            "counts_travelled": {},
            "count_jumps": {},
            "errors": {},
            "error_total": 0,
        },
    )


def test_wheel_error_events_count_and_other_errors_do_not(tool, tmp_path):
    log = _log(tool, tmp_path)
    events = [
        types.SimpleNamespace(kind="error", code="wheel_fl_overflow", value=5),
        types.SimpleNamespace(kind="error", code="wheel_fl_overflow", value=0),
        types.SimpleNamespace(kind="error", code="sample_late", value=812),
        types.SimpleNamespace(kind="error", code="imu_head", value=1),
        types.SimpleNamespace(kind="mark", code="wheel_fl_overflow", value=9),
    ]
    fake = types.SimpleNamespace(streams=log.streams, report=log.report, header=log.header, events=events)
    assert trial_status.wheel_error_counts(fake) == {"event.wheel_fl_overflow": 6}
