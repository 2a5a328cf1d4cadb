"""`landfish logs info|parse|download`: thin wrappers over host.logs and, for downloads, the logger client."""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from hil_sim.errors import LandfishError
from host.board_session import open_logger
from host.cli.common import Parser, add_logger_options, print_json
from host.digest import run_digest
from host.logger_client import DownloadError, UnsafeNameError
from host.logs import read_log
from host.logs.export import export


def _strict(args, log) -> None:
    """With --strict, anything short of a complete, verified log is an error."""
    if args.strict and not log.report.clean:
        findings = "; ".join(line for line in log.report.lines()[1:]) or "not clean"
        raise LandfishError(f"{args.file}: the log is not complete and verified: {findings}")


def _info_payload(args, log) -> dict:
    report = log.report
    streams = {
        name: {"records": len(s), "record_bytes": s.schema.size, "columns": list(s.columns())} for name, s in log.streams.items()
    }
    return {
        "file": str(args.file),
        "header": log.header.summary(),
        "duration_s": report.duration_s,
        "samples": report.records,
        "streams": streams,
        "events": len(log.events),
        "checksum": report.checksum,
        "checksum_ok": report.checksum_ok,
        "file_crc32": report.as_dict()["file_crc32"],
        "has_trailer": report.has_trailer,
        "end_reason": report.end_reason,
        "skipped_bytes": report.skipped_bytes,
        "bad_blocks": report.bad_blocks,
        "seq_gaps": report.seq_gaps,
        "missing_blocks": report.missing_blocks,
        "dropped_records": report.dropped_records,
        "torn_tail_bytes": report.torn_tail_bytes,
        "clean": report.clean,
        "report": report.as_dict(),
    }


def _info_text(args, log) -> str:
    h = log.header
    started = h.rtc.isoformat() if h.rtc else "unknown (the RTC had lost its time)"
    rate = f"{h.rate_hz:g} Hz" if h.rate_hz else "rate unknown"
    imus = f"IMUs every {h.imu_decimation} ticks" if h.imu_decimation else "IMU rate unknown"
    meta = " ".join(f"{k}={v}" for k, v in h.meta.items()) or "(none)"
    lines = [
        f"{args.file}: landfish log v{h.version} from {h.board} fw {h.fw} build {h.build}, log {h.log_id:08x}",
        f"started: {started}; {rate}, {imus}",
        f"trial: {meta}",
        f"duration: {log.report.duration_s:.3f} s; records: "
        + ", ".join(f"{name} {n}" for name, n in log.report.records.items()),
    ]
    return "\n".join(lines + log.report.lines())


def cmd_download(args) -> int:
    """Fetch logs from the logger into --out, each verified end to end; one line per file."""
    if not args.names and not args.all:
        raise LandfishError("name the logs to download (see `landfish logger ls`) or give --all")
    results, failures = [], []
    with open_logger(args.port, args.rig, args.rig_sets, record=args.record) as session:
        client = session.client
        listed = {e.name: e for e in client.ls()}
        wanted = list(listed) if args.all else args.names
        missing = [n for n in wanted if n not in listed]
        if missing:
            raise LandfishError(f"the logger has no log named {', '.join(missing)} (see `landfish logger ls`)")
        for name in wanted:
            entry = listed[name]
            bar = tqdm(total=entry.size, unit="B", unit_scale=True, desc=name, leave=False, disable=True if args.json else None)

            def progress(done, total, bar=bar):
                bar.update(done - bar.n)

            try:
                result = client.download(name, args.out, resume=args.resume, progress=progress, entry=entry)
            except UnsafeNameError as exc:
                failures.append({"name": name, "error": str(exc)})
                continue
            except DownloadError as exc:
                failures.append({"name": name, "error": str(exc)})
                break  # the link is gone or the card misbehaves: the next file would fare no better
            finally:
                bar.close()
            results.append(result)
            if not args.json:
                print(result.line(), flush=True)
    if args.json:
        print_json(
            {
                "out": str(args.out),
                "downloaded": [
                    {
                        "name": r.name,
                        "path": str(r.path),
                        "size": r.size,
                        "verified": r.verified,
                        "checksum": r.checksum,
                        "crc32": f"{r.crc32:08x}" if r.crc32 is not None else None,
                        "resumed_from": r.resumed_from,
                        "chunks": r.chunks,
                        "retransmissions": r.retransmissions,
                        "seconds": r.seconds,
                        "bytes_per_s": r.bytes_per_s,
                        "note": r.note,
                        "digest": run_digest(r.path.read_bytes()),  # equal digests, equal logs
                    }
                    for r in results
                ],
                "failed": failures,
            }
        )
    if failures:
        raise LandfishError("; ".join(f["error"] for f in failures))
    return 0


def cmd_logs(args) -> int:
    if args.logs_action == "download":
        return cmd_download(args)
    # A bar while the reader scans (on a terminal): a long file of bad blocks takes a while.
    with tqdm(
        unit="B", unit_scale=True, desc=f"scanning {args.file.name}", leave=False, disable=True if args.json else None
    ) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        log = read_log(args.file, progress=progress)
    if args.logs_action == "info":
        payload = _info_payload(args, log)
        if args.json:
            print_json(payload)
        else:
            print(_info_text(args, log))
        _strict(args, log)
        return 0
    _strict(args, log)
    out = export(log, args.out, args.stream)
    rows = len(log.streams[args.stream]) if args.stream else sum(log.report.records.values())
    if args.json:
        payload = _info_payload(args, log)
        payload.update({"out": str(out), "rows": rows, "stream": args.stream})
        print_json(payload)
    else:
        print(f"wrote {out}: {rows} rows ({args.stream or 'all streams'})")
        for line in log.report.lines()[1:]:
            print(line)
    return 0


def register(sub) -> None:
    """Add the `logs` commands to the landfish parser."""
    p = sub.add_parser("logs", help="read logger files: header, checks, export to CSV or parquet")
    actions = p.add_subparsers(dest="logs_action", required=True, parser_class=Parser)
    a = actions.add_parser("info", help="the header, duration, records, gaps, skipped bytes and checksum of a log")
    a.add_argument("file", type=Path, metavar="FILE")
    a.add_argument("--strict", action="store_true", help="exit 1 unless the log is complete and verified")
    a.add_argument("--json", action="store_true")
    a = actions.add_parser("parse", help="decode a log into a CSV or parquet table (raw and SI columns)")
    a.add_argument("file", type=Path, metavar="FILE")
    a.add_argument("--out", required=True, type=Path, metavar="FILE.csv|FILE.parquet")
    a.add_argument("--stream", metavar="NAME", help="one stream's own columns (default: every stream, in time order)")
    a.add_argument("--strict", action="store_true", help="refuse a log that is not complete and verified")
    a.add_argument("--json", action="store_true")
    a = actions.add_parser("download", help="fetch logs from the logger, each verified against its CRC-32")
    a.add_argument("names", nargs="*", metavar="NAME", help="logs to fetch (see `landfish logger ls`)")
    a.add_argument("--all", action="store_true", help="every log on the card")
    a.add_argument("--resume", action="store_true", help="continue from the NAME.part an interrupted download left")
    a.add_argument("--out", required=True, type=Path, metavar="DIR", help="folder to write the logs into")
    add_logger_options(a)
    p.set_defaults(func=cmd_logs)
