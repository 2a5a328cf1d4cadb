"""`landfish derive`, `params`, `simulate`, `sweep` and `optimize`: the model, with the reference two-body landfish
or (--robot FILE) an N-segment robot description; thin wrappers over hil_sim/model."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from hil_sim.errors import InputError
from hil_sim.model import codegen
from hil_sim.model.chain.check import GENERATED_TOLERANCE, check_robot
from hil_sim.model.chain.optimize import OBJECTIVES, optimize_robot, parse_variable
from hil_sim.model.chain.pod import decompose_run
from hil_sim.model.chain.simulate import simulate_robot
from hil_sim.model.chain.sweep import RESULT_COLUMNS, RobotSweepSpec, run_robot_sweep
from hil_sim.model.derivation.compare import compare_methods
from hil_sim.model.derivation.paper_check import paper_heading_rate_matches
from hil_sim.model.phi_input import SinePhi, read_phi_csv
from hil_sim.model.robot import load_robot
from hil_sim.model.simulate import simulate
from hil_sim.model.steady_state import DEFAULT_WINDOW_S, steady_state_velocity
from hil_sim.model.sweep import DEFAULT_DURATION_S, PAPER_AMPS_DEG, PAPER_FREQS_HZ, SweepSpec, run_sweep
from hil_sim.params import PARAM_SPECS
from host.cli.common import (
    EXIT_FAILED,
    EXIT_USAGE,
    add_params_options,
    floats,
    params_from_args,
    print_json,
    window_from_args,
)
from host.json_file import write_json
from host.tables import atomic_output, write_csv_columns, write_csv_rows

# --- derive -------------------------------------------------------------------------------------------------


def cmd_derive(args) -> int:
    if args.robot:
        return cmd_derive_robot(args)
    if args.write:
        codegen.main([])
        return 0

    comparison = compare_methods(n_points=args.points, seed=args.seed)
    eq5 = paper_heading_rate_matches()
    fresh = codegen.GENERATED_PATH.read_text() == codegen.generate()
    ok = comparison.worst <= args.tolerance and eq5 and fresh
    if args.json:
        print_json(
            {
                "ok": ok,
                "points": comparison.n_points,
                "digits": comparison.dps,
                "tolerance": args.tolerance,
                "worst_rel_diff": comparison.worst,
                "max_rel_diff": comparison.max_rel_diff,
                "reference_method": "virtual_power",
                "paper_eq5_reproduced": eq5,
                "generated_rhs_fresh": fresh,
            }
        )
    else:
        print(
            f"four derivations at {comparison.n_points} random states and parameter sets, "
            f"{comparison.dps}-digit arithmetic, against virtual_power:"
        )
        for method, diffs in comparison.max_rel_diff.items():
            print(f"  {method:24s} worst relative difference {max(diffs.values()):.1e}")
        print(f"  paper's Eq. (5) for thetadot reproduced: {'yes' if eq5 else 'NO'}")
        print(f"  generated_rhs.py matches the derivation: {'yes' if fresh else 'NO (run landfish derive --write)'}")
        print(f"{'PASS' if ok else 'FAIL'}: worst {comparison.worst:.1e} (tolerance {args.tolerance:g})")
    return 0 if ok else EXIT_FAILED


# --- params -------------------------------------------------------------------------------------------------


def cmd_params(args) -> int:
    params = params_from_args(args)
    values = params.as_dict()
    if args.json:
        print_json(values)
    else:
        for name, value in values.items():
            print(f"{name:22s} {value!s:>12} {PARAM_SPECS[name][0]}")
    return 0


# --- simulate -----------------------------------------------------------------------------------------------


def cmd_simulate(args) -> int:
    if args.robot:
        return cmd_simulate_robot(args)
    if args.freq is None:
        print(
            "landfish simulate: error: the following arguments are required: --freq (see landfish simulate --help)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    params = params_from_args(args)
    if args.phi_csv:
        phi = read_phi_csv(args.phi_csv, args.freq)
        duration = args.duration if args.duration is not None else phi.end_s
    else:
        if args.amp_deg is None:
            raise InputError("give --amp-deg (or --phi-csv with measured phi)")
        phi = SinePhi(math.radians(args.amp_deg), args.freq, args.beta, args.ramp)
        duration = args.duration if args.duration is not None else 45.0
    run = simulate(params, phi, duration, rate_hz=args.rate)
    ss = steady_state_velocity(run.t_s, run.x_m, 1.0 / args.freq, window_from_args(args), xdot_m_s=run.xdot_m_s)
    write_csv_columns(args.out, run.columns())
    if args.plot:
        from host import plots  # matplotlib: loaded by the commands that draw, not by every landfish command

        title = f"{args.amp_deg:g} deg, {args.freq:g} Hz" if not args.phi_csv else f"phi from {args.phi_csv}"
        period = 1.0 / args.freq
        detail = (ss.t_start_s, min(ss.t_start_s + 2 * period, float(run.t_s[-1])))
        plots.trajectory_figure(
            args.plot,
            run.t_s,
            run.x_m,
            run.y_m,
            run.theta_rad,
            run.phi_rad,
            params.l1,
            params.l2,
            title=f"landfish model: {title}",
            every_s=0.0,
            detail_s=detail,
            detail_every_s=period / 4,
        )
    summary = {
        "v_ss_m_s": ss.v_ss_m_s,
        "steady": ss.steady,
        "steady_reason": ss.reason,
        "n_periods": ss.n_periods,
        "window_s": [ss.t_start_s, ss.t_end_s],
        "v_first_half_m_s": ss.v_first_half_m_s,
        "v_second_half_m_s": ss.v_second_half_m_s,
        "freq_hz": args.freq,
        "amp_deg": args.amp_deg,
        "beta_rad": args.beta,
        "duration_s": duration,
        "samples": int(run.t_s.size),
        "final_position_m": [float(run.x_m[-1]), float(run.y_m[-1])],
        "max_abs_joint_torque_n_m": float(abs(run.tau_n_m).max()),
        "out": str(args.out),
        "plot": str(args.plot) if args.plot else None,
    }
    if args.json:
        print_json(summary)
    else:
        flag = "steady" if ss.steady else f"NOT steady: {ss.reason}"
        print(f"v_ss = {ss.v_ss_m_s:.4f} m/s over {ss.n_periods} periods from {ss.t_start_s:g} s ({flag})")
        print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0


# --- sweep --------------------------------------------------------------------------------------------------

SWEEP_COLUMNS = ("freq_hz", "amp_deg", "v_ss_m_s", "steady", "n_periods", "v_first_half_m_s", "v_second_half_m_s")


def cmd_sweep(args) -> int:
    if args.robot:
        return cmd_sweep_robot(args)
    spec = SweepSpec(params_from_args(args), args.duration, window_from_args(args), args.beta, args.ramp)
    rows = run_sweep(
        spec,
        args.freqs,
        args.amps_deg,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=False if args.json else None,
        note=lambda text: print(text, file=sys.stderr),
    )
    write_csv_rows(args.out, SWEEP_COLUMNS, ([getattr(r, c) for c in SWEEP_COLUMNS] for r in rows))
    if args.plot:
        from host import plots  # matplotlib: loaded by the commands that draw, not by every landfish command

        freqs, amps, v, steady = plots.grid_from_rows([dataclasses.asdict(r) for r in rows])
        plots.heatmap_figure(
            args.plot,
            freqs,
            amps,
            v,
            steady,
            title=f"model steady-state velocity, window {args.window[0]:g}-{args.window[1]:g} s",
        )
    unsteady = [r for r in rows if not r.steady]
    if args.json:
        print_json(
            {
                "trials": len(rows),
                "not_steady": len(unsteady),
                "out": str(args.out),
                "plot": str(args.plot) if args.plot else None,
                "rows": [dataclasses.asdict(r) for r in rows],
            }
        )
    else:
        for r in rows:
            print(f"{r.freq_hz:6g} Hz {r.amp_deg:6g} deg  v_ss {r.v_ss_m_s:8.4f} m/s{'' if r.steady else '  NOT steady'}")
        print(f"{len(rows)} trials, {len(unsteady)} not steady; wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0


# --- --robot FILE: an N-segment description (hil_sim/model/chain) ------------------------------------------


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """--robot FILE and --robot-set PATH=VALUE."""
    parser.add_argument(
        "--robot",
        metavar="FILE",
        type=Path,
        help="a robot description (TOML, see docs/model.md); without it the reference two-body landfish",
    )
    parser.add_argument(
        "--robot-set",
        metavar="PATH=VALUE",
        action="append",
        default=[],
        dest="robot_sets",
        help="change one number of the description (repeatable), e.g. joint1.amp_deg=30",
    )


def add_robot_simulate_options(parser: argparse.ArgumentParser) -> None:
    """--robot, --robot-set and --pod for `simulate`."""
    add_robot_options(parser)
    parser.add_argument(
        "--pod",
        action="store_true",
        help="with --robot: proper and complex orthogonal decomposition of the lateral displacement "
        "along the body over the window (energy fractions, travelling index)",
    )


def robot_from_args(args):
    """The description named by --robot with --robot-set and --freq applied; --params/--set do not mix with it."""

    if getattr(args, "params", None) or getattr(args, "overrides", None):
        raise InputError("--params/--set change the reference rig; with --robot use --robot-set PATH=VALUE")
    robot = load_robot(args.robot)
    for text in args.robot_sets:
        path, sep, value = text.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or number is None:
            raise InputError(f"--robot-set expects PATH=NUMBER, not '{text}'")
        robot = robot.with_value(path.strip(), number)
    if getattr(args, "freq", None) is not None:
        robot = robot.replace(freq_hz=args.freq)
    return robot


def cmd_derive_robot(args) -> int:
    robot = robot_from_args(args)
    result = check_robot(robot, n_points=args.points, seed=args.seed, tolerance=args.tolerance)
    comparison, count, scan = result.comparison, result.constraints, result.singular
    if args.json:
        print_json(
            {
                "ok": result.ok,
                "robot": str(args.robot),
                "segments": robot.n_segments,
                "points": comparison.n_points,
                "digits": comparison.dps,
                "tolerance": args.tolerance,
                "forms": {k: [j + 1 for j in v] for k, v in comparison.forms.items()},
                "worst_rel_diff": comparison.worst,
                "max_rel_diff": comparison.max_rel_diff,
                "reference_method": "virtual_power",
                "generated_max_rel_diff": result.generated_max_rel_diff,
                "generated_module": result.generated_module,
                "constraints": dataclasses.asdict(count),
                "singular": dataclasses.asdict(scan) if scan else None,
            }
        )
    else:
        forms = ", ".join(
            f"{k} ({', '.join(f'phi{j + 1}' for j in v) or 'every joint free'})" for k, v in comparison.forms.items()
        )
        print(
            f"{args.robot}: {robot.n_segments} segments; four derivations at {comparison.n_points} random states and "
            f"parameter sets, {comparison.dps}-digit arithmetic, against virtual_power; forms: {forms}"
        )
        for method, diffs in comparison.max_rel_diff.items():
            print(f"  {method:24s} worst relative difference {max(diffs.values()):.1e}")
        print(
            f"  generated code ({result.generated_module}) against the derivation: "
            f"{result.generated_max_rel_diff:.1e} (float64, tolerance {GENERATED_TOLERANCE:g})"
        )
        print(f"  constraints: {count.summary}")
        if scan is not None:
            if scan.found:
                near = ", ".join(f"phi{j} = {v:+.1f}" for j, v in zip(scan.joints, scan.nearest_deg))
                print(
                    f"  singular where {scan.condition} = 0; nearest to straight: {near} deg (grid step "
                    f"{scan.step_deg:.1f} deg); {'reached' if scan.within_gait else 'not reached'} within the "
                    f"imposed amplitudes"
                )
            else:
                print(f"  singular where {scan.condition} = 0: nowhere within +-{scan.limit_deg:g} deg")
        print(f"{'PASS' if result.ok else 'FAIL'}: worst {comparison.worst:.1e} (tolerance {args.tolerance:g})")
    return 0 if result.ok else EXIT_FAILED


def cmd_simulate_robot(args) -> int:
    if args.phi_csv or args.amp_deg is not None or args.beta:
        raise InputError(
            "with --robot the joints' motion comes from the description: use --robot-set "
            "jointJ.amp_deg=... / jointJ.phase_rad=... instead of --amp-deg, --beta or --phi-csv"
        )
    robot = robot_from_args(args)
    duration = args.duration if args.duration is not None else 45.0
    run = simulate_robot(robot, duration, rate_hz=args.rate, ramp_s=args.ramp)
    ss = None
    if run.singular_at_s is None:
        ss = steady_state_velocity(run.t_s, run.x_m, robot.period_s, window_from_args(args), xdot_m_s=run.xdot_m_s)
    write_csv_columns(args.out, run.columns())
    if args.plot:
        from host import plots_robot  # matplotlib: loaded by the commands that draw, not by every landfish command

        plots_robot.robot_trajectory_figure(args.plot, robot, run, title=f"{robot.name}: {args.robot}")
    summary = {
        "robot": str(args.robot),
        "segments": robot.n_segments,
        "freq_hz": robot.freq_hz,
        "singular_at_s": run.singular_at_s,
        "duration_s": duration,
        "samples": int(run.t_s.size),
        "final_position_m": [float(run.x_m[-1]), float(run.y_m[-1])],
        "max_abs_joint_torque_n_m": [float(v) for v in abs(run.tau_n_m).max(axis=0)],
        "out": str(args.out),
        "plot": str(args.plot) if args.plot else None,
    }
    if ss is not None:
        summary.update(
            {
                "v_ss_m_s": ss.v_ss_m_s,
                "steady": ss.steady,
                "steady_reason": ss.reason,
                "n_periods": ss.n_periods,
                "window_s": [ss.t_start_s, ss.t_end_s],
            }
        )
    if args.pod and ss is not None:
        summary["pod"] = decompose_run(robot, run, (ss.t_start_s, ss.t_end_s)).summary()
    if args.json:
        print_json(summary)
    else:
        if "pod" in summary:
            pod = summary["pod"]
            print(
                f"POD energy {', '.join(f'{v:.3f}' for v in pod['pod_energy'])}; COD energy "
                f"{', '.join(f'{v:.3f}' for v in pod['cod_energy'])}, travelling index of mode 1 "
                f"{pod['travelling_index'][0]:.2f} (1: travelling wave, 0: standing)"
            )
        if ss is None:
            print(
                f"the constraints became singular at t = {run.singular_at_s:.3f} s (the imposed joints cannot fix the "
                f"motion there); the run stops"
            )
        else:
            flag = "steady" if ss.steady else f"NOT steady: {ss.reason}"
            print(f"v_ss = {ss.v_ss_m_s:.4f} m/s over {ss.n_periods} periods from {ss.t_start_s:g} s ({flag})")
        print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def add_robot_sweep_options(parser: argparse.ArgumentParser) -> None:
    """--robot, --robot-set and --vary PATH=LIST for `sweep`."""
    add_robot_options(parser)
    parser.add_argument(
        "--vary",
        metavar="PATH=LIST",
        action="append",
        default=[],
        help="with --robot: a number of the description and its values (repeatable), e.g. "
        "joint2.phase_rad=-1.6,-0.8,0 (default: freq_hz from --freqs x joint1.amp_deg from --amps-deg)",
    )


def _vary(texts: list[str], args) -> tuple[tuple[str, ...], list[list[float]]]:
    """(paths, values) from --vary, or the frequency x first-joint amplitude grid of --freqs/--amps-deg."""
    if not texts:
        return ("freq_hz", "joint1.amp_deg"), [list(args.freqs), list(args.amps_deg)]
    paths, grid = [], []
    for text in texts:
        path, sep, values = text.partition("=")
        try:
            numbers = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            numbers = []
        if not sep or not numbers:
            raise InputError(f"--vary expects PATH=NUMBER,NUMBER,..., not '{text}'")
        paths.append(path.strip())
        grid.append(numbers)
    return tuple(paths), grid


def cmd_sweep_robot(args) -> int:
    if args.plot:
        raise InputError("--plot is not available with --robot yet: plot the CSV")
    if args.beta:
        raise InputError("with --robot the phases come from the description: --vary joint1.phase_rad=... instead of --beta")
    robot = robot_from_args(_no_freq(args))
    paths, grid = _vary(args.vary, args)
    spec = RobotSweepSpec(robot, paths, args.duration, window_from_args(args), args.ramp)
    rows = run_robot_sweep(spec, grid, workers=args.workers, scheduler=args.scheduler, progress=False if args.json else None)
    write_csv_rows(args.out, (*paths, *RESULT_COLUMNS), (row.row() for row in rows))
    unsteady = [r for r in rows if not r.steady]
    if args.json:
        print_json(
            {
                "robot": str(args.robot),
                "variables": list(paths),
                "trials": len(rows),
                "not_steady": len(unsteady),
                "out": str(args.out),
                "rows": [dict(zip((*paths, *RESULT_COLUMNS), row.row())) for row in rows],
            }
        )
    else:
        for r in rows:
            values = "  ".join(f"{p} {v:g}" for p, v in zip(paths, r.values))
            flag = "" if r.steady else ("  SINGULAR" if r.singular_at_s is not None else "  NOT steady")
            print(
                f"{values}  v_ss {r.v_ss_m_s:8.4f} m/s  CoT {r.cost_of_transport_j_m:7.3f} J/m  "
                f"drive load {r.drive_load:5.2f}{flag}"
            )
        print(f"{len(rows)} trials, {len(unsteady)} not steady; wrote {args.out}")
    return 0


def _no_freq(args):
    """The arguments without --freqs leaking into the description's frequency (a sweep varies it explicitly)."""
    copy = argparse.Namespace(**vars(args))
    copy.freq = None
    return copy


