"""The parameter study: resumable trial folders, failures recorded not raised, the report, and the
`landfish study` command (`landfish fit` on a study folder: tests/test_fit.py). A fake trial runner built on the
model plays the rig."""

import json
import os
import re
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from hil_sim.errors import InputError, ParameterError
from hil_sim.model.sweep import SweepSpec, run_trial
from host import plots
from host.cli import main
from host.report import write_report
from host.study import StudyMismatchError, check_resume, load_study, read_json, run_study, spec_dict, study_specs, write_json

LANDFISH = [str(Path(sys.executable).with_name("landfish"))]
FREQS, AMPS = (1.5, 2.0), (25.0, 35.0)
WINDOW_S = (15.0, 35.0)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _tiny_png(path: Path) -> None:
    """A valid 1 x 1 grey PNG."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    path.write_bytes(
        PNG_MAGIC
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(b"\x00\x80"))
        + chunk(b"IEND", b"")
    )


class ModelRig:
    """A fake trial runner: the model with `truth` parameters plays the robot (odometry = truth x odometry_gain),
    the model with `model` parameters plays the analysis' model runs. Faults are injected by trial id: `doubt`
    gives a joint that reads a third of the amplitude (an implausible analysis input); extra adds fields to a
    trial's record. Its records carry no status_checks: the study judges them."""

    def __init__(
        self, truth, model, fail=(), crash=(), mistake=(), interrupt=(), short=(), odometry_gain=1.0, doubt=(), extra=None
    ):
        self.truth, self.model = truth, model
        self.fail, self.crash, self.mistake, self.interrupt, self.short = map(set, (fail, crash, mistake, interrupt, short))
        self.doubt, self.extra = set(doubt), dict(extra or {})
        self.odometry_gain = odometry_gain
        self.calls: list[str] = []

    def __call__(self, spec, folder: Path) -> dict:
        self.calls.append(spec.trial_id)
        tid = spec.trial_id
        if tid in self.crash:
            raise RuntimeError("serial link dropped")
        if tid in self.mistake:
            raise ParameterError("--rig accepts only 'virtual'")
        if tid in self.interrupt:
            raise KeyboardInterrupt
        fields = spec_dict(spec)
        if tid in self.fail:
            result = dict(fields, status="failed", reason="calibrating the drive: end stop not found")
        else:
            sweep = SweepSpec(self.truth, spec.duration_s, WINDOW_S, spec.beta_rad, 1.0)
            true = run_trial(sweep, spec.freq_hz, spec.amp_deg)
            model = run_trial(
                SweepSpec(self.model, spec.duration_s, WINDOW_S, spec.beta_rad, 1.0), spec.freq_hz, spec.amp_deg
            ).v_ss_m_s
            v = true.v_ss_m_s * self.odometry_gain
            amp = spec.amp_deg / 3 if tid in self.doubt else spec.amp_deg - (3.0 if tid in self.short else 0.1)
            _tiny_png(folder / "trajectory.png")
            result = dict(
                fields,
                status="ok",
                reason=None,
                v_ss_m_s=v,
                steady=true.steady,
                window_s=list(WINDOW_S),
                model={
                    "v_ss_m_s": model,
                    "commanded": {"v_ss_m_s": model, "velocity_error": v / model - 1},
                    "measured_phi": {"v_ss_m_s": 0.99 * model, "velocity_error": v / (0.99 * model) - 1},
                },
                phi={
                    "realized": {"amplitude_deg": amp, "offset_deg": 0.4},
                    "commanded_amp_deg": spec.amp_deg,
                    "amplitude_short": tid in self.short,
                },
                truth={"v_ss_m_s": true.v_ss_m_s},
                figures=["trajectory.png", "phi.png"],
            )  # phi.png never drawn
            result.update(self.extra.get(tid, {}))
        write_json(folder / "trial.json", result)
        return result


@pytest.fixture
def specs():
    return study_specs(FREQS, AMPS)


