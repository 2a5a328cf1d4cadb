"""What every landfish command shares: the parser, JSON output, exit codes, and the options several commands take."""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path

from tqdm import tqdm

from hil_sim.model.steady_state import DEFAULT_WINDOW_S
from hil_sim.params import Params, load_params
from host.json_file import json_text
from host.trial import TrialRunner, trial_runner

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_PARTIAL = 3  # the job ran to its end, but some of its parts failed (a study's trials): the results are written
EXIT_DOUBTFUL = 4  # the job ran to its end and wrote its results, but some are doubtful (host/trial_status.py)
EXIT_DIVERGED = 5  # `rig replay`: the firmware answered a recording differently (the first difference is printed)


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line and exits 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def floats(text: str) -> list[float]:
    """'1,1.5,2' -> [1.0, 1.5, 2.0]: finite numbers, none missing ('1,,2' and '1,nan' are refused; '' is an empty list,
    which the command refuses in its own words); an argparse type."""
    if not text.strip():
        return []
    items = [item.strip() for item in text.split(",")]
    values = []
    for item in items:
        try:
            values.append(float(item))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected numbers, got '{text}' ('{item}' is not a number; give comma-separated numbers)"
            ) from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got '{text}'")
    return values


def print_json(payload) -> None:
    """payload on stdout as JSON (host.json_file: numpy values as numbers, NaN and infinities as null)."""
    print(json_text(payload))


def add_params_options(parser: argparse.ArgumentParser) -> None:
    """--params FILE and --set NAME=VALUE: the rig parameters (hil_sim/params.py)."""
    parser.add_argument("--params", metavar="FILE", help="TOML file overriding any of the rig parameters")
    parser.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override one parameter (repeatable), e.g. --set c1=0.5",
    )


def params_from_args(args) -> Params:
    """The rig parameters --params and --set name."""
    return load_params(args.params, args.overrides)


def window_from_args(args) -> tuple[float, float]:
    """--window A B as a pair of seconds."""
    return (float(args.window[0]), float(args.window[1]))


def add_device_options(parser: argparse.ArgumentParser, board: str, rig_set_help: str) -> None:
    """--port / --rig virtual / --rig-set / --json, as every command that talks to one board (drive, logger) takes them."""
    parser.add_argument("--port", metavar="PATH", help=f"the {board}'s serial port (see `landfish devices`)")
    parser.add_argument("--rig", metavar="virtual", help=f"`virtual`: start an emulated {board} for this command")
    parser.add_argument(
        "--rig-set", metavar="NAME=VALUE", action="append", default=[], dest="rig_sets", help=f"{rig_set_help} (repeatable)"
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="virtual only: write every byte of the link, each "
        "way, with its emulated cycle (JSON lines; `landfish rig replay FILE` runs it again)",
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output on stdout")


def add_drive_options(parser: argparse.ArgumentParser) -> None:
    """The device options of a drive command."""
    add_device_options(parser, "drive", "plant value of the virtual drive, e.g. stop_pos_deg=41")


def add_logger_options(parser: argparse.ArgumentParser) -> None:
    """The device options of a logger command (`logger ...`, `logs download`)."""
    add_device_options(parser, "logger", "setting of the virtual logger, e.g. card_image=card.img or imu_absent=tail")


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """--rig virtual | --drive-port P --logger-port P, --rig-set NAME=VALUE, --params/--set, --window: a trial's rig."""
    parser.add_argument(
        "--rig", metavar="virtual", help="`virtual`: run on the emulated landfish (both boards' firmware and the plant)"
    )
    parser.add_argument("--drive-port", metavar="PATH", help="the RedBoard's serial port (a real robot)")
    parser.add_argument("--logger-port", metavar="PATH", help="the Mega's serial port (a real robot)")
    parser.add_argument(
        "--rig-set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        dest="rig_sets",
        help="a virtual landfish setting: plant (stop_pos_deg=41), logger (card_mb=128) or landfish "
        "(perturb=true, imu_seed=3); repeatable",
    )
    parser.add_argument(
        "--rtc-epoch",
        type=int,
        metavar="UNIX_S",
        dest="rtc_epoch_s",
        help="set the logger's clock to this (s since 1970, UTC) before each trial (default: a fixed "
        "epoch on a virtual rig, so its logs are the same every run; this computer's clock on a "
        "real robot)",
    )
    add_params_options(parser)
    parser.add_argument(
        "--window",
        type=float,
        nargs=2,
        default=DEFAULT_WINDOW_S,
        metavar=("A", "B"),
        help="steady window in s from the start of motion (default 15 35)",
    )


def trial_runner_from_args(args, ship_firmware: bool = False) -> TrialRunner:
    """The TrialRunner (host.trial) for the rig add_robot_options named; a bad rig option raises before any trial.
    --record: a file for one trial's recording (trial), or true for one in each trial's folder (study)."""
    return trial_runner(
        args.drive_port,
        args.logger_port,
        args.rig,
        args.rig_sets,
        params_from_args(args),
        window_from_args(args),
        ship_firmware=ship_firmware,
        record=args.record or None,
        rtc_epoch_s=args.rtc_epoch_s,
    )


@contextlib.contextmanager
def stage_bar(disable: bool):
    """A progress bar that shows a trial's stage and how far it is (percent): yields update(stage, fraction)."""
    bar = tqdm(
        total=100, bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]", disable=True if disable else None, leave=False
    )

    def update(stage: str, fraction: float) -> None:
        if getattr(bar, "desc", None) != stage:
            bar.set_description_str(stage)
        bar.n = round(100 * fraction)
        bar.refresh()

    try:
        yield update
    finally:
        bar.close()
