"""`landfish trial`: one trial of the paper's protocol on the virtual landfish or the real robot, into a folder."""

from __future__ import annotations

import sys
from pathlib import Path

from hil_sim.errors import LandfishError
from host.cli.common import EXIT_DOUBTFUL, add_robot_options, print_json, stage_bar, trial_runner_from_args
from host.trial import TrialSpec


def cmd_trial(args) -> int:
    """Run the trial; exit 0 when it is ok, EXIT_DOUBTFUL (4) when doubtful, 1 when it failed (docs/trial.md)."""
    spec = TrialSpec(args.freq, args.amp_deg, args.beta, args.duration, args.trial_id or "")
    runner = trial_runner_from_args(args)
    with stage_bar(args.json) as progress:
        result = runner(spec, args.out, progress)
    status = result["status"]
    if args.json:
        print_json(result)
    elif status != "failed":
        print(summary_line(result))
        for reason in result.get("reasons", []):
            print(f"{reason['severity']}: {reason['detail']} [{reason['code']}]", file=sys.stderr)
        print(f"wrote {args.out}: the log, log.csv, trial.json and {len(result.get('figures', []))} figures")
    if status == "failed":
        raise LandfishError(f"trial {spec.trial_id} failed: {result['reason']} (kept what it had in {args.out})")
    if status == "doubtful":
        if not args.json:
            print(
                f"trial {spec.trial_id} is doubtful: its data are in {args.out}, with the reasons in trial.json", file=sys.stderr
            )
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
    p = sub.add_parser(
        "trial",
        help="run one trial of the paper's protocol and analyse it",
        description="Set the clock and metadata, calibrate the drive, zero the joint, log, run the "
        "gait, stop, download and verify the log, parse, analyse, compare with the model "
        "(and, virtual, with the plant's truth), draw the figures.",
    )
    p.add_argument("--freq", type=float, required=True, metavar="HZ", help="tail frequency (Hz)")
    p.add_argument("--amp-deg", type=float, required=True, metavar="DEG", help="tail amplitude (deg)")
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD", help="phase of the sine (rad)")
    p.add_argument("--duration", type=float, default=45.0, metavar="S", help="gait length (default 45 s)")
    p.add_argument("--trial-id", metavar="ID", help="names the log's trial (default f<freq>_a<amp>)")
    add_robot_options(p)
    p.add_argument(
        "--record",
        type=Path,
        metavar="FILE",
        help="virtual only: write every byte of both boards' links "
        "with its emulated cycle (JSON lines; `landfish rig replay FILE` runs it again)",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.set_defaults(func=cmd_trial)