def test_the_default_study_is_the_papers_15_trials():
    specs = study_specs()
    assert [(s.freq_hz, s.amp_deg) for s in specs] == [(f, a) for f in (1.0, 1.5, 2.0) for a in (15, 20, 25, 30, 35)]
    assert specs[6].trial_id == "f1.5_a20" and specs[0].trial_id == "f1_a15"
    assert {s.duration_s for s in specs} == {45.0} and {s.beta_rad for s in specs} == {0.0}


@pytest.mark.parametrize(
    "freqs, amps, message",
    [
        ((), (25,), "empty grid"),
        ((0,), (25,), "frequency must be > 0"),
        ((1, 1), (25,), "frequency 1 Hz given twice"),
        ((1,), (95,), "between 0 and 90 deg"),
    ],
)
def test_a_bad_grid_is_refused(freqs, amps, message):
    with pytest.raises(InputError, match=message):
        study_specs(freqs, amps)


def test_a_resumed_study_skips_finished_trials(tmp_path, specs, params):
    rig = ModelRig(params, params, interrupt={"f2_a25"})
    with pytest.raises(KeyboardInterrupt):
        run_study(specs, tmp_path, rig)
    assert rig.calls == ["f1.5_a25", "f1.5_a35", "f2_a25"]
    record = read_json(tmp_path / "study.json")
    assert record["trials"]["f1.5_a35"]["status"] == "ok" and record["trials"]["f2_a25"]["status"] == "interrupted"
    assert read_json(tmp_path / "f1.5_a25" / "trial.json")["status"] == "ok"  # finished trials are kept

    rig = ModelRig(params, params)
    lines: list[str] = []
    result = run_study(specs, tmp_path, rig, log=lines.append)
    assert rig.calls == ["f2_a25", "f2_a35"]
    assert [t.kept for t in result.trials] == [True, True, False, False]
    assert len(result.ok) == 4 and not result.failed
    assert "f1.5_a25: kept from an earlier session (ok, v_ss" in lines[0]
    record = read_json(tmp_path / "study.json")
    assert [s["ran"] for s in record["sessions"]] == [2, 2] and record["sessions"][1]["kept"] == 2
    assert all(record["trials"][t.spec.trial_id]["elapsed_s"] >= 0 for t in result.trials)

    rig = ModelRig(params, params)
    assert len(run_study(specs, tmp_path, rig).kept) == 4 and rig.calls == []


def test_a_failed_trial_is_recorded_and_the_others_complete(tmp_path, specs, params):
    rig = ModelRig(params, params, fail={"f1.5_a35"})
    result = run_study(specs, tmp_path, rig)
    assert rig.calls == [s.trial_id for s in specs]
    assert [t.spec.trial_id for t in result.failed] == ["f1.5_a35"]
    assert len(result.ok) == 3
    trial = read_json(tmp_path / "f1.5_a35" / "trial.json")
    assert trial["status"] == "failed" and trial["reason"] == "calibrating the drive: end stop not found"
    assert read_json(tmp_path / "study.json")["trials"]["f1.5_a35"]["reason"] == trial["reason"]

    kept = ModelRig(params, params)
    result = run_study(specs, tmp_path, kept, retry_failed=False)
    assert kept.calls == [] and len(result.failed) == 1
    retry = ModelRig(params, params)
    result = run_study(specs, tmp_path, retry)
    assert retry.calls == ["f1.5_a35"] and not result.failed


def test_a_runner_exception_is_recorded_not_raised(tmp_path, specs, params):
    rig = ModelRig(params, params, crash={"f1.5_a25"})
    result = run_study(specs, tmp_path, rig)
    assert len(rig.calls) == 4 and len(result.ok) == 3
    trial = read_json(tmp_path / "f1.5_a25" / "trial.json")
    assert trial["status"] == "failed" and trial["reason"] == "RuntimeError: serial link dropped"
    assert "Traceback" in trial["traceback"] and trial["freq_hz"] == 1.5 and trial["trial_id"] == "f1.5_a25"


