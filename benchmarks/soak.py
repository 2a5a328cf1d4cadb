"""A soak of the logger: minutes of emulated logging (default an hour) at 500 Hz with both IMUs on every tick and the
three wheels turning, then the log downloaded over the emulated serial link and checked against the rig's truth.

The real Mega ELF runs in the logger rig alone (the fastest rig in emulated seconds per wall second), its wheels on
the LS7366R counters, on a 4 GiB card with 32 KiB clusters. The wheels roll forward and back at about 0.4 m/s (the
paper's speeds), three different speeds so their edges never line up, with a short rest after every move. It passes
when:
- the logger overran nothing (its stop reply, the trailer's drop count, the data blocks' running drop counts);
- the download verified the whole file against the CRC-32 the logger computed while writing it, and that CRC-32 is
  the one the stop reply gave;
- the log is clean (every block's CRC-16, the CRC-32 chain, the trailer) and its samples are the truth in number:
  rate x logging time (within the tick before the first and the one the stop cut), evenly spaced with no gap, both
  IMUs on every tick;
- at every rest the logged wheel counts are exactly the counts the wheels turned (the rig's truth), so not one edge
  of the hour was lost or doubled.

    .venv/bin/python benchmarks/soak.py [--minutes 60] [--rate-hz 500] [--imu-div 1] [--slice-ms 1]
                                        [--rig-set NAME=VALUE ...] [--keep DIR] [--json]

Exit status 0 when every check passed, 1 when one failed (each failure is printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil_sim.errors import LandfishError  # noqa: E402
from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet  # noqa: E402
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions  # noqa: E402
from host.board_session import (
    connect_logger,  # noqa: E402
    parse_rig_sets,  # noqa: E402
)
from host.logs import parse_log  # noqa: E402

CPR = 20480
WHEEL_RAD_S = 11.4  # 0.40 m/s on the 70 mm wheels: 37,200 edges/s per wheel
WHEEL_SHARES = (1.0, 0.97, 0.94)  # the three wheels' speeds, so their edges do not line up
RAMP_S = 0.2
RUN_AFTER_S = 0.05  # the RUN edge after the log's start, which aligns the firmware's clock with the rig's
MOVES_AFTER_S = 0.3  # the wheels start after the first samples, so the log's counts start from the truth's 0
PROGRESS_EVERY_S = 60.0
CARD_MB, CARD_CLUSTER_KIB = 4096, 32  # a real 4 GB SDHC card
JITTER_US = 25  # a tick's t_us may wait behind another interrupt (tests/test_logger_emulated.py)


class SoakError(LandfishError):
    """The soak could not run (its settings, or the rig)."""


@dataclasses.dataclass
class Rest:
    """A stretch of rig time when every wheel stands still (its counts then are exact, whatever the latch delay)."""

    from_s: float
    to_s: float


def soak_wheels(start_s: float, duration_s: float) -> tuple[WheelSet, list[Rest]]:
    """The three wheels' script from start_s for about duration_s: forward, rest, back, rest, ... and the rests.

    A move lasts up to 14 s and a rest up to 1 s (less in a short soak, so it still has several of each).
    """
    move_s = min(14.0, max(0.5, duration_s / 6))
    rest_s = min(1.0, max(0.4, duration_s / 20))
    moves, rests, t = [], [], start_s
    sign = 1.0
    while t + move_s + rest_s <= start_s + duration_s:
        moves += [(move_s, sign), (rest_s, 0.0)]
        t += move_s + rest_s
        rests.append(Rest(t - rest_s + RAMP_S + 0.05, t - 0.05))  # the ramp down ends RAMP_S into the rest
        sign = -0.8 * sign if sign > 0 else 1.0
    wheels = WheelSet(
        [
            WheelEncoder(SpeedProfile.trapezoids([(d, s * WHEEL_RAD_S * share) for d, s in moves], start_s, RAMP_S), CPR)
            for share in WHEEL_SHARES
        ]
    )
    return wheels, rests


def file_mb_for(duration_s: float, rate_hz: int, imu_div: int) -> int:
    """The preallocated file's size for the log: header, records at 478 payload bytes a block, trailer, and slack."""
    record_bytes = 1 + 19 + 2 * (1 + 23) / imu_div  # each tick's enc record, and the IMU records with their tags
    blocks = duration_s * rate_hz * record_bytes / (478 - 2 * (1 + 23)) + 64
    return int(math.ceil(blocks * 512 * 1.05 / 2**20)) + 1


