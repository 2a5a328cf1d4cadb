"""`landfish study`: the paper's frequency x amplitude parameter study run trial by trial on a rig, resumable,
then its report (report.md, report.html, the Fig. 7 heatmaps)."""

from __future__ import annotations

import os
from pathlib import Path

from hil_sim.errors import ParameterError
from hil_sim.model.sweep import PAPER_AMPS_DEG, PAPER_FREQS_HZ
from host.cli.common import (
    EXIT_DOUBTFUL,
    EXIT_PARTIAL,
    add_robot_options,
    floats,
    params_from_args,
    print_json,
    stage_bar,
    trial_runner_from_args,
    window_from_args,
)
from host.report import write_report
from host.study import DEFAULT_DURATION_S, check_resume, run_study, study_specs
from host.trial import check_trial_inputs

RIG_OPTIONS = ("rig", "drive_port", "logger_port", "rig_sets", "scheduler")


def _flat(values) -> list[float]:
    """argparse's list of words, each a list, as one list (the defaults are flat already)."""
    out: list[float] = []
    for value in values:
        out.extend(value if isinstance(value, list) else [value])
    return out


def _trial_runner(args, workers: int):
    """runner(spec, folder) for the rig the options name; one at a time, each trial with its stage bar (stage_bar).
    On a cluster (--scheduler) the runner carries the boards' ELFs to the workers."""
    runner = trial_runner_from_args(args, ship_firmware=bool(args.scheduler))
    if workers > 1 or args.scheduler:
        return runner  # in worker processes or on a cluster: only the study's bar over the trials

    def run_one(spec, folder: Path) -> dict:
        with stage_bar(args.json) as progress:
            return runner(spec, folder, progress)

    return run_one


def _rig_description(args) -> dict:
    """What study.json records about the rig: the rig options that were given."""
    return {name: getattr(args, name) for name in RIG_OPTIONS if getattr(args, name, None) not in (None, "", [])}


def _workers(args) -> int:
    """Trials at once: --workers, else one per core on the virtual landfish (each trial takes about one core).
    A real robot runs one trial at a time."""
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be at least 1, not {args.workers}")
    if args.scheduler:
        if args.rig != "virtual":
            raise ParameterError("--scheduler needs --rig virtual: a real robot runs one trial at a time")
        if args.workers is not None:
            raise ParameterError("give --workers (local processes) or --scheduler (a cluster), not both")
        return 1
    if args.rig != "virtual":
        if args.workers not in (None, 1):
            raise ParameterError("--workers needs --rig virtual: a real robot runs one trial at a time")
        return 1
    return args.workers or max(1, min(os.cpu_count() or 1, 4))


def cmd_study(args) -> int:
    """Run the study and write its report; exit 3 when a trial failed, else 4 when one is doubtful, else 0."""
    specs = study_specs(_flat(args.freqs), _flat(args.amps_deg), args.duration, args.beta)
    params = params_from_args(args)
    for spec in specs:  # every trial's gait and window, before the rig is touched
        check_trial_inputs(spec, params, window_from_args(args))
    check_resume(args.out, specs)  # before the rig is touched
    workers = _workers(args)
    result = run_study(
        specs,
        args.out,
        _trial_runner(args, workers),
        progress=False if args.json else None,
        retry_failed=not args.no_retry_failed,
        rig=_rig_description(args),
        params=params,
        log=None if args.json else print,
        workers=workers,
        retry_doubtful=args.retry_doubtful,
        scheduler=args.scheduler,
    )
    report = write_report(result, params)
    summary = dict(
        result.as_dict(),
        report=str(report.html),
        report_md=str(report.markdown),
        heatmaps=str(report.heatmaps) if report.heatmaps else None,
    )
    if args.json:
        print_json(summary)
    else:
        kept = f" ({summary['kept']} kept from earlier sessions)" if summary["kept"] else ""
        failed = f"; rerun the same command to retry the {summary['failed']} failed" if summary["failed"] else ""
        print(
            f"{summary['trials']} trials: {summary['ok']} ok, {summary['doubtful']} doubtful, "
            f"{summary['failed']} failed{kept}{failed}"
        )
        print(f"report: {report.html} (and {report.markdown.name})")
    return EXIT_PARTIAL if result.failed else EXIT_DOUBTFUL if result.doubtful else 0


def register(sub) -> None:
    """Adds `study` to the landfish parser."""
    p = sub.add_parser(
        "study",
        help="the parameter study: one trial per frequency x amplitude on a rig, with a report",
        description="Runs the paper's protocol once per (frequency, amplitude) into one folder per trial "
        "under --out, then writes report.md and report.html (the trial table, the model's "
        "and the trials' heatmaps side by side, each trial's figures). Run it again with the "
        "same grid to resume: finished trials are kept, failed ones run again.",
    )
    add_robot_options(p)  # --rig virtual | --drive-port --logger-port, --rig-set, --params/--set, --window
    p.add_argument(
        "--freqs",
        nargs="+",
        type=floats,
        default=list(PAPER_FREQS_HZ),
        metavar="HZ",
        help="tail frequencies (default 1 1.5 2; commas work too)",
    )
    p.add_argument(
        "--amps-deg",
        nargs="+",
        type=floats,
        default=list(PAPER_AMPS_DEG),
        metavar="DEG",
        help="tail amplitudes (default 15 20 25 30 35)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION_S,
        metavar="S",
        help=f"each trial's length (default {DEFAULT_DURATION_S:g})",
    )
    p.add_argument("--beta", type=float, default=0.0, metavar="RAD", help="phase of the commanded sine (default 0)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="the study folder (created, or resumed)")
    p.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed trials instead of running them again")
    p.add_argument(
        "--retry-doubtful",
        action="store_true",
        help="on resume, run doubtful trials again (they are kept by default, like ok ones)",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="virtual trials run at once, each in its own process (default: one per core, at most 4)",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run the virtual trials as tasks on this "
        "dask.distributed cluster (the boards' ELFs go with them; resumable as ever)",
    )
    p.add_argument(
        "--record",
        action="store_true",
        help="virtual only: record each trial's links into its folder (rig-record.jsonl; `landfish rig replay` runs one again)",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary (trials, ok, doubtful, failed, report)")
    p.set_defaults(func=cmd_study)
