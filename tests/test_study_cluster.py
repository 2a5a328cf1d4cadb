"""The study on a dask.distributed cluster (`landfish study --scheduler`): a LocalCluster of two worker processes
runs the trials, with the same statuses as a local run, resumably; the firmware ELFs travel in the task."""

from __future__ import annotations

import json
from pathlib import Path

import distributed  # the dask extra, installed by `make test`
import pytest
from test_study import ModelRig

from hil_sim.errors import LandfishError, ParameterError
from host.board_session import VirtualRig
from host.cli import main
from host.study import load_study, read_json, run_study, study_specs
from host.study_cluster import ShippedFirmware, ShippedVirtualBoards, remote_trial, unpack

FREQS, AMPS = (1.5, 2.0), (25.0, 35.0)


class TaggedRig(ModelRig):
    """ModelRig that writes which session ran each trial into its record (the study keeps the runner's fields)."""

    def __init__(self, tag: str, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.tag = tag

    def __call__(self, spec, folder: Path) -> dict:
        result = super().__call__(spec, folder)
        result["ran_in"] = self.tag
        (folder / "note.txt").write_text(f"{spec.trial_id} {self.tag}\n")
        return result


class ProfilerProbe(ModelRig):
    """ModelRig that records whether its worker's statistical profiler is running."""

    def __call__(self, spec, folder: Path) -> dict:
        result = super().__call__(spec, folder)
        result["profiler_running"] = distributed.get_worker().periodic_callbacks["profile"].is_running()
        return result


def _profilers_running(dask_worker=None) -> bool:
    return dask_worker.periodic_callbacks["profile"].is_running()


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


def _status(result) -> dict[str, tuple]:
    return {t.spec.trial_id: (t.status, t.record.get("v_ss_m_s"), [r["code"] for r in t.reasons]) for t in result.trials}


@pytest.mark.slow
def test_a_study_on_a_local_cluster_equals_the_local_run(cluster, tmp_path, params):
    specs = study_specs(FREQS, AMPS)
    faults = dict(fail={"f2_a25"}, doubt={"f1.5_a35"}, crash={"f2_a35"})
    local = run_study(specs, tmp_path / "local", TaggedRig("local", params, params, **faults))
    lines: list[str] = []
    rig = TaggedRig("cluster", params, params, **faults)
    remote = run_study(specs, tmp_path / "cluster", rig, scheduler=cluster.scheduler_address, log=lines.append)
    assert rig.calls == []  # every trial ran on a worker
    assert _status(remote) == _status(local)
    assert [t.status for t in remote.trials] == ["ok", "doubtful", "failed", "failed"]
    assert "serial link dropped" in remote.trials[3].reason and "RuntimeError" in remote.trials[3].record["traceback"]
    folder = tmp_path / "cluster" / "f1.5_a25"  # the worker's files, written into the study folder
    assert (folder / "note.txt").read_text() == "f1.5_a25 cluster\n" and (folder / "trajectory.png").is_file()
    assert read_json(folder / "trial.json")["ran_in"] == "cluster"
    record = read_json(tmp_path / "cluster" / "study.json")
    assert {tid: e["status"] for tid, e in record["trials"].items()} == {t.spec.trial_id: t.status for t in remote.trials}
    assert len(lines) >= 4 and (tmp_path / "cluster" / "study.csv").is_file()


@pytest.mark.slow
def test_a_cluster_study_resumes_keeping_finished_trials(cluster, tmp_path, params):
    specs = study_specs(FREQS, AMPS)
    address = cluster.scheduler_address
    first = run_study(specs, tmp_path, TaggedRig("first", params, params, fail={"f1.5_a35", "f2_a35"}), scheduler=address)
    assert [t.status for t in first.trials] == ["ok", "failed", "ok", "failed"]
    second = run_study(specs, tmp_path, TaggedRig("second", params, params), scheduler=address)
    assert [t.status for t in second.trials] == ["ok"] * 4 and [t.kept for t in second.trials] == [True, False, True, False]
    assert [t.record["ran_in"] for t in second.trials] == ["first", "second", "first", "second"]

    # a user's mistake on a worker stops the study; whatever finished is kept, the rest runs on the next resume
    out = tmp_path / "stopped"
    with pytest.raises(ParameterError):
        run_study(specs, out, TaggedRig("first", params, params, mistake={"f2_a35"}), scheduler=address)
    finished = {t.spec.trial_id for t in load_study(out).trials if t.status == "ok"}
    assert "f2_a35" not in finished
    assert read_json(out / "study.json")["trials"]["f2_a35"]["status"] == "interrupted"
    resumed = run_study(specs, out, TaggedRig("second", params, params), scheduler=address)
    assert all(t.status == "ok" for t in resumed.trials)
    assert {t.spec.trial_id for t in resumed.trials if t.record["ran_in"] == "first"} == finished
    assert read_json(out / "study.json")["sessions"][1]["kept"] == len(finished)


@pytest.mark.slow
def test_landfish_study_scheduler_option(cluster, tmp_path, params, capsys, monkeypatch):
    from host.cli import study as cli_study

    rig = TaggedRig("cli", params, params, doubt={"f2_a35"})
    monkeypatch.setattr(cli_study, "_trial_runner", lambda args, workers: rig)
    argv = [
        "study",
        "--rig",
        "virtual",
        "--freqs",
        "1.5",
        "2",
        "--amps-deg",
        "25,35",
        "--out",
        str(tmp_path / "s"),
        "--scheduler",
        cluster.scheduler_address,
        "--json",
    ]
    assert main(argv) == 4
    summary = json.loads(capsys.readouterr().out)
    assert (summary["ok"], summary["doubtful"], summary["failed"]) == (3, 1, 0) and rig.calls == []
    assert read_json(tmp_path / "s" / "study.json")["rig"]["scheduler"] == cluster.scheduler_address


@pytest.mark.slow
def test_the_workers_profilers_are_off_while_the_study_runs_and_on_again_after(cluster, tmp_path, params):
    with distributed.Client(cluster) as client:
        assert all(client.run(_profilers_running).values())
        result = run_study(
            study_specs((1.5,), (25.0, 35.0)), tmp_path, ProfilerProbe(params, params), scheduler=cluster.scheduler_address
        )
        assert [t.record["profiler_running"] for t in result.trials] == [False, False]
        assert all(client.run(_profilers_running).values())


def test_the_scheduler_option_is_refused_where_it_cannot_work(tmp_path, capsys):
    base = ["study", "--freqs", "1.5", "--amps-deg", "25", "--out", str(tmp_path / "s"), "--scheduler", "tcp://x:1"]
    assert main(base + ["--drive-port", "/dev/null", "--logger-port", "/dev/null"]) == 1
    assert "--scheduler needs --rig virtual" in capsys.readouterr().err
    assert main(base + ["--rig", "virtual", "--workers", "2"]) == 1
    assert "not both" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_an_unreachable_scheduler_is_one_clear_error(tmp_path, params, capsys):
    specs = study_specs((1.5,), (25.0,))
    assert (
        main(
            [
                "study",
                "--rig",
                "virtual",
                "--freqs",
                "1.5",
                "--amps-deg",
                "25",
                "--out",
                str(tmp_path / "s"),
                "--scheduler",
                "tcp://127.0.0.1:9",
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the dask scheduler" in err[0]
    assert not (tmp_path / "s").exists()  # nothing started
    with pytest.raises(LandfishError, match="cannot reach the dask scheduler"):
        run_study(specs, tmp_path / "s", ModelRig(params, params), scheduler="tcp://127.0.0.1:9")


def test_the_firmware_travels_as_bytes_and_lands_in_a_worker_local_folder(tmp_path, params, monkeypatch):
    firmware = ShippedFirmware(b"drive-elf-bytes", b"logger-elf-bytes")
    drive, logger = firmware.paths(tmp_path)
    assert drive.read_bytes() == b"drive-elf-bytes" and logger.read_bytes() == b"logger-elf-bytes"
    assert drive.parent == tmp_path / "landfish-firmware" / firmware.digest
    assert firmware.paths(tmp_path) == (drive, logger)  # written once, found again
    other = ShippedFirmware(b"other", b"logger-elf-bytes")
    assert other.paths(tmp_path)[0] != drive and drive.read_bytes() == b"drive-elf-bytes"

    import host.board_session

    seen = {}
    monkeypatch.setattr(
        host.board_session,
        "robot_on_rig",
        lambda virtual, p, drive_elf, logger_elf: (
            seen.update(sets=dict(virtual.sets), drive=Path(drive_elf).read_bytes(), logger=Path(logger_elf).read_bytes())
            or "boards"
        ),
    )
    import pickle

    connect = pickle.loads(pickle.dumps(ShippedVirtualBoards(VirtualRig({"imu_seed": 3}), params, firmware)))
    assert connect() == "boards"
    assert seen == {"sets": {"imu_seed": 3}, "drive": b"drive-elf-bytes", "logger": b"logger-elf-bytes"}


def test_a_remote_trials_files_come_back_and_only_plain_names_are_written(tmp_path, params):
    spec = study_specs((1.5,), (25.0,))[0]
    outcome, files, elapsed = remote_trial(TaggedRig("w", params, params), spec)
    assert outcome["status"] == "ok" and elapsed >= 0
    assert set(files) == {"trial.json", "trajectory.png", "note.txt"}
    unpack(tmp_path / "t", files)
    assert (tmp_path / "t" / "note.txt").read_bytes() == files["note.txt"]
    with pytest.raises(LandfishError, match="not a plain name"):
        unpack(tmp_path / "t", {"../escape.txt": b"x"})
    assert not (tmp_path / "escape.txt").exists()


@pytest.mark.emu
@pytest.mark.slow
def test_virtual_trials_on_a_cluster_run_the_firmware_they_are_given(tmp_path, params):
    from host.trial import TrialRunner

    specs = study_specs((1.0,), (15.0, 20.0), duration_s=3.0)
    runner = TrialRunner(ShippedVirtualBoards(VirtualRig(), params, ShippedFirmware.from_checkout()), params, (0.5, 2.5))
    local = run_study(specs, tmp_path / "local", runner)
    # The workers cannot find this checkout's ELFs: they run the ones that came with the task.
    nowhere = {
        "LANDFISH_DRIVE_ELF": str(tmp_path / "no" / "drive.elf"),
        "LANDFISH_LOGGER_ELF": str(tmp_path / "no" / "logger.elf"),
    }
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, env=nowhere
    ) as cluster:
        remote = run_study(specs, tmp_path / "cluster", runner, scheduler=cluster.scheduler_address)
    assert [t.status for t in local.trials] == ["ok", "ok"], [t.reason for t in local.trials]
    assert [t.status for t in remote.trials] == [t.status for t in local.trials], [t.reason for t in remote.trials]
    for near, far in zip(local.trials, remote.trials):  # the virtual clock: the same bytes wherever they ran
        assert far.record["digest"] == near.record["digest"] and far.record["v_ss_m_s"] == near.record["v_ss_m_s"]
        assert far.record["log_verified"] and (far.folder / far.record["log"]).is_file()
        assert (far.folder / "truth.npz").is_file() and set(far.record["figures"]) <= {p.name for p in far.folder.iterdir()}
