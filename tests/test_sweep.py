"""Sweeps: the same numbers inline, on local workers and on a dask.distributed cluster."""

import csv

import pytest

from hil_sim.errors import InputError
from hil_sim.model.sweep import SweepSpec, run_sweep, run_trial
from host.cli import main


def test_parallel_sweep_equals_serial_trials(params):
    spec = SweepSpec(params, duration_s=20.0, window_s=(5.0, 15.0))
    rows = run_sweep(spec, [1.0, 2.0], [10.0, 30.0], workers=2, progress=False)
    assert [(r.freq_hz, r.amp_deg) for r in rows] == [(1.0, 10.0), (1.0, 30.0), (2.0, 10.0), (2.0, 30.0)]
    for row in rows:
        assert row == run_trial(spec, row.freq_hz, row.amp_deg)


def test_bad_grids_are_refused_before_any_work(params):
    spec = SweepSpec(params)
    with pytest.raises(InputError, match="empty grid"):
        run_sweep(spec, [], [20.0])
    with pytest.raises(InputError, match="frequency"):
        run_sweep(spec, [-1.0], [20.0])
    with pytest.raises(InputError, match="shorter than one period"):
        run_sweep(SweepSpec(params, window_s=(15.0, 15.5)), [1.0], [20.0])


@pytest.mark.slow
def test_sweep_on_a_local_dask_cluster_matches_local(params, tmp_path):
    import distributed  # the dask extra, installed by `make test`

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "grid.csv"
        assert (
            main(
                [
                    "sweep",
                    "--freqs",
                    "1,2",
                    "--amps-deg",
                    "15,35",
                    "--duration",
                    "20",
                    "--window",
                    "5",
                    "15",
                    "--scheduler",
                    cluster.scheduler_address,
                    "--out",
                    str(out),
                ]
            )
            == 0
        )
    with open(out) as handle:
        rows = list(csv.DictReader(handle))
    spec = SweepSpec(params, duration_s=20.0, window_s=(5.0, 15.0))
    assert len(rows) == 4
    for row in rows:
        expected = run_trial(spec, float(row["freq_hz"]), float(row["amp_deg"]))
        assert float(row["v_ss_m_s"]) == expected.v_ss_m_s


def test_unreachable_scheduler_is_one_clear_error(params, capsys, tmp_path):
    code = main(
        ["sweep", "--freqs", "1", "--amps-deg", "15", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "g.csv")]
    )
    assert code != 0
    assert "cannot reach the dask scheduler" in capsys.readouterr().err
