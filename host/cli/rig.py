"""`landfish rig up` (an emulated drive, logger or landfish on pseudo-terminals, for clients in other processes) and
`landfish rig replay` (the boards' current firmware against a recording of a virtual session, host/rig_record.py)."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from tqdm import tqdm

from hil_sim.errors import InputError
from host.board_session import BOARDS, VirtualRig, build_rig, open_rig_ports, parse_rig_sets
from host.cli.common import EXIT_DIVERGED, Parser, print_json
from host.rig_record import replay


def cmd_rig_up(args) -> int:
    """Serve the rig's ports until --seconds pass (exit 0) or Ctrl-C / SIGTERM (the card committed, then main says
    "interrupted" and exits 130 or 143)."""
    speed = 1.0 if args.realtime else args.speed
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise InputError(f"--speed must be a positive number of emulated seconds per second, not {speed:g}")
    rig = build_rig(args.board, VirtualRig(parse_rig_sets(args.rig_sets)))
    try:
        ports = open_rig_ports(args.board, rig)
        rig.start(speed)
        print(json.dumps({"board": args.board, **ports, "speed": speed}), flush=True)
        if not args.json:
            where = ", ".join(f"{name.removesuffix('_port')} on {port}" for name, port in ports.items())
            print(f"emulated {args.board}: {where}; Ctrl-C stops it", file=sys.stderr)
        end = time.monotonic() + args.seconds if args.seconds else math.inf
        while time.monotonic() < end:
            time.sleep(0.2)
    finally:
        rig.close()
        if args.board != "drive":
            rig.remove_image()  # a fresh card's temporary image; a card_image=FILE stays
    return 0


def cmd_rig_replay(args) -> int:
    """Replay a recording against the boards' current ELFs: exit 0 when every byte is the same, EXIT_DIVERGED when not."""
    with tqdm(
        total=100, bar_format="replaying: {percentage:3.0f}%|{bar}| [{elapsed}]", leave=False, disable=True if args.json else None
    ) as bar:

        def progress(fraction: float) -> None:
            bar.n = round(100 * fraction)
            bar.refresh()

        result = replay(args.file, drive_elf=args.drive_elf, logger_elf=args.logger_elf, progress=progress)
    if args.json:
        print_json(result.as_dict())
    elif result.identical:
        compared = ", ".join(f"{name} {n} bytes" for name, n in result.board_bytes.items())
        print(
            f"identical: the {result.board} rig answered every recorded byte the same ({compared}, "
            f"{result.as_dict()['emulated_s']:.3f} s emulated)"
        )
    else:
        print(f"diverged: {result.divergence.describe()}")
    changed = [name for name, differs in result.elf_changed.items() if differs]
    if changed and not args.json:
        print(f"(the {' and '.join(changed)} firmware differs from the recorded build)", file=sys.stderr)
    return 0 if result.identical else EXIT_DIVERGED


def register(sub) -> None:
    """Adds `rig up` and `rig replay` to the landfish parser."""
    p = sub.add_parser("rig", help="the emulated rig: up (on pseudo-terminals), replay (a recording)")
    rig_actions = p.add_subparsers(dest="rig_action", required=True, parser_class=Parser)
    a = rig_actions.add_parser("up", help="start an emulated rig and print its serial ports (JSON) until Ctrl-C")
    a.add_argument(
        "--board",
        choices=BOARDS,
        default="drive",
        help="drive (default), logger, or landfish: both boards and the robot in lock step",
    )
    a.add_argument(
        "--rig-set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        dest="rig_sets",
        help="setting of the rig, as the board's --rig virtual takes them (repeatable)",
    )
    a.add_argument("--seconds", type=float, help="stop after this many seconds")
    pace = a.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime",
        action="store_true",
        help="pace the rig at real time (1 emulated second per second), so a person or a tool sees the boards' true timing",
    )
    pace.add_argument(
        "--speed",
        type=float,
        metavar="X",
        help="pace the rig at X emulated seconds per second (default: as fast as the machine allows)",
    )
    a.add_argument("--json", action="store_true", help="only the JSON line of ports and board (no note on stderr)")
    a.set_defaults(func=cmd_rig_up)
    a = rig_actions.add_parser(
        "replay",
        help="run the boards' current firmware against a recording (--record) and report the first byte they answer differently",
    )
    a.add_argument("file", type=Path, metavar="FILE", help="a recording written by --record")
    a.add_argument("--drive-elf", type=Path, metavar="PATH", help="the drive firmware to replay (default: this checkout's build)")
    a.add_argument(
        "--logger-elf", type=Path, metavar="PATH", help="the logger firmware to replay (default: this checkout's build)"
    )
    a.add_argument("--json", action="store_true", help="the result as JSON (identical, divergence, byte counts)")
    a.set_defaults(func=cmd_rig_replay)
