"""The longest card stall the logger rides out: the real Mega ELF logging at 200 Hz with both IMUs on every tick, the
wheels turning, and one block write whose busy lasts the stall (the SD card model's card_stall_ms, at a chosen rig
time), found by bisection on the stall's length in emulated time.

A stall is survived when the log lost nothing: zero overruns in the stop reply, no record dropped (the data blocks'
running counts and the trailer's), no card_slow event, the samples evenly spaced with no gap; and, survived or not,
the log must verify (every block's CRC-16, the CRC-32 chain, the download against the logger's CRC-32) and the wheel
counts at rest afterwards must be the truth. Beyond the limit the lost ticks must be counted the same way by the
stop reply, the card_slow events and the reader (records dropped = ticks lost x 3), and equal the gap in the samples.

    .venv/bin/python benchmarks/bench_card_stall.py [--low-ms 0] [--high-ms 550] [--resolution-ms 1] [--also 250,500]

Prints each trial and the longest stall survived; exit status 1 when a trial corrupted or miscounted anything.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet  # noqa: E402
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions  # noqa: E402
from host.board_session import connect_logger  # noqa: E402
from host.logs import parse_log  # noqa: E402

CPR = 20480
RATE_HZ = 200
STALL_AT_S = 2.0  # rig time of the stall: about 1.3 s into the log, the ring long in its steady state
MOVE_S = (1.0, 2.9)  # rig times the wheels turn (through the stall), then ramp down in 0.2 s and rest
REST_S = 3.3  # a rig time the wheels stand still, before the log ends
RUN_AT_S = 1.2  # the RUN edge, which aligns the firmware's clock with the rig's
AFTER_S = 1.0  # logging goes on at least this long after the stall (the ring drains in a few milliseconds)
PERIOD_US = 1_000_000 // RATE_HZ
JITTER_US = 25


def stall_trial(stall_ms: float, tmp: Path) -> dict:
    """One log with one stall of stall_ms at STALL_AT_S: what was lost and whether everything still checks out."""
    options = LoggerRigOptions(card_stall_ms=stall_ms, card_stall_at_s=STALL_AT_S) if stall_ms else LoggerRigOptions()
    rig = LoggerRig(options)
    wall = time.perf_counter()
    with rig, connect_logger(rig) as session:
        client = session.client
        for name, value in (("sample_hz", RATE_HZ), ("imu_div", 1), ("file_mb", 1)):
            client.set(name, value)
        started = client.start("STALL")
        if rig.time_s >= RUN_AT_S:
            raise RuntimeError(f"the log started at {rig.time_s:.3f} s, after the script's {RUN_AT_S} s")
        rig.wheels = WheelSet(
            [WheelEncoder(SpeedProfile.trapezoids([(MOVE_S[1] - MOVE_S[0], w)], MOVE_S[0], 0.2), CPR) for w in (9.0, -7.5, 6.0)]
        )
        rig.set_run(1, at_s=RUN_AT_S)
        rig.step_to(max(STALL_AT_S + stall_ms * 1e-3 + AFTER_S, REST_S + 0.2))
        stopped = client.stop()
        result = client.download(started["file"], tmp)
        stalls = list(rig.stalls_done)
        log = parse_log(result.path.read_bytes())
        rest_truth = rig.wheel_counts_at(REST_S)
    enc = log["enc"]
    t_us = enc.raw["t_us"].astype(np.int64)
    steps = np.diff(t_us)
    gap_ticks = int(np.sum(np.round(steps[steps > PERIOD_US + JITTER_US] / PERIOD_US) - 1))
    slow = [e for e in log.events if e.kind == "error" and e.code == "card_slow"]
    report = log.report
    logged = np.array([int(enc.raw[f"wheel_{n}_counts"][-1]) for n in ("fl", "fr", "r")])
    out = {
        "stall_ms": stall_ms,
        "stalls": len(stalls),
        "stall_at_s": stalls[0] if stalls else None,
        "overruns": int(stopped["overruns"]),
        "gap_ticks": gap_ticks,
        "card_slow_ticks": sum(int(e.value) for e in slow),
        "card_slow_events": len(slow),
        "dropped_records": report.dropped_records,
        "samples": len(enc),
        "verified": bool(result.verified),
        "clean": bool(report.clean),
        "bad_blocks": report.bad_blocks,
        "counts_at_rest_ok": bool(np.array_equal(logged, rest_truth)),
        "wall_s": time.perf_counter() - wall,
    }
    out["survived"] = out["overruns"] == 0 and out["gap_ticks"] == 0 and out["dropped_records"] == 0 and not slow
    problems = []
    if stall_ms and (out["stalls"] != 1 or not STALL_AT_S <= out["stall_at_s"] < STALL_AT_S + 0.05):
        problems.append(f"the card stalled {out['stalls']} times (at {stalls}), not once just after {STALL_AT_S} s")
    if not (out["verified"] and out["clean"] and out["bad_blocks"] == 0):
        problems.append(f"the log does not verify: {'; '.join(report.lines())}")
    if not out["counts_at_rest_ok"]:
        problems.append(f"wheel counts at rest {logged.tolist()}, the truth {rest_truth.tolist()}")
    if not out["overruns"] == out["gap_ticks"] == out["card_slow_ticks"] or out["dropped_records"] != 3 * out["overruns"]:
        problems.append(
            f"lost ticks miscounted: stop reply {out['overruns']}, gap {out['gap_ticks']}, card_slow "
            f"{out['card_slow_ticks']}, records dropped {out['dropped_records']} (3 a tick)"
        )
    out["problems"] = problems
    return out


def describe(r: dict) -> str:
    lost = (
        "nothing lost"
        if r["survived"]
        else (
            f"{r['overruns']} ticks lost (gap {r['gap_ticks']}, card_slow "
            f"{r['card_slow_ticks']}, {r['dropped_records']} records dropped)"
        )
    )
    checks = "log verified, counts at rest exact" if not r["problems"] else "PROBLEMS: " + "; ".join(r["problems"])
    return f"  stall {r['stall_ms']:6.1f} ms: {lost}; {checks}  ({r['wall_s']:.1f} s wall)"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--low-ms", type=float, default=0.0, help="a stall known to be survived (default 0)")
    p.add_argument(
        "--high-ms",
        type=float,
        default=550.0,
        help="a stall known to lose samples (default 550, below the firmware's 600 ms busy timeout)",
    )
    p.add_argument("--resolution-ms", type=float, default=1.0, help="stop bisecting at this width (default 1 ms)")
    p.add_argument(
        "--also",
        default="250,500",
        help="stalls to report besides (default 250,500: the SD spec's SDHC limit and SdFat users' worst case)",
    )
    args = p.parse_args(argv)
    bad = 0
    print(f"card stall at {RATE_HZ} Hz with both IMUs every tick, wheels turning; one stall at rig time {STALL_AT_S} s:")
    with tempfile.TemporaryDirectory(prefix="landfish-stall-") as tmp:

        def trial(ms: float) -> dict:
            nonlocal bad
            r = stall_trial(ms, Path(tmp))
            bad += bool(r["problems"])
            print(describe(r), flush=True)
            return r

        for ms in [float(x) for x in args.also.split(",") if x.strip()]:
            trial(ms)
        low, high = args.low_ms, args.high_ms
        if not trial(high)["survived"] and trial(low)["survived"]:
            while high - low > args.resolution_ms:
                mid = round((low + high) / 2, 3)
                if trial(mid)["survived"]:
                    low = mid
                else:
                    high = mid
            print(
                f"longest stall survived: {low:g} ms (at {high:g} ms the first tick is lost), bisected to "
                f"{args.resolution_ms:g} ms in emulated time"
            )
        else:
            print(f"no bisection: {high:g} ms must lose ticks and {low:g} ms must not")
            bad += 1
    if bad:
        print(f"{bad} trial(s) with problems")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