def cmd_optimize(args) -> int:
    robot = robot_from_args(_no_freq(args))
    variables = [parse_variable(text) for text in args.var]
    result = optimize_robot(
        robot,
        variables,
        objective=args.objective,
        max_drive_load=args.max_drive_load,
        duration_s=args.duration,
        window_s=window_from_args(args),
        maxiter=args.maxiter,
        popsize=args.popsize,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    paths = [v.path for v in variables]
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    with atomic_output(out / "best.toml") as tmp, open(tmp, "w") as handle:
        handle.write(f"# The best design of `landfish optimize` ({args.objective}) from {args.robot}\n")
        handle.write(result.robot.as_toml())
    report = {
        "robot": str(args.robot),
        "objective": args.objective,
        "max_drive_load": args.max_drive_load,
        "variables": [dataclasses.asdict(v) for v in variables],
        "evaluations": result.evaluations,
        "best": dict(zip((*paths, *RESULT_COLUMNS), result.best.row())),
        "neighbourhood_step_fraction": result.step_fraction,
        "neighbourhood": [dict(zip((*paths, *RESULT_COLUMNS), t.row())) for t in result.neighbourhood],
        "best_description": str(out / "best.toml"),
    }
    write_json(out / "report.json", report)
    if args.json:
        print_json(report)
    else:
        best = ", ".join(f"{p} = {v:.4g}" for p, v in zip(paths, result.best_values))
        print(
            f"best ({result.evaluations} trials): {best}: v_ss {result.best.v_ss_m_s:.4f} m/s, cost of transport "
            f"{result.best.cost_of_transport_j_m:.3f} J/m, drive load {result.best.drive_load:.2f}"
        )
        for trial in result.neighbourhood:
            moved = ", ".join(f"{p} = {v:.4g}" for p, v in zip(paths, trial.values))
            print(f"  around it: {moved}: v_ss {trial.v_ss_m_s:.4f} m/s, drive load {trial.drive_load:.2f}")
        print(f"wrote {out / 'best.toml'} and {out / 'report.json'}")
    return 0


def _register_optimize(sub) -> None:
    """`landfish optimize`."""

    p = sub.add_parser("optimize", help="search a robot description's numbers for the fastest or cheapest gait")
    p.add_argument("--robot", metavar="FILE", type=Path, required=True, help="the description to start from")
    p.add_argument("--robot-set", metavar="PATH=VALUE", action="append", default=[], dest="robot_sets")
    p.add_argument(
        "--var",
        metavar="PATH=LOW:HIGH",
        action="append",
        required=True,
        help="a number to optimize and its bounds (repeatable), e.g. joint1.amp_deg=15:40",
    )
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="speed",
        help="speed: highest steady speed; cost: lowest cost of transport (J/m)",
    )
    p.add_argument(
        "--max-drive-load",
        type=float,
        default=1.0,
        metavar="X",
        help="largest |tau| / (stall (1 - |phid| / no-load)) a driven joint may reach (default 1)",
    )
    p.add_argument("--duration", type=float, default=45.0, metavar="S")
    p.add_argument("--window", type=float, nargs=2, default=(15.0, 35.0), metavar=("A", "B"))
    p.add_argument("--maxiter", type=int, default=30, help="differential-evolution generations (default 30)")
    p.add_argument("--popsize", type=int, default=10, help="population per variable (default 10)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="evaluate on a dask.distributed scheduler instead")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="writes best.toml and report.json there")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_optimize)


# --- the parser ---------------------------------------------------------------------------------------------


def register(sub) -> None:
    """Adds derive, params, simulate, sweep and optimize to the landfish parser."""
    p = sub.add_parser("derive", help="derive the equations of motion four ways and prove they agree")
    p.add_argument("--check", action="store_true", help="run the cross-check (the default action)")
    p.add_argument("--write", action="store_true", help="regenerate hil_sim/model/generated_rhs.py instead")
    p.add_argument("--points", type=int, default=200, help="random states to compare at (default 200)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--tolerance", type=float, default=1e-12, help="worst relative difference allowed")
    p.add_argument("--json", action="store_true")
    add_robot_options(p)
    p.set_defaults(func=cmd_derive)

    p = sub.add_parser("params", help="print the effective rig parameters")
    add_params_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("simulate", help="simulate one run from rest with phi imposed")
    p.add_argument("--freq", type=float, metavar="HZ", help="tail frequency (Hz; required without --robot)")
    p.add_argument("--amp-deg", type=float, metavar="DEG", help="tail amplitude (deg)")
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD", help="phase of the sine (rad)")
    p.add_argument("--ramp", type=float, default=0.0, metavar="S", help="smooth amplitude ramp-in time (s, 0: off)")
    p.add_argument("--phi-csv", metavar="FILE", help="drive with sampled phi: CSV with columns t (s), phi (rad)")
    p.add_argument("--duration", type=float, metavar="S", help="run length (default 45 s, or the CSV's length)")
    p.add_argument(
        "--window",
        type=float,
        nargs=2,
        default=DEFAULT_WINDOW_S,
        metavar=("A", "B"),
        help="steady-state window in s (default 15 35)",
    )
    p.add_argument("--rate", type=float, default=200.0, metavar="HZ", help="output sample rate (default 200)")
    add_params_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="CSV", help="trajectory CSV to write")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw the trajectory and phi(t)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_robot_simulate_options(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("sweep", help="steady-state velocity over a frequency x amplitude grid")
    p.add_argument(
        "--freqs", type=floats, default=list(PAPER_FREQS_HZ), metavar="LIST", help="tail frequencies in Hz (default 1,1.5,2)"
    )
    p.add_argument(
        "--amps-deg",
        type=floats,
        default=list(PAPER_AMPS_DEG),
        metavar="LIST",
        help="amplitudes in deg (default 15,20,25,30,35)",
    )
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD")
    p.add_argument("--ramp", type=float, default=0.0, metavar="S")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, metavar="S")
    p.add_argument("--window", type=float, nargs=2, default=DEFAULT_WINDOW_S, metavar=("A", "B"))
    add_params_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="CSV")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also draw the heatmap")
    p.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a dask.distributed scheduler instead")
    p.add_argument("--json", action="store_true")
    add_robot_sweep_options(p)
    p.set_defaults(func=cmd_sweep)
    _register_optimize(sub)
