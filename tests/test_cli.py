"""The landfish command as a user runs it: outputs, --json, and one-line errors with a non-zero exit."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from host.cli import main

LANDFISH = [str(Path(sys.executable).with_name("landfish"))]


def run(args, cwd=None):
    """The installed console script, as a user would call it."""
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(LANDFISH + args, capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def test_simulate_writes_the_trajectory_and_prints_json(tmp_path):
    out, plot = tmp_path / "run" / "traj.csv", tmp_path / "run" / "fig.png"
    result = run(["simulate", "--freq", "1.5", "--amp-deg", "25", "--out", str(out), "--plot", str(plot), "--json"])
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["steady"] is True and 0.35 < summary["v_ss_m_s"] < 0.45
    assert summary["n_periods"] == 30 and summary["window_s"] == [15.0, 35.0]
    with open(out) as handle:
        rows = list(csv.DictReader(handle))
    assert {"t", "x", "y", "theta", "phi", "u", "x2", "y2"} <= set(rows[0])
    assert len(rows) == 45 * 200 + 1
    assert float(rows[0]["x"]) == 0.0 and float(rows[0]["u"]) == 0.0 and float(rows[-1]["t"]) == 45.0
    assert plot.stat().st_size > 10_000


def test_simulate_from_a_phi_csv(tmp_path):
    phi = tmp_path / "phi.csv"
    phi.write_text(
        "t,phi\n"
        + "".join(f"{i / 100},{0.4 * __import__('math').sin(2 * 3.141592653589793 * 2 * i / 100)}\n" for i in range(0, 2001))
    )
    out = tmp_path / "traj.csv"
    assert main(["simulate", "--phi-csv", str(phi), "--freq", "2", "--window", "5", "15", "--out", str(out)]) == 0
    assert out.exists()


def test_sweep_writes_the_papers_15_trials_and_heatmap(tmp_path):
    out, plot = tmp_path / "grid.csv", tmp_path / "heat.png"
    result = run(["sweep", "--out", str(out), "--plot", str(plot), "--workers", "2"])
    assert result.returncode == 0, result.stderr
    with open(out) as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert reader.fieldnames[:4] == ["freq_hz", "amp_deg", "v_ss_m_s", "steady"]
    assert [(float(r["freq_hz"]), float(r["amp_deg"])) for r in rows] == [
        (f, a) for f in (1.0, 1.5, 2.0) for a in (15.0, 20.0, 25.0, 30.0, 35.0)
    ]
    speeds = {(float(r["freq_hz"]), float(r["amp_deg"])): float(r["v_ss_m_s"]) for r in rows}
    # faster with both frequency and amplitude, as the paper's Fig. 7a
    assert speeds[(2.0, 35.0)] > speeds[(1.5, 35.0)] > speeds[(1.0, 35.0)] > speeds[(1.0, 15.0)]
    assert all(r["steady"] == "true" for r in rows)
    assert plot.stat().st_size > 10_000
    assert "15 trials, 0 not steady" in result.stdout


def test_params_json_lists_every_parameter():
    result = run(["params", "--set", "c1=0.5", "--json"])
    assert result.returncode == 0
    assert json.loads(result.stdout)["c1"] == 0.5


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--freq", "1", "--amp-deg", "20", "--set", "mass=3"], "unknown parameter 'mass'"),
        (["simulate", "--freq", "1", "--amp-deg", "20", "--set", "m1=-2"], "'m1' in --set must be > 0"),
        (["simulate", "--freq", "1", "--amp-deg", "20", "--set", "c1=fast"], "'fast' is not a number"),
        (["sweep", "--freqs", ""], "empty grid"),
        (["sweep", "--window", "15", "60"], "does not fit in a 45 s run"),
        (["simulate", "--freq", "1", "--amp-deg", "20", "--duration", "20"], "does not fit in the run"),
        (["simulate", "--freq", "1", "--amp-deg", "95"], "below 90 deg"),
        (["simulate", "--freq", "1", "--amp-deg", "20", "--params", "/nonexistent/rig.toml"], "parameter file not found"),
        (["sweep", "--freqs", "1,x"], "comma-separated numbers"),
        (["simulate", "--amp-deg", "20"], "--freq"),
    ],
)
def test_user_mistakes_give_one_line_and_a_nonzero_exit(tmp_path, args, message):
    out = tmp_path / "out.csv"
    result = run(args + ["--out", str(out)])
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not out.exists()


def test_unwritable_output_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run(["simulate", "--freq", "1", "--amp-deg", "20", "--out", str(blocker / "x.csv")])
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