def test_a_user_mistake_from_the_runner_stops_the_study(tmp_path, specs, params):
    rig = ModelRig(params, params, mistake={"f1.5_a35"})
    with pytest.raises(ParameterError):
        run_study(specs, tmp_path, rig)
    assert rig.calls == ["f1.5_a25", "f1.5_a35"]
    assert read_json(tmp_path / "study.json")["trials"]["f1.5_a35"]["status"] == "interrupted"


def test_a_changed_grid_on_resume_is_refused(tmp_path, specs, params):
    run_study(specs[:1], tmp_path, ModelRig(params, params))
    rig = ModelRig(params, params)
    with pytest.raises(
        StudyMismatchError,
        match=r"started with --freqs 1.5 --amps-deg 25 --duration 45 --beta 0, "
        r"not --freqs 1.5 2 --amps-deg 25 35",
    ):
        run_study(specs, tmp_path, rig)
    with pytest.raises(StudyMismatchError, match="--duration 30"):
        check_resume(tmp_path, study_specs((1.5,), (25,), duration_s=30.0))
    assert rig.calls == []
    assert check_resume(tmp_path, study_specs((1.5,), (25,)))["specs"][0]["trial_id"] == "f1.5_a25"


def test_json_is_written_atomically(tmp_path):
    path = tmp_path / "trial.json"
    write_json(path, {"v_ss_m_s": float("nan"), "steady": np.bool_(True), "x": np.float32(0.5)})
    assert json.loads(path.read_text()) == {"v_ss_m_s": None, "steady": True, "x": 0.5}
    with pytest.raises(TypeError):
        write_json(path, {"bad": object()})
    assert json.loads(path.read_text())["steady"] is True
    assert os.listdir(tmp_path) == ["trial.json"]


def test_the_report_holds_the_table_the_heatmaps_and_the_figures_that_exist(tmp_path, specs, params):
    rig = ModelRig(params.replace(c1=0.6), params, fail={"f2_a25"}, short={"f2_a35"}, odometry_gain=0.98)
    result = run_study(specs, tmp_path, rig, rig={"rig": "virtual"}, params=params)
    report = write_report(result)
    md, page = report.markdown.read_text(), report.html.read_text()
    assert report.heatmaps == tmp_path / "heatmaps.png" and report.heatmaps.read_bytes()[:8] == PNG_MAGIC
    for trial in result.trials:
        assert f"| [{trial.spec.trial_id}](#" in md
        assert f'<a href="#t-{trial.spec.trial_id.replace(".", "_")}">{trial.spec.trial_id}</a>' in page
    assert "failed: calibrating the drive: end stop not found" in md and "end stop not found" in page
    assert "truth (m/s)" in md and "-2.00 %" in md  # odometry against the virtual rig's truth
    assert "(short)" in md and "virtual (the emulated landfish)" in md
    sources = re.findall(r'src="([^"]+)"', page)
    assert "heatmaps.png" in sources and "f1.5_a25/trajectory.png" in sources
    assert not any("phi.png" in s for s in sources) and "phi.png" not in md
    assert all((tmp_path / s).is_file() for s in sources)
    assert set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)) == set(sources)
    assert page.startswith("<!doctype html>") and "<style>" in page and "http" not in page  # self-contained

    again = write_report(tmp_path)  # from the folder alone: the params recorded in study.json
    assert again.markdown.read_text() == md.replace(result.record["updated_at"], load_study(tmp_path).record["updated_at"])