def unwrapped_us(t_us: np.ndarray) -> np.ndarray:
    """t_us (wrapping at 2^32, every 71.6 min) as a steady int64 count from its first value."""
    steps = np.diff(t_us.astype(np.int64)) % 2**32
    return int(t_us[0]) + np.concatenate([[0], np.cumsum(steps)])


def run(
    minutes: float,
    rate_hz: int = 500,
    imu_div: int = 1,
    keep: Path | None = None,
    slice_ms: float = 1.0,
    rig_sets: dict | None = None,
    report=print,
) -> dict:
    """One soak: log for `minutes` of emulated time, download, check. Returns its figures and failures.

    rig_sets: more logger rig settings (LoggerRigOptions names), e.g. card stalls to soak through.
    """
    duration_s = minutes * 60.0
    if not (duration_s >= 1.0 and math.isfinite(duration_s)):
        raise SoakError(f"--minutes must be at least 1/60 (one emulated second), not {minutes}")
    file_mb = file_mb_for(duration_s, rate_hz, imu_div)
    if file_mb > 1024:
        raise SoakError(f"a {minutes} min log at {rate_hz} Hz needs {file_mb} MiB, more than the logger's 1024 MiB file")
    with tempfile.TemporaryDirectory(prefix="landfish-soak-") as tmp:
        out = keep or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        return _soak(out, bool(keep), duration_s, rate_hz, imu_div, file_mb, slice_ms, rig_sets, report)


def _soak(
    out: Path,
    keep: bool,
    duration_s: float,
    rate_hz: int,
    imu_div: int,
    file_mb: int,
    slice_ms: float,
    rig_sets: dict | None,
    report,
) -> dict:
    """run() in the folder out (the card image there too when keep)."""
    minutes = duration_s / 60
    options = LoggerRigOptions(
        card_mb=CARD_MB, card_cluster_kib=CARD_CLUSTER_KIB, slice_ms=slice_ms, card_image=str(out / "card.img") if keep else ""
    ).with_overrides(rig_sets or {})
    figures: dict = {"minutes": minutes, "rate_hz": rate_hz, "imu_div": imu_div, "slice_ms": slice_ms, "file_mb": file_mb}
    wall0 = time.perf_counter()
    with LoggerRig(options) as rig, connect_logger(rig) as session:
        rig.sensors.keep_history = False  # an hour of 1 ms slices would keep 3.6 million rows of sensor values
        client = session.client
        for name, value in (("sample_hz", rate_hz), ("imu_div", imu_div), ("file_mb", file_mb)):
            client.set(name, value)
        t_start_sent = rig.time_s
        started = client.start("SOAK")
        t_started = rig.time_s  # the reply came: sampling runs (its first tick one period after it began)
        t0 = math.ceil(rig.time_s * 1000) / 1000  # the rig stands still between the client's waits: script from here
        wheels, rests = soak_wheels(t0 + MOVES_AFTER_S, duration_s - MOVES_AFTER_S - 0.1)
        rig.wheels = wheels
        rig.set_run(1, at_s=t0 + RUN_AFTER_S)
        report(
            f"soak: {minutes:g} emulated min at {rate_hz} Hz, IMUs every {imu_div} tick(s), into {started['file']} "
            f"({file_mb} MiB preallocated); {len(rests)} rests",
            flush=True,
        )
        wall_log = time.perf_counter()
        t = t0
        while t < t0 + duration_s:
            t = min(t + PROGRESS_EVERY_S, t0 + duration_s)
            rig.step_to(t)
            done = t - t0
            speed = done / (time.perf_counter() - wall_log)
            report(f"  {done:7.0f} emulated s logged, {speed:.2f} emulated s per wall s", flush=True)
        log_wall_s = time.perf_counter() - wall_log
        t_stop_sent = rig.time_s  # the stop request goes out now
        stopped = client.stop()
        t_stopped = rig.time_s
        logging_s = t_stop_sent - t_started
        t_dl = rig.time_s
        wall_dl = time.perf_counter()
        result = client.download(started["file"], out / "download")
        download_s, download_wall_s = rig.time_s - t_dl, time.perf_counter() - wall_dl
        data = result.path.read_bytes()
        log = parse_log(data)
        commands = (t_start_sent, t_started, t_stop_sent, t_stopped)
        figures.update(check(log, rig, stopped, result, rests, t0, commands, rate_hz, imu_div))
    figures.update(
        {
            "logging_emulated_s": round(logging_s, 3),
            "logging_wall_s": round(log_wall_s, 1),
            "logging_speed": round((t - t0) / log_wall_s, 3),
            "download_bytes": len(data),
            "download_emulated_s": round(download_s, 2),
            "download_wall_s": round(download_wall_s, 1),
            "download_line_share": round(len(data) / (download_s * 100_000), 3),
            "wall_s": round(time.perf_counter() - wall0, 1),
        }
    )
    return figures


