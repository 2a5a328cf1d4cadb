"""Sweep speed and accuracy: `landfish sweep` against plain SciPy solve_ivp (RK45, rtol 1e-9) on a hand-written NumPy RHS.

Prints, in one run: the baseline's time per 45 s trial, the project's time per trial inside
`landfish sweep` on an N x N grid (whole command, wall clock, all cores), their ratio, and the worst
relative v_ss difference at the baseline's sample points. Targets (issue 2): 100 x 100 grid in at
most 60 s on 2 cores, at least 150x per trial, every v_ss within 0.5 % of the baseline.

    .venv/bin/python benchmarks/bench_sweep.py [--grid 100] [--baseline-trials 6]
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from hil_sim.model.phi_input import SinePhi
from hil_sim.model.reference_rhs import imposed_derivatives
from hil_sim.model.steady_state import steady_state_velocity
from hil_sim.params import load_params

DURATION_S = 45.0
WINDOW_S = (15.0, 35.0)


def baseline_trial(params, freq_hz: float, amp_deg: float) -> tuple[float, float]:
    """(v_ss, seconds) for one trial with solve_ivp RK45 at rtol 1e-9 on the hand-written NumPy RHS."""
    phi = SinePhi(math.radians(amp_deg), freq_hz)
    t_eval = np.arange(int(DURATION_S * 200) + 1) / 200.0
    start = time.perf_counter()
    sol = solve_ivp(
        imposed_derivatives,
        (0.0, DURATION_S),
        [0.0, 0.0, 0.0, 0.0],
        method="RK45",
        rtol=1e-9,
        atol=1e-12,
        t_eval=t_eval,
        args=(phi, params),
    )
    elapsed = time.perf_counter() - start
    xdot = sol.y[3] * np.cos(sol.y[2])
    return steady_state_velocity(sol.t, sol.y[0], phi.period_s, WINDOW_S, xdot_m_s=xdot).v_ss_m_s, elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=100, help="N for an N x N frequency x amplitude grid")
    parser.add_argument("--baseline-trials", type=int, default=6, help="grid points also run with the baseline")
    args = parser.parse_args()
    params = load_params()
    freqs = np.round(np.linspace(1.0, 2.0, args.grid), 10)
    amps = np.round(np.linspace(15.0, 35.0, args.grid), 10)

    # Baseline sample: the grid's corners first (the extremes of speed and frequency), then spread points.
    rng = np.random.default_rng(0)
    sample = [(freqs[0], amps[0]), (freqs[-1], amps[-1]), (freqs[0], amps[-1]), (freqs[-1], amps[0])]
    while len(sample) < args.baseline_trials:
        sample.append((freqs[rng.integers(args.grid)], amps[rng.integers(args.grid)]))
    sample = sample[: args.baseline_trials]
    baseline = {(f, a): baseline_trial(params, f, a) for f, a in sample}
    base_per_trial = sum(s for _, s in baseline.values()) / len(baseline)

    landfish = Path(sys.executable).with_name("landfish")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "grid.csv"
        command = [
            str(landfish),
            "sweep",
            "--freqs",
            ",".join(map(repr, map(float, freqs))),
            "--amps-deg",
            ",".join(map(repr, map(float, amps))),
            "--out",
            str(out),
            "--json",
        ]
        start = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        sweep_s = time.perf_counter() - start
        with open(out) as handle:
            rows = {(float(r["freq_hz"]), float(r["amp_deg"])): float(r["v_ss_m_s"]) for r in csv.DictReader(handle)}
    n_trials = len(rows)
    ours_per_trial = sweep_s / n_trials
    worst = max(abs(rows[(float(f), float(a))] - v) / abs(v) for (f, a), (v, _) in baseline.items())

    print(f"machine: {os.cpu_count()} cores, {sys.version.split()[0]}")
    print(
        f"baseline  solve_ivp RK45 rtol 1e-9, NumPy RHS: {base_per_trial * 1e3:9.1f} ms per 45 s trial (mean of {len(baseline)})"
    )
    print(
        f"landfish  sweep, {args.grid}x{args.grid} = {n_trials} trials: {sweep_s:7.1f} s total, "
        f"{ours_per_trial * 1e3:6.2f} ms per trial (wall, all cores, whole command)"
    )
    print(f"ratio     baseline / landfish per trial: {base_per_trial / ours_per_trial:7.0f}x   (target >= 150x)")
    print(f"grid time {sweep_s:.1f} s for {n_trials} trials                  (target <= 60 s for 10,000)")
    cores = os.cpu_count() or 1
    print(f"per core  baseline / (landfish x {cores} cores): {base_per_trial / (ours_per_trial * cores):7.0f}x")
    print(f"accuracy  worst |v_ss - v_ss_baseline| / v_ss_baseline at {len(baseline)} points: {worst:.1e} (target <= 5e-3)")
    for (f, a), (v, s) in baseline.items():
        print(f"          {f:6.3f} Hz {a:6.2f} deg: baseline {v:.6f} m/s ({s:.2f} s), landfish {rows[(f, a)]:.6f} m/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
