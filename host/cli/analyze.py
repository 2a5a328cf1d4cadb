"""`landfish analyze` (one trial: odometry, window, detrend, steady state, phi, model, from a log or CSV) and
`landfish fit` (the model's loss coefficients from a study's trials, the model driven by their measured phi)."""

from __future__ import annotations

from pathlib import Path

from hil_sim.model.fit import DEFAULT_FIT, LOSS_NAMES
from hil_sim.model.steady_state import DEFAULT_WINDOW_S
from host.analysis.inputs import load_trial
from host.analysis.trial import analyze_trial
from host.cli.common import add_params_options, params_from_args, print_json, window_from_args
from host.json_file import write_json
from host.study_fit import PHI_SOURCES, fit_study, study_params
from host.tables import write_csv_columns


def cmd_analyze(args) -> int:
    from host import plots  # matplotlib: loaded by the commands that draw, not by every landfish command

    params = params_from_args(args)
    data = load_trial(args.input)
    analysis = analyze_trial(data, params, window_from_args(args), args.freq, with_model=not args.no_model)
    result = analysis.as_dict()
    result["input"] = str(args.input)
    out: Path = args.out
    odo = analysis.odometry
    write_csv_columns(
        out / "odometry.csv",
        {"t": odo.t_s, "x": odo.x_m, "y": odo.y_m, "theta": odo.theta_rad, "phi": odo.phi_rad, "x2": odo.x2_m, "y2": odo.y2_m},
    )
    figures = plots.trial_figures(out, analysis, params, title=f"{Path(args.input).name}")
    result["figures"] = [str(p) for p in figures]
    write_json(out / "analysis.json", result)
    if args.json:
        print_json(result)
    else:
        steady = "" if result["steady"] else " (NOT steady: " + analysis.steady.reason + ")"
        print(
            f"v_ss {result['v_ss_m_s']:.4f} m/s over {analysis.steady.n_periods} periods of "
            f"{result['freq_hz']:g} Hz ({result['freq_source']}){steady}"
        )
        phi = result["phi"]["realized"]
        print(
            f"phi realized: amplitude {phi['amplitude_deg']:.2f} deg, offset {phi['offset_deg']:+.2f} deg, "
            f"trough flattening {phi['trough_flattening']:+.2f}"
        )
        for name, run in result["model"].items():
            if isinstance(run, dict):
                print(
                    f"model ({name}): v_ss {run['v_ss_m_s']:.4f} m/s, trial/model - 1 = {100 * run['velocity_error']:+.2f} %, "
                    f"path RMS {1000 * run['trajectory_rms_m']:.1f} mm"
                )
        print(f"wrote {out / 'analysis.json'}, odometry.csv and {len(figures)} figures in {out}")
    return 0


