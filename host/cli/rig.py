"""`landfish rig up`: an emulated drive, logger or landfish on pseudo-terminals, for clients in other processes."""

from __future__ import annotations

import json
import math
import signal
import sys
import time

from host.board_session import BOARDS, VirtualRig, build_rig, open_rig_ports, parse_rig_sets
from host.cli.common import Parser


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def cmd_rig_up(args) -> int:
    rig = build_rig(args.board, VirtualRig(parse_rig_sets(args.rig_sets)))
    previous = signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops it as Ctrl-C does: the card is committed
    try:
        ports = open_rig_ports(args.board, rig)
        rig.start()
        print(json.dumps({"board": args.board, **ports}), flush=True)
        if not args.json:
            where = ", ".join(f"{name.removesuffix('_port')} on {port}" for name, port in ports.items())
            print(f"emulated {args.board}: {where}; Ctrl-C stops it", file=sys.stderr)
        end = time.monotonic() + args.seconds if args.seconds else math.inf
        while time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        rig.close()
        if args.board != "drive":
            rig.remove_image()  # a fresh card's temporary image; a card_image=FILE stays
    return 0


def register(sub) -> None:
    """Adds `rig up` to the landfish parser."""
    p = sub.add_parser("rig", help="the emulated rig")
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
    a.add_argument("--json", action="store_true", help="only the JSON line of ports and board (no note on stderr)")
    p.set_defaults(func=cmd_rig_up)
