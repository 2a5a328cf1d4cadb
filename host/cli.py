"""The `landfish` command line: thin wrappers over library calls, one-line errors, --json for scripts."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
from pathlib import Path

from hil_sim.errors import InputError, LandfishError
from hil_sim.params import PARAM_SPECS, load_params
from host import cli_model

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_PARTIAL = 3  # the job ran to its end, but some of its parts failed (a study's trials): the results are written
EXIT_DOUBTFUL = 4  # the job ran to its end and wrote its results, but some are doubtful (host/trial_status.py)
EXIT_DIVERGED = 5  # `rig replay`: the firmware answered a recording differently (the first difference is printed)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line and exits 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _floats(text: str) -> list[float]:
    """'1,1.5,2' -> [1.0, 1.5, 2.0]: finite numbers, none missing ('1,,2' and '1,nan' are refused)."""
    items = [item.strip() for item in text.split(",")]
    try:
        values = [float(item) for item in items]
    except ValueError:
        bad = next(item for item in items if not _is_number(item))
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}' ('{bad}' is not a number)"
                                         ) from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got '{text}'")
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _json_safe(value):
    """NaN and infinities become null so the output is valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _print_json(payload: dict) -> None:
    print(json.dumps(_json_safe(payload), indent=2, sort_keys=False))


def _add_params_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", metavar="FILE", help="TOML file overriding any of the rig parameters")
    parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[], dest="overrides",
                        help="override one parameter (repeatable), e.g. --set c1=0.5")


def _add_device_options(parser: argparse.ArgumentParser, board: str, rig_set_help: str) -> None:
    """--port / --rig virtual / --rig-set / --json, as every command that talks to one board (drive, logger) takes them."""
    parser.add_argument("--port", metavar="PATH", help=f"the {board}'s serial port (see `landfish devices`)")
    parser.add_argument("--rig", metavar="virtual", help=f"`virtual`: start an emulated {board} for this command")
    parser.add_argument("--rig-set", metavar="NAME=VALUE", action="append", default=[], dest="rig_sets",
                        help=f"{rig_set_help} (repeatable)")
    parser.add_argument("--record", type=Path, metavar="FILE", help="virtual only: write every byte of the link, each "
                        "way, with its emulated cycle (JSON lines; `landfish rig replay FILE` runs it again)")
    parser.add_argument("--json", action="store_true", help="machine-readable output on stdout")


def _params(args):
    return load_params(args.params, args.overrides)


def _window(args) -> tuple[float, float]:
    return (float(args.window[0]), float(args.window[1]))


# --- derive -------------------------------------------------------------------------------------------------

def cmd_derive(args) -> int:
    from hil_sim.model import codegen

    if args.robot:
        return cli_model.cmd_derive_robot(args)
    if args.write:
        codegen.main([])
        return 0
    from hil_sim.model.derivation.compare import compare_methods
    from hil_sim.model.derivation.paper_check import paper_heading_rate_matches

    comparison = compare_methods(n_points=args.points, seed=args.seed)
    eq5 = paper_heading_rate_matches()
    fresh = codegen.GENERATED_PATH.read_text() == codegen.generate()
    ok = comparison.worst <= args.tolerance and eq5 and fresh
    if args.json:
        _print_json({"ok": ok, "points": comparison.n_points, "digits": comparison.dps, "tolerance": args.tolerance,
                     "worst_rel_diff": comparison.worst, "max_rel_diff": comparison.max_rel_diff,
                     "reference_method": "virtual_power", "paper_eq5_reproduced": eq5, "generated_rhs_fresh": fresh})
    else:
        print(f"four derivations at {comparison.n_points} random states and parameter sets, "
              f"{comparison.dps}-digit arithmetic, against virtual_power:")
        for method, diffs in comparison.max_rel_diff.items():
            print(f"  {method:24s} worst relative difference {max(diffs.values()):.1e}")
        print(f"  paper's Eq. (5) for thetadot reproduced: {'yes' if eq5 else 'NO'}")
        print(f"  generated_rhs.py matches the derivation: {'yes' if fresh else 'NO (run landfish derive --write)'}")
        print(f"{'PASS' if ok else 'FAIL'}: worst {comparison.worst:.1e} (tolerance {args.tolerance:g})")
    return 0 if ok else EXIT_FAILED


# --- params -------------------------------------------------------------------------------------------------

