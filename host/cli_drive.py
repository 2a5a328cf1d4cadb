"""`landfish devices`, `landfish drive ...`, `landfish rig up` and `landfish flash`: thin wrappers over the drive client."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError, LandfishError
from hil_sim.rig.boards import RIG_BOARDS
from host.digest import run_digest
from host.protocol import Telemetry

REPO_ROOT = Path(__file__).resolve().parents[1]


def _print_json(payload) -> None:
    from host.cli import _print_json as print_json

    print_json(payload)


def add_device_options(parser) -> None:
    """--port / --rig virtual / --rig-set / --json, as every drive command takes them."""
    from host.cli import _add_device_options

    _add_device_options(parser, "drive", "plant value of the virtual drive, e.g. stop_pos_deg=41")


def _truth(session) -> dict | None:
    return session.rig.truth() if session.rig is not None else None


def _emit(args, payload: dict, text: str, session=None) -> int:
    truth = _truth(session) if session is not None else None
    if truth is not None:
        payload["truth"] = truth
    if args.json:
        _print_json(payload)
    else:
        print(text)
    return 0


def cmd_devices(args) -> int:
    from host.transport import list_serial_ports

    ports = list_serial_ports()
    if args.json:
        _print_json([p.__dict__ for p in ports])
    elif not ports:
        print("no serial ports found (a virtual rig needs none: use --rig virtual)")
    else:
        for p in ports:
            print(f"{p.device:20s} {p.description}")
    return 0


def cmd_drive(args) -> int:
    from host.drive_session import open_drive

    if args.action == "run" and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration must be a positive number of seconds, not {args.duration:g}")
    with open_drive(args.port, args.rig, args.rig_sets, record=args.record) as session:
        client = session.client
        action = args.action
        if action == "status":
            status = client.status()
            return _emit(args, {"identify": client.identity.__dict__, "status": status},
                         " ".join(f"{k}={v}" for k, v in status.items()), session)
        if action == "params":
            values = client.get()
            return _emit(args, {"params": values}, "\n".join(f"{k:22s} {v}" for k, v in values.items()), session)
        if action == "set":
            pairs = []
            for item in args.assignments:
                name, sep, text = item.partition("=")
                if not sep:
                    raise InputError(f"drive set expects NAME=VALUE, got '{item}'")
                try:
                    pairs.append((name.strip(), float(text)))
                except ValueError:
                    raise InputError(f"drive set {name}: '{text}' is not a number") from None
            result = client.set_all(pairs)  # all or nothing
            if args.save:
                client.save()
            return _emit(args, {"set": result, "saved": args.save},
                         " ".join(f"{k}={v}" for k, v in result.items()) + (" (saved)" if args.save else ""), session)
        if action == "calibrate":
            status = client.calibrate()
            return _emit(args, {"status": status}, f"calibrated: span {status['span_deg']} deg, "
                                                   f"tail at {status['phi_deg']} deg", session)
        if action == "stop":
            client.stop()
            return _emit(args, {"status": client.status()}, "stopped", session)
        if action == "run":
            return _drive_run(args, session)
        if action == "monitor":
            return _drive_monitor(args, session)
    raise InputError(f"unknown drive action {args.action}")


def _drive_run(args, session) -> int:
    from host.drive_client import gait_summary

    client = session.client
    if client.status()["state"] != "READY":
        if args.no_calibrate:
            raise LandfishError("the drive is not calibrated: run `landfish drive calibrate` or drop --no-calibrate")
        client.calibrate()
    for name, value in (("freq_hz", args.freq), ("amp_deg", args.amp_deg), ("beta_rad", args.beta)):
        if value is not None:
            client.set(name, value)
    limit = client.motor_limit()
    if not args.json:
        print(_motor_limit_text(limit), flush=True)
    record = client.run(args.duration, telemetry_hz=args.telemetry_hz)
    samples = record.telemetry
    ramp_s = float(client.get("ramp_s")["ramp_s"])
    start_ms, end_ms = record.start_ms + int(1000 * (ramp_s + 1.0)), record.end_ms
    steady = [s for s in samples if start_ms <= s.t_ms <= end_ms]
    errors = [s.phi_deg - s.phi_ref_deg for s in steady]
    rms = math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else math.nan
    gait = gait_summary(samples, limit["freq_hz"], start_ms, end_ms)
    payload = {"duration_s": args.duration, "samples": len(samples), "steady_samples": len(steady),
               "tracking_rms_deg": rms, "tracking_max_deg": max((abs(e) for e in errors), default=math.nan),
               "motor_limit": record.motor_limit, "realized_amp_deg": gait["realized_amp_deg"],
               "phase_lag_deg": gait["phase_lag_deg"], "gait": gait, "status": client.status()}
    # The digest: the telemetry and (virtual) the plant's truth at the end; equal digests, equal runs.
    arrays = {f"telemetry_{f.name}": np.array([getattr(s, f.name) for s in samples]) for f in dataclasses.fields(Telemetry)}
    if session.rig is not None:
        true_errors = session.rig.true_tracking_errors_deg([(s.t_ms, s.phi_ref_deg) for s in steady])
        payload["truth_tracking_rms_deg"] = (math.sqrt(sum(e * e for e in true_errors) / len(true_errors))
                                             if true_errors else math.nan)
    truth = _truth(session)
    if truth is not None:
        arrays.update({f"truth_{k}": np.asarray(v) for k, v in truth.items() if isinstance(v, (int, float))})
    payload["digest"] = run_digest(arrays=arrays)
    text = (f"ran {args.duration:g} s: amplitude {gait['realized_amp_deg']:.2f} deg "
            f"(commanded {limit['commanded_amp_deg']:g}), phase lag {gait['phase_lag_deg']:.2f} deg, "
            f"tracking error {rms:.2f} deg RMS over {len(steady)} steady samples")
    return _emit(args, payload, text, session)


def _motor_limit_text(limit: dict) -> str:
    """One line saying whether the gait is motor-limited and the amplitude it will reach."""
    gait = f"{limit['commanded_amp_deg']:g} deg at {limit['freq_hz']:g} Hz"
    if not limit["limited"]:
        return f"{gait}: within the motor's reach (needs {limit['needed_rad_s']:.2f} of {limit['top_rad_s']:.2f} rad/s)"
    return (f"{gait}: motor-limited (needs {limit['needed_rad_s']:.2f} rad/s, the motor tops at "
            f"{limit['top_rad_s']:.2f}): the run reaches {limit['reach_amp_deg']:.2f} deg")


def _drive_monitor(args, session) -> int:
    client = session.client
    client.request("telemetry", args.telemetry_hz)
    end = client.line.now() + args.seconds if args.seconds else math.inf
    try:
        while client.line.now() < end:
            client.poll(0.2)
            while client.telemetry:
                s = client.telemetry.popleft()
                if args.json:
                    print(json.dumps(s.__dict__), flush=True)
                else:
                    print(f"{s.t_ms:9d} ms  ref {s.phi_ref_deg:7.2f}  phi {s.phi_deg:7.2f} deg  "
                          f"duty {s.duty:6.3f}  {s.state}", flush=True)
    finally:
        client.request("telemetry", 0)  # then Ctrl-C goes on to main: "interrupted", exit 130
    return 0


def build_rig(board: str, rig_sets: list[str]):
    """The emulated rig `rig up --board` names (drive, logger or landfish), its settings from --rig-set NAME=VALUE."""
    from hil_sim.rig.boards import build_rig as build
    from host.drive_session import parse_rig_sets

    return build(board, parse_rig_sets(rig_sets))


def open_rig_ports(board: str, rig) -> dict[str, str]:
    """The rig's UARTs as pseudo-terminals: {"drive_port": ...} and/or {"logger_port": ...}."""
    if board == "landfish":
        drive_port, logger_port = rig.open_ports()
        return {"drive_port": drive_port, "logger_port": logger_port}
    return {f"{board}_port": rig.open_port()}