def cmd_fit(args) -> int:
    # The model as the study ran it (study.json's parameters), unless --params/--set say otherwise.
    params = params_from_args(args) if args.params or args.overrides else study_params(args.study)
    window = (float(args.window[0]), float(args.window[1])) if args.window is not None else None
    fit = fit_study(args.study, params, args.fit, args.phi, window)
    result = fit.result
    payload = fit.as_dict()
    if args.write_params:
        lines = [
            f"# Loss coefficients fitted by `landfish fit {args.study}` (phi {args.phi}) to {len(result.trials)} "
            f"trials (RMS speed error {100 * result.rms_speed_error:.3f} % of the mean). Use with --params."
        ]
        lines += [f"{name} = {value!r}" for name, value in result.values.items()]
        args.write_params.write_text("\n".join(lines) + "\n")
        payload["params_file"] = str(args.write_params)
    if args.json:
        print_json(payload)
        return 0
    plant = fit.plant
    source = "measured phi (the joint encoder)" if args.phi == "measured" else "commanded sine"
    print(f"the model driven by each trial's {source}")
    for name, value in result.values.items():
        err = result.std_errors[name]
        text = f"{name:6s} = {value:.5g}  " + (
            f"+- {err:.2g}" if err == err else "(held at its bound 0: the data would have it below)"
        )
        if plant is not None:
            text += f"   plant {plant[name]:.5g}" + (f" ({100 * (value / plant[name] - 1):+.2f} %)" if plant[name] else "")
        print(text)
    names = list(result.names)
    if len(names) > 1:
        pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]

        def corr(value: float) -> str:
            return f"{value:+.5f}" if value == value else "n/a"

        print(
            "correlation "
            + ", ".join(f"{names[i]}-{names[j]} {corr(result.correlation[i, j])}" for i, j in pairs)
            + f" (mean speeds alone {', '.join(corr(result.correlation_mean_only[i, j]) for i, j in pairs)}); "
            f"condition number {result.condition_number:.3g}: docs/study.md says what separates them"
        )
    print(
        f"{len(result.trials)} trials used, {len(fit.left_out)} left out; RMS error over the mean speed: mean speed "
        f"{100 * result.rms_speed_error:.3f} %, its oscillation {100 * result.rms_oscillation_error:.3f} %"
    )
    for x in fit.left_out:
        print(f"  left out {x.trial_id} ({x.rule}): {x.reason}")
    for t in payload["trials"]:
        print(
            f"  {t['trial_id']}: head speed measured {t['speed_measured_m_s']:.5f}, model {t['speed_model_m_s']:.5f} m/s "
            f"({100 * t['relative_error']:+.3f} %)"
        )
    if args.write_params:
        print(f"wrote {args.write_params} (use it with --params)")
    return 0


def register(sub) -> None:
    """Adds `analyze` and `fit` to the landfish parser."""
    p = sub.add_parser(
        "analyze",
        help="analyse one trial: a native log or a CSV (t, wheel_fl, wheel_fr, joint[, wheel_rear])",
        description="Odometry from the wheel encoders and the joint, the paper's window and detrending, the "
        "steady-state velocity over whole tail periods, the realized phi, and the model run "
        "with the commanded sine and with the measured phi for comparison.",
    )
    p.add_argument("input", type=Path, metavar="INPUT", help="a native log (.BIN) or a CSV")
    add_params_options(p)
    p.add_argument("--freq", type=float, metavar="HZ", help="tail frequency (default: the log's, else estimated)")
    p.add_argument(
        "--window",
        type=float,
        nargs=2,
        default=DEFAULT_WINDOW_S,
        metavar=("A", "B"),
        help="steady window in s from the start of motion (default 15 35)",
    )
    p.add_argument("--no-model", action="store_true", help="skip the model runs")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        "fit",
        help="fit the model's loss coefficients to a study's trials",
        description="Least squares of the model, driven by each trial's measured joint angle, against "
        "the head's measured speed (its mean and its oscillation at twice the tail frequency) "
        f"over the ok trials of a study folder; coefficients among {', '.join(LOSS_NAMES)}, "
        "all >= 0. The model's parameters are the study's (study.json) unless --params or --set "
        "is given. Says which trials it left out and why; on a virtual study, the plant's "
        "values beside the fitted ones (docs/study.md).",
    )
    p.add_argument("study", type=Path, metavar="STUDY", help="a study folder from `landfish study`")
    p.add_argument(
        "--fit",
        type=lambda s: tuple(x.strip() for x in s.split(",") if x.strip()),
        default=DEFAULT_FIT,
        metavar="LIST",
        help=f"coefficients to fit (default {','.join(DEFAULT_FIT)}); the others are held",
    )
    p.add_argument(
        "--phi",
        choices=PHI_SOURCES,
        default="measured",
        help="drive the model with each trial's measured phi (default) or the commanded sine",
    )
    add_params_options(p)
    p.add_argument("--window", type=float, nargs=2, metavar=("A", "B"), help="steady window in s (default: each trial's own)")
    p.add_argument("--write-params", type=Path, metavar="TOML", help="write the fitted values as a parameter file")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_fit)