def cmd_params(args) -> int:
    params = _params(args)
    values = params.as_dict()
    if args.json:
        _print_json(values)
    else:
        for name, value in values.items():
            print(f"{name:22s} {value!s:>12} {PARAM_SPECS[name][0]}")
    return 0


# --- simulate -----------------------------------------------------------------------------------------------

def cmd_simulate(args) -> int:
    from hil_sim.model.phi_input import SinePhi, read_phi_csv
    from hil_sim.model.simulate import simulate
    from hil_sim.model.steady_state import steady_state_velocity
    from host.tables import write_csv_columns

    if args.robot:
        return cli_model.cmd_simulate_robot(args)
    if args.freq is None:
        print("landfish simulate: error: the following arguments are required: --freq (see landfish simulate --help)",
              file=sys.stderr)
        return EXIT_USAGE
    params = _params(args)
    if args.phi_csv:
        phi = read_phi_csv(args.phi_csv, args.freq)
        duration = args.duration if args.duration is not None else phi.end_s
    else:
        if args.amp_deg is None:
            raise InputError("give --amp-deg (or --phi-csv with measured phi)")
        phi = SinePhi(math.radians(args.amp_deg), args.freq, args.beta, args.ramp)
        duration = args.duration if args.duration is not None else 45.0
    run = simulate(params, phi, duration, rate_hz=args.rate)
    ss = steady_state_velocity(run.t_s, run.x_m, 1.0 / args.freq, _window(args), xdot_m_s=run.xdot_m_s)
    write_csv_columns(args.out, run.columns())
    if args.plot:
        from host import plots

        title = (f"{args.amp_deg:g} deg, {args.freq:g} Hz" if not args.phi_csv else f"phi from {args.phi_csv}")
        period = 1.0 / args.freq
        detail = (ss.t_start_s, min(ss.t_start_s + 2 * period, float(run.t_s[-1])))
        plots.trajectory_figure(args.plot, run.t_s, run.x_m, run.y_m, run.theta_rad, run.phi_rad,
                                params.l1, params.l2, title=f"landfish model: {title}", every_s=0.0,
                                detail_s=detail, detail_every_s=period / 4)
    summary = {"v_ss_m_s": ss.v_ss_m_s, "steady": ss.steady, "steady_reason": ss.reason, "n_periods": ss.n_periods,
               "window_s": [ss.t_start_s, ss.t_end_s], "v_first_half_m_s": ss.v_first_half_m_s,
               "v_second_half_m_s": ss.v_second_half_m_s, "freq_hz": args.freq, "amp_deg": args.amp_deg,
               "beta_rad": args.beta, "duration_s": duration, "samples": int(run.t_s.size),
               "final_position_m": [float(run.x_m[-1]), float(run.y_m[-1])],
               "max_abs_joint_torque_n_m": float(abs(run.tau_n_m).max()), "out": str(args.out),
               "plot": str(args.plot) if args.plot else None}
    if args.json:
        _print_json(summary)
    else:
        flag = "steady" if ss.steady else f"NOT steady: {ss.reason}"
        print(f"v_ss = {ss.v_ss_m_s:.4f} m/s over {ss.n_periods} periods from {ss.t_start_s:g} s ({flag})")
        print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0


# --- sweep --------------------------------------------------------------------------------------------------

SWEEP_COLUMNS = ("freq_hz", "amp_deg", "v_ss_m_s", "steady", "n_periods", "v_first_half_m_s", "v_second_half_m_s")


def cmd_sweep(args) -> int:
    from hil_sim.model.sweep import SweepSpec, run_sweep
    from host.tables import write_csv_rows

    if args.robot:
        return cli_model.cmd_sweep_robot(args)
    spec = SweepSpec(_params(args), args.duration, _window(args), args.beta, args.ramp)
    rows = run_sweep(spec, args.freqs, args.amps_deg, workers=args.workers, scheduler=args.scheduler,
                     progress=False if args.json else None, note=lambda text: print(text, file=sys.stderr))
    write_csv_rows(args.out, SWEEP_COLUMNS, ([getattr(r, c) for c in SWEEP_COLUMNS] for r in rows))
    if args.plot:
        from host import plots

        freqs, amps, v, steady = plots.grid_from_rows([dataclasses.asdict(r) for r in rows])
        plots.heatmap_figure(args.plot, freqs, amps, v, steady,
                             title=f"model steady-state velocity, window {args.window[0]:g}-{args.window[1]:g} s")
    unsteady = [r for r in rows if not r.steady]
    if args.json:
        _print_json({"trials": len(rows), "not_steady": len(unsteady), "out": str(args.out),
                     "plot": str(args.plot) if args.plot else None,
                     "rows": [dataclasses.asdict(r) for r in rows]})
    else:
        for r in rows:
            print(f"{r.freq_hz:6g} Hz {r.amp_deg:6g} deg  v_ss {r.v_ss_m_s:8.4f} m/s{'' if r.steady else '  NOT steady'}")
        print(f"{len(rows)} trials, {len(unsteady)} not steady; wrote {args.out}"
              + (f" and {args.plot}" if args.plot else ""))
    return 0


