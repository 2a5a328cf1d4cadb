"""Refusal before work (issue 11, part 3): every command checks its whole input before it starts anything, and says
what is wrong in one line."""

from __future__ import annotations

import pytest

from hil_sim.errors import InputError
from hil_sim.model.simulate import step_plan
from hil_sim.model.sweep import SweepSpec, run_sweep
from hil_sim.params import load_params


@pytest.mark.parametrize(
    "args, needle",
    [
        (
            ["trial", "--rig", "virtual", "--freq", "1.5", "--amp-deg", "25", "--duration", "6"],
            "does not fit in a 6 s run",
        ),  # the default window 15..35 s, a 6 s gait
        (["trial", "--rig", "virtual", "--freq", "1.5", "--amp-deg", "50"], "the drive refuses amp_deg"),
        (["study", "--rig", "virtual", "--freqs", "1", "--amps-deg", "20", "--duration", "10"], "does not fit"),
        (["trial", "--rig", "virtual", "--freq", "1.5", "--amp-deg", "25", "--rtc-epoch", "-5"], "--rtc-epoch"),
    ],
)
def test_a_trial_or_study_that_cannot_work_is_refused_before_anything_is_made(cli, tmp_path, args, needle):
    cli.refused(*args, "--out", tmp_path / "out", needle=needle, code=1)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["drive", "run", "--rig", "virtual", "--duration", "-1"], "--duration must be a positive number"),
        (["simulate", "--freq", "1", "--amp-deg", "20", "--duration", "1e9", "--out", "x.csv"], "GiB of memory"),
        (["sweep", "--freqs", "1,,2", "--out", "x.csv"], "'' is not a number"),
        (["study", "--rig", "virtual", "--freqs", "1,nan", "--out", "x"], "finite numbers"),
    ],
)
def test_impossible_sizes_durations_and_lists_are_one_line(cli, args, needle):
    cli.refused(*args, needle=needle)


@pytest.mark.parametrize(
    "rows, needle",
    [
        ("0,0,0,0\n0.01,1,1,0.1\n0.02,nan,2,0.2\n", "line 4: wheel_fl is nan"),
        ("0,0,0,0\n0.01,1,1,0.1\n0.02,x,2,0.2\n", "line 4: wheel_fl 'x' is not a number"),
        ("0,0,0,0\n0.01,1,1,0.1\n0.01,2,2,0.2\n", "line 4: t must increase"),
        ("0,0,0,0\n", "at least two rows"),
    ],
)
def test_a_csv_with_a_bad_row_is_refused_with_its_line(cli, tmp_path, rows, needle):
    path = tmp_path / "trial.csv"
    path.write_text("t,wheel_fl,wheel_fr,joint\n" + rows)
    cli.refused("analyze", path, "--out", tmp_path / "out", needle=needle, code=1)


def test_the_memory_a_simulation_needs_is_checked_first():
    params = load_params()
    step_plan(params, 1 / 1.5, 45.0, 200.0)  # the paper's trial: fine
    with pytest.raises(InputError, match=r"needs about .* GiB of memory .* up to about"):
        step_plan(params, 1 / 1.5, 1e7, 200.0)


def test_a_long_sweep_says_how_long_before_it_starts(monkeypatch):
    monkeypatch.setattr("hil_sim.model.sweep.LONG_SWEEP_S", 0.0)
    notes: list[str] = []
    rows = run_sweep(
        SweepSpec(load_params(), duration_s=10.0, window_s=(4.0, 9.0)),
        [1.0, 1.5],
        [20.0],
        workers=1,
        progress=False,
        note=notes.append,
    )
    assert len(rows) == 2 and len(notes) == 1
    assert notes[0].startswith("sweeping 2 trials on 1 worker(s): about ") and "one trial took" in notes[0]


def test_an_out_path_that_cannot_be_written_is_named_as_the_user_gave_it(cli, tmp_path):
    folder = tmp_path / "grid.csv"
    folder.mkdir()  # --out names a folder: the table cannot take its place
    line = cli.refused(
        "sweep",
        "--freqs",
        "1",
        "--amps-deg",
        "20",
        "--duration",
        "20",
        "--window",
        "5",
        "15",
        "--out",
        folder,
        needle=f"landfish: error: {folder}: Is a directory",
        code=1,
    )
    assert ".grid.csv." not in line and "::" not in line  # no temporary file's name, no empty field
    assert list(tmp_path.iterdir()) == [folder] and not list(folder.iterdir())  # and nothing left behind