def cmd_rig_up(args) -> int:
    speed = 1.0 if args.realtime else args.speed
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise InputError(f"--speed must be a positive number of emulated seconds per second, not {speed:g}")
    rig = build_rig(args.board, args.rig_sets)
    try:  # Ctrl-C or `kill` (main turns SIGTERM into KeyboardInterrupt): the card is committed, then exit 130 or 143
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
    from tqdm import tqdm

    from host.cli import EXIT_DIVERGED
    from host.rig_record import replay

    with tqdm(total=100, bar_format="replaying: {percentage:3.0f}%|{bar}| [{elapsed}]", leave=False,
              disable=True if args.json else None) as bar:
        def progress(fraction: float) -> None:
            bar.n = round(100 * fraction)
            bar.refresh()

        result = replay(args.file, drive_elf=args.drive_elf, logger_elf=args.logger_elf, progress=progress)
    if args.json:
        _print_json(result.as_dict())
    elif result.identical:
        compared = ", ".join(f"{name} {n} bytes" for name, n in result.board_bytes.items())
        print(f"identical: the {result.board} rig answered every recorded byte the same ({compared}, "
              f"{result.as_dict()['emulated_s']:.3f} s emulated)")
    else:
        print(f"diverged: {result.divergence.describe()}")
    changed = [name for name, differs in result.elf_changed.items() if differs]
    if changed and not args.json:
        print(f"(the {' and '.join(changed)} firmware differs from the recorded build)", file=sys.stderr)
    return 0 if result.identical else EXIT_DIVERGED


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
    """Add the device commands to the landfish parser."""
    p = sub.add_parser("devices", help="list serial ports")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("drive", help="talk to the tail drive (a RedBoard, or an emulated one)")
    from host.cli import _Parser

    actions = p.add_subparsers(dest="action", required=True, parser_class=_Parser)
    for name, help_text in (("status", "identify and print the drive's state"),
                            ("params", "print every drive parameter"),
                            ("calibrate", "run the end-stop centering calibration"),
                            ("stop", "stop the gait, abort a calibration or clear a fault")):
        a = actions.add_parser(name, help=help_text)
        add_device_options(a)
    a = actions.add_parser("set", help="set drive parameters: NAME=VALUE ...")
    a.add_argument("assignments", nargs="+", metavar="NAME=VALUE")
    a.add_argument("--save", action="store_true", help="also keep them in EEPROM")
    add_device_options(a)
    a = actions.add_parser("run", help="run the sine gait (calibrating first unless --no-calibrate)")
    a.add_argument("--freq", type=float, metavar="HZ")
    a.add_argument("--amp-deg", type=float, metavar="DEG")
    a.add_argument("--beta", type=float, metavar="RAD")
    a.add_argument("--duration", type=float, default=10.0, metavar="S", help="gait time on the drive's clock")
    a.add_argument("--telemetry-hz", type=int, default=100)
    a.add_argument("--no-calibrate", action="store_true")
    add_device_options(a)
    a = actions.add_parser("monitor", help="print telemetry until Ctrl-C")
    a.add_argument("--telemetry-hz", type=int, default=20)
    a.add_argument("--seconds", type=float, help="stop after this many seconds")
    add_device_options(a)
    p.set_defaults(func=cmd_drive)

    p = sub.add_parser("rig", help="the emulated rig: up (on pseudo-terminals), replay (a recording)")
    rig_actions = p.add_subparsers(dest="rig_action", required=True, parser_class=_Parser)
    a = rig_actions.add_parser("up", help="start an emulated rig and print its serial ports (JSON) until Ctrl-C")
    a.add_argument("--board", choices=RIG_BOARDS, default="drive",
                   help="drive (default), logger, or landfish: both boards and the robot in lock step")
    a.add_argument("--rig-set", metavar="NAME=VALUE", action="append", default=[], dest="rig_sets",
                   help="setting of the rig, as the board's --rig virtual takes them (repeatable)")
    a.add_argument("--seconds", type=float, help="stop after this many seconds")
    pace = a.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="pace the rig at real time (1 emulated second per "
                      "second), so a person or a tool sees the boards' true timing")
    pace.add_argument("--speed", type=float, metavar="X", help="pace the rig at X emulated seconds per second "
                      "(default: as fast as the machine allows)")
    a.add_argument("--json", action="store_true", help="only the JSON line of ports and board (no note on stderr)")
    a.set_defaults(func=cmd_rig_up)
    a = rig_actions.add_parser("replay", help="run the boards' current firmware against a recording (--record) and "
                               "report the first byte they answer differently")
    a.add_argument("file", type=Path, metavar="FILE", help="a recording written by --record")
    a.add_argument("--drive-elf", type=Path, metavar="PATH", help="the drive firmware to replay (default: this "
                   "checkout's build)")
    a.add_argument("--logger-elf", type=Path, metavar="PATH", help="the logger firmware to replay (default: this "
                   "checkout's build)")
    a.add_argument("--json", action="store_true", help="the result as JSON (identical, divergence, byte counts)")
    a.set_defaults(func=cmd_rig_replay)

    p = sub.add_parser("flash", help="build and flash a board with PlatformIO")
    p.add_argument("board", choices=["redboard", "mega"])
    p.add_argument("--port", metavar="PATH", help="upload port (default: PlatformIO's detection)")
    p.set_defaults(func=cmd_flash)
