"""`landfish logger ...`: thin wrappers over the logger client (status, params, trials, the card's logs, clock, tests),
on a port or an emulated logger (host/board_session.py)."""

from __future__ import annotations

import time

from hil_sim.errors import InputError, LandfishError
from host.board_session import open_logger
from host.cli.common import Parser, add_logger_options, print_json
from host.digest import run_digest
from host.logger_client import UnsafeNameError, safe_log_name


def _emit(args, payload: dict, text: str, session) -> int:
    if session.rig is not None:
        payload["truth"] = session.rig.truth()
    if args.json:
        print_json(payload)
    else:
        print(text)
    return 0


def _pairs(fields: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in fields.items())


def _assignments(items: list[str]) -> list[tuple[str, float]]:
    out = []
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise InputError(f"logger set expects NAME=VALUE, got '{item}'")
        try:
            out.append((name.strip(), float(text)))
        except ValueError:
            raise InputError(f"logger set {name}: '{text}' is not a number") from None
    return out


def _entry_text(e) -> str:
    try:
        safe_log_name(e.name)
        name, note = e.name, ""
    except UnsafeNameError:
        name, note = repr(e.name), "  (not a plain 8.3 name: downloads refuse it)"
    crc = f"{e.crc32:08x}" if e.crc32 is not None else "-"
    return f"{name:14s} {e.size:10d} bytes  {'complete  ' if e.complete else 'INCOMPLETE'}  crc32 {crc}{note}"


def cmd_logger(args) -> int:
    with open_logger(args.port, args.rig, args.rig_sets, record=args.record) as session:
        client = session.client
        action = args.action
        identity = client.identity.__dict__
        if action == "status":
            status = client.status()
            return _emit(args, {"identify": identity, "status": status}, _pairs(status), session)
        if action == "params":
            values = client.get()
            return _emit(args, {"params": values}, "\n".join(f"{k:22s} {v}" for k, v in values.items()), session)
        if action == "set":
            result = client.set_all(_assignments(args.assignments))  # all or nothing
            if args.save:
                client.save()
            return _emit(args, {"set": result, "saved": args.save}, _pairs(result) + (" (saved)" if args.save else ""), session)
        if action == "start":
            return _start(args, session)
        if action == "stop":
            result = client.stop()
            return _emit(args, {"stop": result}, f"stopped: {_pairs(result)}", session)
        if action == "ls":
            entries = client.ls()
            text = "\n".join(_entry_text(e) for e in entries) or "no logs on the card"
            return _emit(args, {"logs": [e.__dict__ for e in entries]}, text, session)
        if action == "rm":
            for name in args.names:
                client.rm(name)
            return _emit(args, {"removed": args.names}, f"removed {' '.join(args.names)}", session)
        if action == "rtc":
            if args.set_now and args.set is not None:
                raise InputError("give --set-now or --set UNIX_S, not both")
            value = int(time.time()) if args.set_now else args.set
            result = client.rtc(value)
            when = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(result["unix_s"]))
            text = f"rtc {when} ({result['unix_s']} s)" + ("" if result["valid"] else " NOT VALID: the clock lost power")
            return _emit(args, {"rtc": result, "set": value}, text, session)
        if action == "zero":
            raw = client.zero()
            if args.save:
                client.save()
            return _emit(
                args,
                {"joint_zero_raw": raw, "saved": args.save},
                f"joint zero: {raw} counts" + (" (saved)" if args.save else ""),
                session,
            )
        if action == "selftest":
            result = client.selftest()
            bad = [k for k, v in result.items() if v != "ok"]
            text = _pairs(result) + (f"\nnot ok: {', '.join(bad)}" if bad else "\nall parts ok")
            return _emit(args, {"selftest": result, "ok": not bad}, text, session)
    raise InputError(f"unknown logger action {args.action}")


def _start(args, session) -> int:
    client = session.client
    for name, value in (
        ("amp_deg", args.amp_deg),
        ("freq_hz", args.freq),
        ("beta_rad", args.beta),
        ("sample_hz", args.sample_hz),
        ("imu_div", args.imu_div),
        ("file_mb", args.file_mb),
    ):
        if value is not None:
            client.set(name, value)
    if args.rtc_now:
        client.rtc(int(time.time()))
    started = client.start(args.trial)
    payload = {"start": started}
    text = f"logging trial {args.trial} to {started['file']} ({started['blocks']} blocks preallocated)"
    if args.seconds:
        end = client.line.now() + args.seconds
        while client.line.now() < end:
            client.poll(min(0.2, max(0.0, end - client.line.now())))
        status = payload["status"] = client.status()
        payload["stop"] = client.stop()
        text += f"\nstopped after {args.seconds:g} s: {_pairs(payload['stop'])}"
        if session.rig is not None:
            payload["digest"] = run_digest(session.rig.read_card_file(started["file"]))  # equal digests, equal logs
        if status["state"] == "FAULT":
            _emit(args, payload, text, session)
            raise LandfishError(
                f"the logger faulted during the trial: {status['fault']} (what it wrote before is on "
                f"the card: `landfish logger ls`)"
            )
    return _emit(args, payload, text, session)


def register(sub) -> None:
    """Add `landfish logger ...` to the landfish parser."""
    p = sub.add_parser("logger", help="talk to the logger (a Mega 2560, or an emulated one)")
    actions = p.add_subparsers(dest="action", required=True, parser_class=Parser)
    for name, help_text in (
        ("status", "identify and print the logger's state, counts, card and sensors"),
        ("params", "print every logger parameter"),
        ("stop", "close the open log (or clear a fault)"),
        ("ls", "list the logs on the card"),
        ("selftest", "probe the card, the joint encoder, both IMUs and the RTC"),
    ):
        add_logger_options(actions.add_parser(name, help=help_text))
    a = actions.add_parser("set", help="set logger parameters: NAME=VALUE ...")
    a.add_argument("assignments", nargs="+", metavar="NAME=VALUE")
    a.add_argument("--save", action="store_true", help="also keep them in EEPROM")
    add_logger_options(a)
    a = actions.add_parser("start", help="start logging a trial (the trial's metadata first)")
    a.add_argument("trial", metavar="TRIAL_ID", help="the trial's id, recorded in the log header (A-Z a-z 0-9 . _ -)")
    a.add_argument("--amp-deg", type=float, metavar="DEG")
    a.add_argument("--freq", type=float, metavar="HZ")
    a.add_argument("--beta", type=float, metavar="RAD")
    a.add_argument("--sample-hz", type=int, metavar="HZ")
    a.add_argument("--imu-div", type=int, metavar="N")
    a.add_argument("--file-mb", type=int, metavar="MIB")
    a.add_argument("--rtc-now", action="store_true", help="set the logger's clock from this computer's first")
    a.add_argument("--seconds", type=float, metavar="S", help="log for S seconds, then stop (one whole trial)")
    add_logger_options(a)
    a = actions.add_parser("rm", help="delete logs from the card")
    a.add_argument("names", nargs="+", metavar="NAME")
    add_logger_options(a)
    a = actions.add_parser("rtc", help="read the shield's clock, or set it")
    a.add_argument("--set-now", action="store_true", help="set it to this computer's time (UTC)")
    a.add_argument("--set", type=int, metavar="UNIX_S", help="set it to seconds since 1970 (UTC)")
    add_logger_options(a)
    a = actions.add_parser("zero", help="take the joint encoder's reading now as the tail's centre")
    a.add_argument("--save", action="store_true", help="also keep it in EEPROM")
    add_logger_options(a)
    p.set_defaults(func=cmd_logger)
