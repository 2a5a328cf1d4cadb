"""The `landfish` command line: one module per command group, each a thin wrapper over library calls (parse the
arguments, call the library, print), with one-line errors and --json for scripts. What the groups share (the parser,
JSON output, exit codes, the common options) is host/cli/common.py; a group imports only it and the library."""

from __future__ import annotations

import sys

from hil_sim.errors import LandfishError
from host.cli import analyze, devices, drive, logger, logs, model, rig, study, trial
from host.cli.common import EXIT_DOUBTFUL, EXIT_FAILED, EXIT_PARTIAL, EXIT_USAGE, Parser

__all__ = ["EXIT_DOUBTFUL", "EXIT_FAILED", "EXIT_PARTIAL", "EXIT_USAGE", "build_parser", "main"]

GROUPS = (model, devices, drive, rig, logs, logger, analyze, trial, study)  # in the order `landfish --help` lists them


def build_parser() -> Parser:
    """The landfish parser with every command group's subcommands."""
    parser = Parser(prog="landfish", description="Model, rig and analysis tools for the landfish robot.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: run one command; a LandfishError or OSError becomes one line on stderr."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except LandfishError as exc:
        print(f"landfish: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        where = f" {exc.filename}" if exc.filename else ""
        print(f"landfish: error:{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("landfish: interrupted", file=sys.stderr)
        return 130