# --- parser -------------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    from hil_sim.model.steady_state import DEFAULT_WINDOW_S
    from hil_sim.model.sweep import DEFAULT_DURATION_S, PAPER_AMPS_DEG, PAPER_FREQS_HZ

    parser = _Parser(prog="landfish", description="Model, rig and analysis tools for the landfish robot.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("derive", help="derive the equations of motion four ways and prove they agree")
    p.add_argument("--check", action="store_true", help="run the cross-check (the default action)")
    p.add_argument("--write", action="store_true", help="regenerate hil_sim/model/generated_rhs.py instead")
    p.add_argument("--points", type=int, default=200, help="random states to compare at (default 200)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--tolerance", type=float, default=1e-12, help="worst relative difference allowed")
    p.add_argument("--json", action="store_true")
    cli_model.add_robot_options(p)
    p.set_defaults(func=cmd_derive)

    p = sub.add_parser("params", help="print the effective rig parameters")
    _add_params_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("simulate", help="simulate one run from rest with phi imposed")
    p.add_argument("--freq", type=float, metavar="HZ", help="tail frequency (Hz; required without --robot)")
    p.add_argument("--amp-deg", type=float, metavar="DEG", help="tail amplitude (deg)")
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD", help="phase of the sine (rad)")
    p.add_argument("--ramp", type=float, default=0.0, metavar="S", help="smooth amplitude ramp-in time (s, 0: off)")
    p.add_argument("--phi-csv", metavar="FILE", help="drive with sampled phi: CSV with columns t (s), phi (rad)")
    p.add_argument("--duration", type=float, metavar="S", help="run length (default 45 s, or the CSV's length)")
    p.add_argument("--window", type=float, nargs=2, default=DEFAULT_WINDOW_S, metavar=("A", "B"),
                   help="steady-state window in s (default 15 35)")
    p.add_argument("--rate", type=float, default=200.0, metavar="HZ", help="output sample rate (default 200)")
    _add_params_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="CSV", help="trajectory CSV to write")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw the trajectory and phi(t)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    cli_model.add_robot_simulate_options(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("sweep", help="steady-state velocity over a frequency x amplitude grid")
    p.add_argument("--freqs", type=_floats, default=list(PAPER_FREQS_HZ), metavar="LIST",
                   help="tail frequencies in Hz (default 1,1.5,2)")
    p.add_argument("--amps-deg", type=_floats, default=list(PAPER_AMPS_DEG), metavar="LIST",
                   help="amplitudes in deg (default 15,20,25,30,35)")
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD")
    p.add_argument("--ramp", type=float, default=0.0, metavar="S")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, metavar="S")
    p.add_argument("--window", type=float, nargs=2, default=DEFAULT_WINDOW_S, metavar=("A", "B"))
    _add_params_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="CSV")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw the heatmap")
    p.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a dask.distributed scheduler instead")
    p.add_argument("--json", action="store_true")
    cli_model.add_robot_sweep_options(p)
    p.set_defaults(func=cmd_sweep)

    from host import cli_drive

    cli_drive.register(sub)
    from host import cli_logs

    cli_logs.register(sub)
    from host import cli_logger

    cli_logger.register(sub)
    from host import cli_analyze

    cli_analyze.register(sub)
    from host import cli_trial

    cli_trial.register(sub)
    from host import cli_study

    cli_study.register(sub)
    cli_model.register(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so it unwinds (files closed, workers ended) as on Ctrl-C."""


def _terminate(signum, frame) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point: run one command; a LandfishError or OSError becomes one line on stderr; Ctrl-C and SIGTERM say
    "interrupted" and exit 130 and 143 (128 + the signal), after the command's own clean-up."""
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except LandfishError as exc:
        print(f"landfish: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"landfish: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        print("landfish: interrupted", file=sys.stderr)
        return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
