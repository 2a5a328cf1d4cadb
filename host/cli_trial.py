"""`landfish trial`: one trial of the paper's protocol on the virtual landfish or the real robot, into a folder.

add_rig_arguments and trial_runner_from_args are shared with `landfish study`.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from pathlib import Path

from hil_sim.errors import LandfishError, ParameterError


def add_rig_arguments(parser) -> None:
    """--rig virtual | --drive-port P --logger-port P, --rig-set NAME=VALUE, --params/--set, --window."""
    from hil_sim.model.steady_state import DEFAULT_WINDOW_S
    from host.cli import _add_params_options

    parser.add_argument("--rig", metavar="virtual", help="`virtual`: run on the emulated landfish (both boards' "
                        "firmware and the plant)")
    parser.add_argument("--drive-port", metavar="PATH", help="the RedBoard's serial port (a real robot)")
    parser.add_argument("--logger-port", metavar="PATH", help="the Mega's serial port (a real robot)")
    parser.add_argument("--rig-set", metavar="NAME=VALUE", action="append", default=[], dest="rig_sets",
                        help="a virtual landfish setting: plant (stop_pos_deg=41), logger (card_mb=128) or landfish "
                             "(perturb=true, imu_seed=3); repeatable")
    parser.add_argument("--rtc-epoch", type=int, metavar="UNIX_S", dest="rtc_epoch_s",
                        help="set the logger's clock to this (s since 1970, UTC) before each trial (default: a fixed "
                             "epoch on a virtual rig, so its logs are the same every run; this computer's clock on a "
                             "real robot)")
    _add_params_options(parser)
    parser.add_argument("--window", type=float, nargs=2, default=DEFAULT_WINDOW_S, metavar=("A", "B"),
                        help="steady window in s from the start of motion (default 15 35)")


def _connector(args, params, ship_firmware: bool = False):
    """A function that opens a fresh connection to the boards for each trial, from the rig arguments. ship_firmware:
    the virtual landfish's ELFs go with it as bytes (host/study_cluster.py), for a machine that has not built them."""
    from host.drive_session import parse_rig_sets
    from host.trial import real_boards, virtual_boards

    if args.rig is not None and args.rig != "virtual":
        raise ParameterError(f"--rig accepts only 'virtual', not '{args.rig}'")
    real = args.drive_port is not None or args.logger_port is not None
    if args.rig == "virtual":
        if real:
            raise ParameterError("give either --rig virtual or --drive-port and --logger-port, not both")
        sets = parse_rig_sets(args.rig_sets)
        from hil_sim.rig.landfish_rig import LandfishRigSettings

        LandfishRigSettings.from_overrides(sets)  # a bad name or value is refused before anything starts
        if ship_firmware:
            from host.study_cluster import ShippedFirmware, ShippedVirtualBoards

            return ShippedVirtualBoards(sets, params, ShippedFirmware.from_checkout())
        return functools.partial(virtual_boards, sets, params)
    if args.rig_sets:
        raise ParameterError("--rig-set needs --rig virtual")
    if not (args.drive_port and args.logger_port):
        raise ParameterError("give --rig virtual, or both --drive-port PATH and --logger-port PATH "
                             "(see `landfish devices`)")
    return functools.partial(real_boards, args.drive_port, args.logger_port, params)


class TrialRunner:
    """runner(spec, out_dir, progress=None) -> dict: one trial on the rig the arguments named. Picklable, so a study
    can run trials in worker processes (each connection is opened by the trial itself).

    record: a file to record the virtual rig's links into (host.rig_record), or True for RIG_RECORD_NAME in each
    trial's folder (a study); rtc_epoch_s: the logger clock's setting (None: run_trial's default)."""

    def __init__(self, connect, params, window_s, record: Path | bool | None = None, rtc_epoch_s: int | None = None):
        self.connect, self.params, self.window_s = connect, params, window_s
        self.record, self.rtc_epoch_s = record, rtc_epoch_s

    def __call__(self, spec, out_dir: Path, progress=None) -> dict:
        from host.trial import RIG_RECORD_NAME, run_trial

        record = self.record if isinstance(self.record, Path) else Path(out_dir) / RIG_RECORD_NAME if self.record else None
        connect = functools.partial(self.connect, record=record) if record is not None else self.connect
        return run_trial(spec, out_dir, connect, self.params, progress=progress, window_s=self.window_s,
                         rtc_epoch_s=self.rtc_epoch_s)