def check(
    log, rig, stopped: dict, result, rests: list[Rest], t0: float, commands: tuple[float, ...], rate_hz: int, imu_div: int
) -> dict:
    """The soak's log against the logger's own figures and the rig's truth: figures and a list of failures.

    commands: rig times the start request went out and its reply came, the stop request went out and its reply came.
    """
    t_start_sent, t_started, t_stop_sent, t_stopped = commands
    failures = []
    report = log.report
    enc = log["enc"]
    samples = len(enc)
    period_us = 1_000_000 / rate_hz
    t_us = unwrapped_us(enc.raw["t_us"])
    steps = np.diff(t_us)
    gaps = int(np.sum(steps > period_us + JITTER_US))
    sampled_s = (t_us[-1] - t_us[0]) * 1e-6 + 1 / rate_hz  # one period per sample
    figures = {
        "samples": samples,
        "sampled_s": round(sampled_s, 6),
        "overruns": int(stopped["overruns"]),
        "dropped_records": report.dropped_records,
        "download_verified": bool(result.verified),
        "crc32": f"{report.file_crc32:08x}" if report.file_crc32 is not None else None,
        "log_clean": bool(report.clean),
        "gaps": gaps,
        "max_step_us": int(steps.max()) if steps.size else 0,
        "imu_head": report.records.get("imu_head", 0),
        "imu_tail": report.records.get("imu_tail", 0),
    }
    if figures["overruns"] or report.dropped_records or report.drops:
        failures.append(f"overruns {figures['overruns']}, records dropped {report.dropped_records}")
    if not result.verified:
        failures.append(f"the download did not verify: {result.note or result.checksum}")
    if figures["crc32"] != str(stopped["crc32"]).lower():
        failures.append(f"the file's CRC-32 {figures['crc32']} is not the stop reply's {stopped['crc32']}")
    if not report.clean:
        failures.append("the log is not clean: " + "; ".join(report.lines()))
    if samples != int(stopped["samples"]):
        failures.append(f"{samples} samples in the log, the logger counted {stopped['samples']}")
    if gaps or (steps.size and steps.min() < period_us - JITTER_US):
        failures.append(f"samples not evenly spaced: {gaps} gaps, steps {steps.min()}..{steps.max()} us")
    imus = math.ceil(samples / imu_div)
    if not figures["imu_head"] == figures["imu_tail"] == imus:
        failures.append(f"IMU records {figures['imu_head']} and {figures['imu_tail']}, expected {imus} each")
    rises = [e for e in log.events if e.kind == "run_edge" and e.value == 1]
    if not rises:
        failures.append("no RUN edge in the log: its clock cannot be aligned with the rig's")
        rest_samples = exact = 0
    else:
        offset_us = int(rises[0].t_us) - round((t0 + RUN_AFTER_S) * 1e6)  # firmware minus rig time
        t_rig = (t_us - t_us[0] + int(enc.raw["t_us"][0]) - offset_us) * 1e-6
        # Samples = rate x the time sampling ran, which the host's commands pin down: the first tick comes one period
        # after `start` began sampling (before its reply), the last one before the logger closed the log (the stop
        # reply) and at most a period before the stop request went out.
        figures["first_sample_after_start_ms"] = round((t_rig[0] - t_start_sent) * 1e3, 3)
        figures["last_sample_before_stop_ms"] = round((t_stop_sent - t_rig[-1]) * 1e3, 3)
        if (
            samples != round(rate_hz * sampled_s)
            or not (t_start_sent < t_rig[0] <= t_started + 1 / rate_hz + 1e-3)
            or not t_stop_sent - 1 / rate_hz - 1e-3 <= t_rig[-1] < t_stopped
        ):
            failures.append(
                f"{samples} samples over {sampled_s:.4f} s at {rate_hz} Hz, from {t_rig[0]:.4f} to "
                f"{t_rig[-1]:.4f} s (start sent at {t_start_sent:.4f}, answered at {t_started:.4f}, stop "
                f"sent at {t_stop_sent:.4f}, answered at {t_stopped:.4f} s)"
            )
        logged = np.stack([enc.raw[f"wheel_{n}_counts"] for n in ("fl", "fr", "r")], axis=1).astype(np.int64)
        rest_samples = exact = 0
        for rest in rests:
            at = (t_rig >= rest.from_s) & (t_rig <= rest.to_s)
            truth = rig.wheel_counts_at(rest.from_s)
            rest_samples += int(at.sum())
            exact += int(np.all(logged[at] == truth, axis=1).sum())
            if not at.any():
                failures.append(f"no sample in the rest at {rest.from_s:.1f} s")
        if exact != rest_samples:
            failures.append(f"{rest_samples - exact} of {rest_samples} samples at rest are not the wheels' true counts")
        travelled = np.abs(np.diff(logged, axis=0)).sum(axis=0)
        figures["wheel_edges_counted"] = [int(v) for v in travelled]
        if np.any(travelled < 1000 * sampled_s):
            failures.append(f"the wheels hardly turned: {travelled.tolist()} counts")
    figures.update({"rests": len(rests), "rest_samples": rest_samples, "rest_samples_exact": exact, "failures": failures})
    return figures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=60.0, help="emulated minutes of logging (default 60)")
    p.add_argument("--rate-hz", type=int, default=500, help="sample rate (default 500)")
    p.add_argument("--imu-div", type=int, default=1, help="IMUs read every this many ticks (default 1: every tick)")
    p.add_argument(
        "--slice-ms",
        type=float,
        default=1.0,
        help="the rig's lock-step slice (default 1 ms); the sensor "
        "models update once a slice, the wheel edges keep their exact cycles whatever it is",
    )
    p.add_argument(
        "--rig-set",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        dest="rig_sets",
        help="a logger rig setting (repeatable), e.g. card_stall_ms=200 --rig-set card_stall_every=500",
    )
    p.add_argument("--keep", type=Path, help="keep the card image and the downloaded log in this folder")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object at the end")
    args = p.parse_args(argv)
    try:
        figures = run(args.minutes, args.rate_hz, args.imu_div, args.keep, args.slice_ms, parse_rig_sets(args.rig_sets))
    except LandfishError as exc:
        print(f"soak: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("soak: interrupted", file=sys.stderr)
        return 130
    for name, value in figures.items():
        if name != "failures":
            print(f"{name}: {value}")
    for failure in figures["failures"]:
        print(f"FAILED: {failure}")
    print("soak: " + ("ok" if not figures["failures"] else f"{len(figures['failures'])} check(s) failed"))
    if args.json:
        print(json.dumps(figures))
    return 1 if figures["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
