"""`landfish drive ...`: the tail drive's status, parameters, calibration, gait and telemetry; thin wrappers over the
drive client, on a port or an emulated drive (host/board_session.py)."""

from __future__ import annotations

import json
import math

from hil_sim.errors import InputError, LandfishError
from host.board_session import open_drive
from host.cli.common import Parser, add_drive_options, print_json
from host.drive_gait import measure_run


def _truth(session) -> dict | None:
    return session.rig.truth() if session.rig is not None else None


def _emit(args, payload: dict, text: str, session=None) -> int:
    truth = _truth(session) if session is not None else None
    if truth is not None:
        payload["truth"] = truth
    if args.json:
        print_json(payload)
    else:
        print(text)
    return 0


def cmd_drive(args) -> int:
    if args.action == "run" and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration must be a positive number of seconds, not {args.duration:g}")
    with open_drive(args.port, args.rig, args.rig_sets, record=args.record) as session:
        client = session.client
        action = args.action
        if action == "status":
            status = client.status()
            return _emit(
                args,
                {"identify": client.identity.__dict__, "status": status},
                " ".join(f"{k}={v}" for k, v in status.items()),
                session,
            )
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
            return _emit(
                args,
                {"set": result, "saved": args.save},
                " ".join(f"{k}={v}" for k, v in result.items()) + (" (saved)" if args.save else ""),
                session,
            )
        if action == "calibrate":
            status = client.calibrate()
            return _emit(
                args, {"status": status}, f"calibrated: span {status['span_deg']} deg, tail at {status['phi_deg']} deg", session
            )
        if action == "stop":
            client.stop()
            return _emit(args, {"status": client.status()}, "stopped", session)
        if action == "run":
            return _drive_run(args, session)
        if action == "monitor":
            return _drive_monitor(args, session)
    raise InputError(f"unknown drive action {args.action}")


def _drive_run(args, session) -> int:
    client = session.client
    if client.status()["state"] != "READY":
        if args.no_calibrate:
            raise LandfishError("the drive is not calibrated: run `landfish drive calibrate` or drop --no-calibrate")
        client.calibrate()
    client.set_all(
        [
            (name, value)
            for name, value in (("freq_hz", args.freq), ("amp_deg", args.amp_deg), ("beta_rad", args.beta))
            if value is not None
        ]
    )
    limit = client.motor_limit()
    if not args.json:
        print(_motor_limit_text(limit), flush=True)
    record = client.run(args.duration, telemetry_hz=args.telemetry_hz)
    payload = {"duration_s": args.duration, **measure_run(client, record, limit["freq_hz"], session.rig)}
    gait = payload["gait"]
    text = (
        f"ran {args.duration:g} s: amplitude {gait['realized_amp_deg']:.2f} deg "
        f"(commanded {limit['commanded_amp_deg']:g}), phase lag {gait['phase_lag_deg']:.2f} deg, "
        f"tracking error {payload['tracking_rms_deg']:.2f} deg RMS over {payload['steady_samples']} steady samples"
    )
    return _emit(args, payload, text, session)


def _motor_limit_text(limit: dict) -> str:
    """One line saying whether the gait is motor-limited and the amplitude it will reach."""
    gait = f"{limit['commanded_amp_deg']:g} deg at {limit['freq_hz']:g} Hz"
    if not limit["limited"]:
        return f"{gait}: within the motor's reach (needs {limit['needed_rad_s']:.2f} of {limit['top_rad_s']:.2f} rad/s)"
    return (
        f"{gait}: motor-limited (needs {limit['needed_rad_s']:.2f} rad/s, the motor tops at "
        f"{limit['top_rad_s']:.2f}): the run reaches {limit['reach_amp_deg']:.2f} deg"
    )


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
                    print(
                        f"{s.t_ms:9d} ms  ref {s.phi_ref_deg:7.2f}  phi {s.phi_deg:7.2f} deg  duty {s.duty:6.3f}  {s.state}",
                        flush=True,
                    )
    finally:
        client.request("telemetry", 0)  # then Ctrl-C goes on to main: "interrupted", exit 130
    return 0


def register(sub) -> None:
    """Adds `drive ...` to the landfish parser."""
    p = sub.add_parser("drive", help="talk to the tail drive (a RedBoard, or an emulated one)")
    actions = p.add_subparsers(dest="action", required=True, parser_class=Parser)
    for name, help_text in (
        ("status", "identify and print the drive's state"),
        ("params", "print every drive parameter"),
        ("calibrate", "run the end-stop centering calibration"),
        ("stop", "stop the gait, abort a calibration or clear a fault"),
    ):
        a = actions.add_parser(name, help=help_text)
        add_drive_options(a)
    a = actions.add_parser("set", help="set drive parameters: NAME=VALUE ...")
    a.add_argument("assignments", nargs="+", metavar="NAME=VALUE")
    a.add_argument("--save", action="store_true", help="also keep them in EEPROM")
    add_drive_options(a)
    a = actions.add_parser("run", help="run the sine gait (calibrating first unless --no-calibrate)")
    a.add_argument("--freq", type=float, metavar="HZ")
    a.add_argument("--amp-deg", type=float, metavar="DEG")
    a.add_argument("--beta", type=float, metavar="RAD")
    a.add_argument("--duration", type=float, default=10.0, metavar="S", help="gait time on the drive's clock")
    a.add_argument("--telemetry-hz", type=int, default=100)
    a.add_argument("--no-calibrate", action="store_true")
    add_drive_options(a)
    a = actions.add_parser("monitor", help="print telemetry until Ctrl-C")
    a.add_argument("--telemetry-hz", type=int, default=20)
    a.add_argument("--seconds", type=float, help="stop after this many seconds")
    add_drive_options(a)
    p.set_defaults(func=cmd_drive)