def test_study_heatmaps_put_model_and_trials_on_one_scale(tmp_path):
    v_model = np.array([[0.1, 0.2], [0.3, 0.4]])
    v_trial = np.array([[0.05, np.nan], [0.25, 0.5]])
    notes = np.array([["", "failed"], ["phi short", ""]], dtype=object)
    out = plots.study_heatmaps_figure(
        tmp_path / "h.png",
        [1.5, 2.0],
        [25.0, 35.0],
        v_model,
        np.ones((2, 2), bool),
        v_trial,
        np.array([[True, False], [True, True]]),
        trial_notes=notes,
    )
    assert out.read_bytes()[:8] == PNG_MAGIC and plt.get_fignums() == []
    fig, ax = plt.subplots()
    plots.draw_heatmap(
        ax, [1.5, 2.0], [25.0, 35.0], v_trial, np.ones((2, 2), bool), vmin=0.0, vmax=1.0, notes=notes, colorbar=False
    )
    texts = {(round(t.get_position()[0]), round(t.get_position()[1])): t.get_text() for t in ax.texts}
    assert texts[(1, 0)] == "failed" and texts[(0, 1)] == "0.250\nphi short" and texts[(0, 0)] == "0.050"
    assert ax.collections[0].get_clim() == (0.0, 1.0) and len(fig.axes) == 1
    plt.close(fig)


