"""The virtual landfish's speed: both chips and the full plant, in emulated seconds per wall second, and where it goes.

Connects the host clients to a fresh virtual landfish, calibrates the drive, starts a log at
200 Hz, runs the gait at 25 deg / 1.5 Hz, and measures the rig over --seconds of that run
(wall clock, best of --repeats: these machines are shared; also per CPU second of the process, which
another engineer's load on the machine does not lower as much). The wall time is split into the
two chips' emulation (Chip.run_until) and everything else (the plant, the wheels, the sensor
models, the Python of the lock step). With --trial it also times one whole `run_trial`, and
with --study the 15-trial virtual study (the README's main job) at --study-duration.

    .venv/bin/python benchmarks/bench_landfish_rig.py [--seconds 10] [--trial] [--study]
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from pathlib import Path

from hil_sim.params import load_params
from host.board_session import VirtualRig, robot_on_rig
from host.study import run_study, study_specs
from host.trial import TrialSpec, run_trial, trial_runner


def _timed(chip, totals: dict, key: str):
    """Wrap chip.run_until so the wall time it takes adds up in totals[key]."""
    inner = chip.run_until

    def run_until(cycle):
        t0 = time.perf_counter()
        try:
            return inner(cycle)
        finally:
            totals[key] += time.perf_counter() - t0

    chip.run_until = run_until


def measure_run(seconds: float) -> dict:
    """Emulated s per wall s during a logged gait, with the split between the chips and the rest."""
    params = load_params()
    with robot_on_rig(VirtualRig(), params) as boards:
        drive, logger, rig = boards.drive, boards.logger, boards.rig
        logger.zero()
        drive.calibrate()
        logger.start("bench")
        drive.request("run")
        drive.wait_state({"RUNNING"}, 30.0)
        time.sleep(1.0)  # past the amplitude ramp
        totals = {"drive": 0.0, "logger": 0.0}
        _timed(rig.drive.chip, totals, "drive")
        _timed(rig.logger.chip, totals, "logger")
        t_emu0, t_wall0, t_cpu0 = rig.time_s, time.perf_counter(), time.process_time()
        while rig.time_s - t_emu0 < seconds:
            time.sleep(0.05)
        wall = time.perf_counter() - t_wall0
        cpu = time.process_time() - t_cpu0
        emulated = rig.time_s - t_emu0
        drive.stop()
        logger.stop()
    return {
        "speed": emulated / wall,
        "cpu_speed": emulated / cpu,
        "wall_s": wall,
        "emulated_s": emulated,
        "drive_chip_share": totals["drive"] / wall,
        "logger_chip_share": totals["logger"] / wall,
    }


def measure_trial(duration_s: float) -> float:
    """Wall seconds of one whole virtual trial (connect, calibrate, log, gait, download, analysis, figures)."""
    params = load_params()
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = run_trial(
            TrialSpec(1.5, 25.0, duration_s=duration_s), Path(out), functools.partial(robot_on_rig, VirtualRig(), params), params
        )
        wall = time.perf_counter() - t0
    if result["status"] != "ok":
        raise SystemExit(f"the trial failed: {result['reason']}")
    return wall


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="emulated seconds measured (default 10)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--trial", action="store_true", help="also time one whole 45 s trial")
    parser.add_argument("--study", action="store_true", help="also time the 15-trial virtual study")
    parser.add_argument("--study-duration", type=float, default=45.0, metavar="S")
    args = parser.parse_args(argv)
    runs = [measure_run(args.seconds) for _ in range(max(1, args.repeats))]
    best = max(runs, key=lambda r: r["speed"])
    print(
        f"virtual landfish, both chips + plant, gait 25 deg / 1.5 Hz, logging at 200 Hz: "
        f"{best['speed']:.2f} emulated s per wall s (best of {len(runs)}: "
        f"{', '.join(format(r['speed'], '.2f') for r in runs)}); per CPU s of the process: "
        f"{', '.join(format(r['cpu_speed'], '.2f') for r in runs)}"
    )
    print(
        f"  wall time: RedBoard emulation {100 * best['drive_chip_share']:.0f} %, Mega emulation "
        f"{100 * best['logger_chip_share']:.0f} %, the rest (plant, wheels, sensors, lock step) "
        f"{100 * (1 - best['drive_chip_share'] - best['logger_chip_share']):.0f} %"
    )
    if args.trial:
        print(f"one 45 s virtual trial, end to end: {measure_trial(45.0):.1f} s wall")
    if args.study:
        runner = trial_runner(None, None, "virtual", [], load_params(), (15.0, 35.0))
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            result = run_study(study_specs(duration_s=args.study_duration), Path(out), runner)
            wall = time.perf_counter() - t0
        print(f"the 15-trial virtual study at {args.study_duration:g} s per trial: {wall / 60:.1f} min wall ({result})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
