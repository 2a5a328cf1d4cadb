"""`landfish devices` and `landfish flash`: the serial ports, and the firmware PlatformIO builds onto a board."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from hil_sim.errors import LandfishError
from host.cli.common import print_json
from host.transport import list_serial_ports

REPO_ROOT = Path(__file__).resolve().parents[2]


def cmd_devices(args) -> int:
    ports = list_serial_ports()
    if args.json:
        print_json([p.__dict__ for p in ports])
    elif not ports:
        print("no serial ports found (a virtual rig needs none: use --rig virtual)")
    else:
        for p in ports:
            print(f"{p.device:20s} {p.description}")
    return 0


def cmd_flash(args) -> int:
    pio = shutil.which("pio") or str(Path(sys.executable).with_name("pio"))
    if not os.path.exists(pio):
        raise LandfishError("PlatformIO is not installed: run `make setup`")
    env = {"redboard": "redboard", "mega": "mega"}[args.board]
    command = [pio, "run", "-d", str(REPO_ROOT), "-e", env, "-t", "upload"]
    if args.port:
        command += ["--upload-port", args.port]
    result = subprocess.run(command)
    if result.returncode != 0:
        raise LandfishError(f"flashing the {args.board} failed (pio exit code {result.returncode}); see the output above")
    return 0


def register(sub) -> None:
    """Adds `devices` and `flash` to the landfish parser."""
    p = sub.add_parser("devices", help="list serial ports")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("flash", help="build and flash a board with PlatformIO")
    p.add_argument("board", choices=["redboard", "mega"])
    p.add_argument("--port", metavar="PATH", help="upload port (default: PlatformIO's detection)")
    p.set_defaults(func=cmd_flash)
