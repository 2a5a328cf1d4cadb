"""The drive at the motor's limit: per grid point, the motor limit, realized amplitude, phase lag and stop clearance.

Runs the real RedBoard ELF in lock step with the landfish load (host.drive_gait.run_gait_virtual, on the virtual
clock: emulated time only, so the figures repeat exactly) over the paper's grid, with and without asymmetric
gearmotor friction, and prints one Markdown table row per run for BENCHMARKS.md.

    .venv/bin/python benchmarks/bench_drive_limit.py [--asymmetry 0 0.6] [--load landfish] [--seconds 8]
"""

from __future__ import annotations

import argparse
import time

from hil_sim.plant.tail_drive import TailDriveParams
from hil_sim.rig.drive_rig import DriveRig
from host.drive_gait import run_gait_virtual

GRID = [(f, a) for f in (1.0, 1.5, 2.0) for a in (15.0, 20.0, 25.0, 30.0, 35.0)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--asymmetry", type=float, nargs="+", default=[0.0, 0.6])
    parser.add_argument("--load", default="landfish", choices=["landfish", "bench"])
    parser.add_argument("--seconds", type=float, default=8.0, help="emulated seconds of gait per point")
    args = parser.parse_args()
    print(
        "| asym | f Hz | a deg | a omega / top rad/s | limited | reaches deg | realized deg (true) | "
        "phase lag deg | nearest stop deg | tracking RMS deg (lag-free) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    wall = time.perf_counter()
    for asymmetry in args.asymmetry:
        for freq_hz, amp_deg in GRID:
            rig = DriveRig(TailDriveParams(load=args.load, friction_asymmetry=asymmetry))
            try:
                r = run_gait_virtual(rig, freq_hz, amp_deg, args.seconds)
            finally:
                rig.close()
            m, t = r["motor_limit"], r["truth"]
            print(
                f"| {asymmetry:g} | {freq_hz:g} | {amp_deg:g} | {m['needed_rad_s']:.2f} / {m['top_rad_s']:.2f} | "
                f"{'yes' if m['limited'] else 'no'} | {m['reach_amp_deg']:.2f} | {t['realized_amp_deg']:.2f} | "
                f"{t['phase_lag_deg']:.2f} | {t['stop_clearance_deg']:.2f} | {t['tracking_rms_deg']:.2f} "
                f"({t['shape_tracking_rms_deg']:.2f}) |",
                flush=True,
            )
    print(f"\n{len(args.asymmetry) * len(GRID)} runs in {time.perf_counter() - wall:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