def trial_runner_from_args(args, ship_firmware: bool = False, record: Path | bool | None = None) -> TrialRunner:
    """The TrialRunner for the rig the arguments name (virtual or real); a bad rig option raises before any trial.
    ship_firmware: the virtual landfish's ELFs travel with the runner (a study on a cluster)."""
    from host.cli import _params, _window

    if args.rtc_epoch_s is not None and not 0 <= args.rtc_epoch_s < 2**32:
        raise ParameterError(f"--rtc-epoch must be seconds since 1970 within 0 .. {2**32 - 1}, not {args.rtc_epoch_s}")
    if record and args.rig != "virtual":
        raise ParameterError("--record needs --rig virtual (it records an emulated rig's links)")
    params = _params(args)
    return TrialRunner(_connector(args, params, ship_firmware), params, _window(args), record, args.rtc_epoch_s)


@contextlib.contextmanager
def stage_bar(disable: bool):
    """A progress bar that shows a trial's stage and how far it is (percent)."""
    from tqdm import tqdm

    bar = tqdm(total=100, bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}]", disable=True if disable else None,
               leave=False)

    def update(stage: str, fraction: float) -> None:
        if getattr(bar, "desc", None) != stage:
            bar.set_description_str(stage)
        bar.n = round(100 * fraction)
        bar.refresh()

    try:
        yield update
    finally:
        bar.close()


def cmd_trial(args) -> int:
    """Run the trial; exit 0 when it is ok, EXIT_DOUBTFUL (4) when doubtful, 1 when it failed (docs/trial.md)."""
    from host.cli import EXIT_DOUBTFUL, _print_json
    from host.trial import TrialSpec

    spec = TrialSpec(args.freq, args.amp_deg, args.beta, args.duration, args.trial_id or "")
    runner = trial_runner_from_args(args, record=args.record)
    with stage_bar(args.json) as progress:
        result = runner(spec, args.out, progress)
    status = result["status"]
    if args.json:
        _print_json(result)
    elif status != "failed":
        print(summary_line(result))
        for reason in result.get("reasons", []):
            print(f"{reason['severity']}: {reason['detail']} [{reason['code']}]", file=sys.stderr)
        print(f"wrote {args.out}: the log, log.csv, trial.json and {len(result.get('figures', []))} figures")
    if status == "failed":
        raise LandfishError(f"trial {spec.trial_id} failed: {result['reason']} (kept what it had in {args.out})")
    if status == "doubtful":
        if not args.json:
            print(f"trial {spec.trial_id} is doubtful: its data are in {args.out}, with the reasons in trial.json",
                  file=sys.stderr)
        return EXIT_DOUBTFUL
    return 0


def summary_line(result: dict) -> str:
    """One line: the status, the robot's v_ss, the model's, the truth's when virtual, and the realized amplitude."""
    parts = [f"{result.get('status', 'ok')}: v_ss {result['v_ss_m_s']:.4f} m/s" + ("" if result["steady"] else " (not steady)")]
    model = result.get("model", {})
    if "commanded" in model:
        parts.append(f"model (commanded) {model['commanded']['v_ss_m_s']:.4f}")
    if "measured_phi" in model:
        parts.append(f"model (measured phi) {model['measured_phi']['v_ss_m_s']:.4f}")
    if result.get("truth"):
        parts.append(f"truth {result['truth']['v_ss_m_s']:.4f} ({100 * result['truth']['velocity_error']:+.2f} %)")
    phi = result["phi"]
    text = f"phi {phi['realized']['amplitude_deg']:.1f} of {phi['commanded_amp_deg']:g} deg"
    if phi.get("amplitude_short"):
        text += " (SHORT: the drive cannot follow)"
    elif phi.get("amplitude_over"):
        text += " (OVER: the drive overshoots)"
    parts.append(text)
    return ", ".join(parts)


def register(sub) -> None:
    """Adds `trial` to the landfish parser."""
    p = sub.add_parser("trial", help="run one trial of the paper's protocol and analyse it",
                       description="Set the clock and metadata, calibrate the drive, zero the joint, log, run the "
                                   "gait, stop, download and verify the log, parse, analyse, compare with the model "
                                   "(and, virtual, with the plant's truth), draw the figures.")
    p.add_argument("--freq", type=float, required=True, metavar="HZ", help="tail frequency (Hz)")
    p.add_argument("--amp-deg", type=float, required=True, metavar="DEG", help="tail amplitude (deg)")
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD", help="phase of the sine (rad)")
    p.add_argument("--duration", type=float, default=45.0, metavar="S", help="gait length (default 45 s)")
    p.add_argument("--trial-id", metavar="ID", help="names the log's trial (default f<freq>_a<amp>)")
    add_rig_arguments(p)
    p.add_argument("--record", type=Path, metavar="FILE", help="virtual only: write every byte of both boards' links "
                   "with its emulated cycle (JSON lines; `landfish rig replay FILE` runs it again)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.set_defaults(func=cmd_trial)