def test_landfish_study_runs_resumes_and_prints_json(tmp_path, params, capsys, monkeypatch):
    from host.cli import study as cli_study

    rig = ModelRig(params, params, fail={"f2_a35"})
    monkeypatch.setattr(cli_study, "_trial_runner", lambda args, workers: rig)
    out = tmp_path / "study"
    argv = [
        "study",
        "--rig",
        "virtual",
        "--workers",
        "1",
        "--freqs",
        "1.5",
        "2",
        "--amps-deg",
        "25,35",
        "--out",
        str(out),
        "--json",
    ]
    assert main(argv) == 3  # the study ran to its end, a trial failed
    summary = json.loads(capsys.readouterr().out)
    assert {k: summary[k] for k in ("trials", "ok", "failed", "kept", "ran")} == {
        "trials": 4,
        "ok": 3,
        "failed": 1,
        "kept": 0,
        "ran": 4,
    }
    assert summary["failed_trials"] == [
        {"trial_id": "f2_a35", "reason": "calibrating the drive: end stop not found", "codes": ["trial_failed"]}
    ]
    assert summary["doubtful"] == 0 and summary["doubtful_trials"] == []
    assert Path(summary["report"]).is_file() and Path(summary["report_md"]).is_file()
    assert read_json(out / "study.json")["rig"] == {"rig": "virtual"}

    rig.fail.clear()
    assert main(argv[:-1]) == 0
    text = capsys.readouterr().out
    assert rig.calls[4:] == ["f2_a35"]
    assert "f1.5_a25: kept from an earlier session" in text and "4 trials: 4 ok, 0 doubtful, 0 failed (3 kept" in text
    assert f"report: {out / 'report.html'}" in text

    assert main(argv[:6] + ["2.5", "--amps-deg", "25,35", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds another study" in err[0]
    assert len(rig.calls) == 5


def test_landfish_study_help_and_a_bad_grid(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    shown = subprocess.run(LANDFISH + ["study", "--help"], capture_output=True, text=True, env=env, timeout=120)
    assert shown.returncode == 0 and "--no-retry-failed" in shown.stdout and "--drive-port" in shown.stdout
    for args, code, message in (
        (["--freqs", "1", "x"], 2, "expected numbers"),
        (["--freqs", "0"], 1, "frequency must be > 0 Hz"),
    ):
        result = subprocess.run(
            LANDFISH + ["study", "--rig", "virtual", *args, "--out", str(tmp_path / "never")],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        lines = result.stderr.strip().splitlines()
        assert result.returncode == code and len(lines) == 1 and message in lines[0], result.stderr
        assert "Traceback" not in result.stderr and not (tmp_path / "never").exists()


def test_trials_run_in_parallel_worker_processes_and_are_all_recorded(tmp_path, specs, params):
    rig = ModelRig(params, params, fail={"f2_a35"}, crash={"f1.5_a35"})  # picklable: it runs in the workers
    lines: list[str] = []
    result = run_study(specs, tmp_path, rig, workers=2, log=lines.append)
    assert rig.calls == []  # every trial ran in a worker, not here
    status = {t.spec.trial_id: t.status for t in result.trials}
    assert status == {"f1.5_a25": "ok", "f1.5_a35": "failed", "f2_a25": "ok", "f2_a35": "failed"}
    crashed = read_json(tmp_path / "f1.5_a35" / "trial.json")
    assert "serial link dropped" in crashed["reason"] and "RuntimeError" in crashed["traceback"]
    record = read_json(tmp_path / "study.json")
    assert all(record["trials"][tid]["status"] == st for tid, st in status.items())
    assert len(lines) == 4
    resumed = ModelRig(params, params)
    run_study(specs, tmp_path, resumed, workers=2)  # only the two failed ones run again
    assert len(read_json(tmp_path / "study.json")["sessions"]) == 2
    assert all(t.status == "ok" for t in load_study(tmp_path).trials)


def test_a_doubtful_trial_is_counted_apart_kept_on_resume_and_left_out_of_the_agreement(tmp_path, specs, params):
    rig = ModelRig(params, params, fail={"f2_a25"}, doubt={"f2_a35"})
    lines: list[str] = []
    result = run_study(specs, tmp_path, rig, log=lines.append)
    assert [t.status for t in result.trials] == ["ok", "ok", "failed", "doubtful"]
    doubtful = read_json(tmp_path / "f2_a35" / "trial.json")
    assert [r["code"] for r in doubtful["reasons"]] == ["phi_amplitude_implausible"]
    assert doubtful["reason"] == doubtful["reasons"][0]["detail"] and doubtful["warnings"] == [doubtful["reason"]]
    assert read_json(tmp_path / "study.json")["trials"]["f2_a35"]["status"] == "doubtful"
    assert "f2_a35: DOUBTFUL (phi_amplitude_implausible), v_ss" in lines[3]
    assert lines[4].startswith("f2_a35: doubtful: the joint read an amplitude of 11.7 deg")
    summary = result.as_dict()
    assert (summary["ok"], summary["doubtful"], summary["failed"]) == (2, 1, 1)
    assert summary["doubtful_trials"] == [
        {"trial_id": "f2_a35", "reason": doubtful["reason"], "codes": ["phi_amplitude_implausible"]}
    ]
    assert "phi_amplitude_implausible" in (tmp_path / "study.csv").read_text()

    md = write_report(result).markdown.read_text()
    assert "**Trials:** 4: 2 ok, 1 doubtful, 1 failed" in md
    assert "over 2 ok trials (the 2 doubtful or failed left out)" in md
    rows = [line for line in md.splitlines() if line.startswith("| [")]
    assert [row.rstrip(" |").rsplit("| ", 1)[1] for row in rows] == ["ok ✓", "ok ✓", "failed ✗", "doubtful ?"]
    details = md[md.index("Status details:") :].splitlines()
    assert details[2] == "- **f2_a25** failed: calibrating the drive: end stop not found [trial_failed]"
    assert details[3].startswith("- **f2_a35** doubtful: the joint read an amplitude")
    assert details[3].endswith("[phi_amplitude_implausible]")
    page = (tmp_path / "report.html").read_text()
    assert '<tr class="doubtful">' in page and '<ul class="status-details">' in page and "<td>doubtful ?</td>" in page

    kept = ModelRig(params, params)
    again = run_study(specs, tmp_path, kept, retry_failed=False)
    assert kept.calls == [] and again.trials[3].status == "doubtful" and again.trials[3].kept
    retried = ModelRig(params, params)
    again = run_study(specs, tmp_path, retried, retry_failed=False, retry_doubtful=True)
    assert retried.calls == ["f2_a35"] and [t.status for t in again.trials] == ["ok", "ok", "failed", "ok"]
    last = ModelRig(params, params)
    assert [t.status for t in run_study(specs, tmp_path, last).trials] == ["ok"] * 4 and last.calls == ["f2_a25"]


def test_landfish_study_exits_4_when_trials_are_doubtful_and_none_failed(tmp_path, params, capsys, monkeypatch):
    from host.cli import study as cli_study

    rig = ModelRig(params, params, doubt={"f2_a35"})
    monkeypatch.setattr(cli_study, "_trial_runner", lambda args, workers: rig)
    argv = [
        "study",
        "--rig",
        "virtual",
        "--workers",
        "1",
        "--freqs",
        "1.5",
        "2",
        "--amps-deg",
        "25,35",
        "--out",
        str(tmp_path / "study"),
    ]
    assert main(argv) == 4
    assert "4 trials: 3 ok, 1 doubtful, 0 failed" in capsys.readouterr().out
    rig.fail.add("f1.5_a25")
    assert main(argv + ["--no-retry-failed"]) == 4  # all kept: still doubtful
    capsys.readouterr()


def test_landfish_fit_uses_only_ok_trials(tmp_path, specs, params):
    from host.study_fit import study_fit_trials

    run_study(specs, tmp_path, ModelRig(params, params, doubt={"f1.5_a35"}, fail={"f2_a25"}))
    used, left = study_fit_trials(tmp_path, params)
    rules = {x.trial_id: (x.rule, x.reason.split(":")[0]) for x in left}
    assert rules["f1.5_a35"] == ("status", "doubtful") and rules["f2_a25"] == ("status", "failed")
    assert rules["f1.5_a25"][0] == rules["f2_a35"][0] == "log"  # ok: past the status rule (the fake rig wrote no log)
    assert used == []


def test_a_kept_trial_from_before_the_status_model_is_judged_again(tmp_path, specs, params):
    run_study(specs, tmp_path, ModelRig(params, params))
    old = tmp_path / "f1.5_a35" / "trial.json"  # as host.trial wrote it before: ok, with a warning
    record = {k: v for k, v in read_json(old).items() if k not in ("reasons", "status_checks")}
    write_json(old, dict(record, status="ok", warnings=["the log is missing 3,522 records (the logger overran)"]))
    lines: list[str] = []
    rig = ModelRig(params, params)
    result = run_study(specs, tmp_path, rig, log=lines.append)
    assert rig.calls == [] and result.trials[1].status == "doubtful"
    assert read_json(old)["reasons"][0]["code"] == "warning"
    assert "f1.5_a35: judged again by today's status checks: doubtful" in lines


def test_the_report_shows_decode_mode_stop_margin_and_motor_limit_when_trials_have_them(tmp_path, specs, params):
    extra = {
        "f2_a35": {
            "motor_limit": {"limited": True, "reach_amp_deg": 31.5},
            "wheels": {"decode_mode": "2x"},
            "truth": {"v_ss_m_s": 1.0, "stop_margin_deg": 3.25},
        },
        "f2_a25": {"motor_limit": {"limited": False, "reach_amp_deg": 25.0}},
    }
    rig = ModelRig(params, params, extra=extra)
    md = write_report(run_study(specs, tmp_path, rig)).markdown.read_text()
    header = next(line for line in md.splitlines() if line.startswith("| trial"))
    assert "| nearest stop (deg) | motor limit | wheel decode | steady | status |" in header
    rows = {line.split("]")[0][3:]: line for line in md.splitlines() if line.startswith("| [")}
    assert "| 3.2 | limited, reaches 31.5 | 2x |" in rows["f2_a35"]
    assert "| – | no | – |" in rows["f2_a25"] and "| – | – | – |" in rows["f1.5_a25"]
    plain = write_report(run_study(specs, tmp_path / "plain", ModelRig(params, params))).markdown.read_text()
    assert "motor limit" not in plain and "wheel decode" not in plain and "nearest stop" not in plain


def test_the_report_lists_each_trial_s_run_digest(tmp_path, specs, params):
    digest = "ab" * 32
    rig = ModelRig(params, params, extra={"f2_a35": {"digest": digest}})
    report = write_report(run_study(specs, tmp_path, rig))
    md, page = report.markdown.read_text(), report.html.read_text()
    assert f"- **f2_a35** `{digest}`" in md and f"<code>{digest}</code>" in page
    assert md.count("`" + "ab" * 32 + "`") == 1  # the trials without a digest are not listed
