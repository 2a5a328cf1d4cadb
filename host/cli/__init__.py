"""The `landfish` command line: one module per command group, each a thin wrapper over library calls (parse the
arguments, call the library, print), with one-line errors and --json for scripts. What the groups share (the parser,
JSON output, exit codes, the common options) is host/cli/common.py; a group imports only it and the library."""

from __future__ import annotations

import signal
import sys

from hil_sim.errors import LandfishError
from host.cli import analyze, devices, drive, logger, logs, model, rig, study, trial
from host.cli.common import EXIT_DIVERGED, EXIT_DOUBTFUL, EXIT_FAILED, EXIT_PARTIAL, EXIT_USAGE, Parser

__all__ = ["EXIT_DIVERGED", "EXIT_DOUBTFUL", "EXIT_FAILED", "EXIT_PARTIAL", "EXIT_USAGE", "build_parser", "main"]

GROUPS = (model, devices, drive, rig, logs, logger, analyze, trial, study)  # in the order `landfish --help` lists them


def build_parser() -> Parser:
    """The landfish parser with every command group's subcommands."""
    parser = Parser(prog="landfish", description="Model, rig and analysis tools for the landfish robot.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        group.register(sub)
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
