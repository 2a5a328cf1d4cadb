"""Logger firmware figures in the emulated rig (cycle-exact): the wheel edge rate it keeps up with, its top sample rate,
and download throughput.

1. Edge rate, for each wheel decoder (the port K pin-change interrupt, then the three LS7366R counters): all three
   wheel encoders turning together at the same edge rate (within a few per cent, so their edges do not line up),
   logging at 200 Hz with both IMUs every tick; a rate passes when no count is missed (the counts at rest afterwards
   are the rig's truth) and nothing overran. Also printed: the share of samples whose counts are exactly the truth at
   one constant latch delay, the sample times' jitter, and the CPU's busy share while the wheels turn (cycles not
   spent asleep in idle mode).
2. Sample rate: the highest sample_hz (IMUs every tick, wheels turning) with zero overruns at the right period.
3. Download: a 1 MiB log on the card fetched over the 1,000,000 baud link, as a fraction of the line rate
   (100,000 bytes per emulated second at 8N1), on a 4 GiB card with 32 KiB clusters and a 64 MiB one with 512-byte
   clusters: over the transfer (the first request to the last chunk verified) and over the whole download call (its
   `ls` and the host's CRC-32 check too). Also the emulated cycles per byte on the wire, replies included: 160 at
   1,000,000 baud 8N1 when the link never idles (the bridge corrects simavr 1.6, which counted a parity bit 8N1 does
   not have), so 4 KiB chunks with their reply lines can reach at most 4096 / 4167 = 0.983 of the line rate; and the
   transmit interrupt's cycles a byte, from its entry (the interrupt response included) to the end of its RETI.
Logs are read from the card image with mtools (the serial download is measured on its own in 3).

    .venv/bin/python benchmarks/bench_logger.py [--quick] [--edge-rates R1,R2,...] [--simavr-irq]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tools/

from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet  # noqa: E402
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions, make_card_image, mtools  # noqa: E402
from host.board_session import connect_logger  # noqa: E402
from host.logger_client import CHUNK_MAX as CODEC_CHUNK_MAX  # noqa: E402
from host.logs import parse_log  # noqa: E402
from tools.logfmt_tool import sample_logs  # noqa: E402

CPR = 20480
RUN_AFTER_S = 0.2  # the RUN edge, after the log has started (emulated seconds)
MOVE_AFTER_S = 0.5  # the wheels start turning
RAMP_S = 0.2
HOLD_S = 1.0
LINE_BYTES_S = 100_000
F_CPU_HZ = 16_000_000
USART0_UDRE_VECTOR = 26  # the transmit interrupt (avr-libc <avr/iom2560.h>), one per byte sent
OPTIONS = {"simavr_irq": False}  # --simavr-irq: simavr 1.6's own interrupt timing (zero-cycle entry and wake-up)


def make_rig(**kwargs) -> LoggerRig:
    rig = LoggerRig(**kwargs)
    if OPTIONS["simavr_irq"]:
        rig.chip.set_irq_timing(False)
    return rig


def run_trial(
    wheels_from: Callable[[float], WheelSet], sample_hz: int, end_after_s: float, tmp: Path, wheel_counters: str = "ls7366r"
):
    """A trial: the log started, then (timed from there, so the host's wall-clock set-up cannot race the emulated
    clock) the RUN edge, the wheels from wheels_from(start_s), the stop at end_after_s.
    Returns (log, stop reply, rig, emulated s per wall s while logging, rig time of the RUN edge, CPU busy share
    while the wheels held their speed)."""
    rig = make_rig(options=LoggerRigOptions(wheel_counters=wheel_counters))
    with connect_logger(rig) as session:
        client = session.client
        for name, value in (("sample_hz", sample_hz), ("imu_div", 1), ("file_mb", 2)):
            client.set(name, value)
        started = client.start("BENCH")
        t0 = rig.time_s  # the rig is on the virtual clock: it stands still until stepped, the wheels at rest, count 0
        rig.wheels = wheels_from(t0 + MOVE_AFTER_S)
        rig.set_run(1, at_s=t0 + RUN_AFTER_S)
        wall = time.perf_counter()
        rig.step_to(t0 + MOVE_AFTER_S + RAMP_S)
        busy_from = (rig.chip.cycle, rig.chip.run_counts.sleep_cycles)
        rig.step_to(t0 + MOVE_AFTER_S + RAMP_S + HOLD_S)  # the wheels at full speed
        busy = 1 - (rig.chip.run_counts.sleep_cycles - busy_from[1]) / (rig.chip.cycle - busy_from[0])
        rig.step_to(t0 + end_after_s)
        stopped = client.stop()
    speed = (rig.time_s - t0) / (time.perf_counter() - wall)
    rig.flush_card()
    out = tmp / "log.bin"
    mtools(["mcopy", "-n", "-o", f"::{started['file']}", str(out)], rig.image_path)
    return parse_log(out.read_bytes()), stopped, rig, speed, t0 + RUN_AFTER_S, busy


def check(log, stopped, rig, sample_hz: int, rest_from_s: float, run_at_s: float) -> dict:
    """A trial's log against the rig's truth: overruns, period, jitter, missed counts, samples exactly the truth."""
    enc = log["enc"]
    t_us = enc.raw["t_us"].astype(np.int64)
    period = 1_000_000 / sample_hz
    n = np.arange(t_us.size)
    fit_period, fit_start = np.polyfit(n, t_us, 1)
    result = {
        "overruns": int(stopped["overruns"]) + int(log.report.dropped_records),
        "period_ok": abs(fit_period - period) <= 1e-5 * period,
        "jitter_us": float(np.abs(t_us - (fit_start + fit_period * n)).max()),
    }
    rises = [e for e in log.events if e.kind == "run_edge" and e.value == 1]
    if not rises:  # the RUN edge's event was lost: the clocks cannot be aligned
        return {**result, "missed_counts": -1, "exact_share": float("nan"), "overruns": result["overruns"] or -1}
    offset = rises[0].t_us * 1e-6 - run_at_s
    t = t_us * 1e-6 - offset
    logged = np.stack([enc.raw[f"wheel_{n}_counts"] for n in ("fl", "fr", "r")], axis=1).astype(np.int64)
    logged = logged - logged[0]  # the firmware counts from the log's first sample
    # The counts are latched a fixed few microseconds from t_us: the best constant delay gives the exact share.
    best, best_lag = -1.0, 0.0
    for lag in np.arange(-10e-6, 10.01e-6, 0.25e-6):
        truth = rig.wheel_counts_at(t + lag)
        share = float(np.mean(np.all(logged == truth - truth[0], axis=1)))
        if share > best:
            best, best_lag = share, lag
    truth0 = rig.wheel_counts_at(t[0] + best_lag)
    rest = t > rest_from_s
    # Counts missed for good: what the wheels at rest afterwards read, against what they really turned.
    result["missed_counts"] = int(np.abs(logged[rest][-1] + truth0 - rig.wheel_counts_at(rest_from_s)).sum())
    result["exact_share"] = best
    return result


def describe(r: dict) -> str:
    if r["missed_counts"] < 0:
        return f"no RUN edge in the log (events lost), overruns {r['overruns']}, jitter {r['jitter_us']:.1f} us"
    return (
        f"missed counts {r['missed_counts']}, samples exactly the truth {r['exact_share']:.4f}, overruns "
        f"{r['overruns']}, period {'ok' if r['period_ok'] else 'WRONG'}, jitter {r['jitter_us']:.1f} us"
    )


def edge_rate_wheels(edges_per_s: float) -> Callable[[float], WheelSet]:
    """Wheels that ramp to edges_per_s (and 97 %, 94 % of it, the middle one backwards), hold, and stop."""
    speeds = [edges_per_s * f * 2 * math.pi / CPR for f in (1.0, 0.97, 0.94)]

    def wheels(start_s: float) -> WheelSet:
        return WheelSet(
            [
                WheelEncoder(SpeedProfile.trapezoids([(HOLD_S + RAMP_S, s * sign)], start_s, RAMP_S), CPR)
                for s, sign in zip(speeds, (1, -1, 1))
            ]
        )

    return wheels


def bench_edge_rate(rates: list[int], tmp: Path, wheel_counters: str) -> int:
    best = 0
    for rate in rates:
        rest_after_s = MOVE_AFTER_S + HOLD_S + 2 * RAMP_S
        log, stopped, rig, speed, run_at_s, busy = run_trial(edge_rate_wheels(rate), 200, rest_after_s + 0.3, tmp, wheel_counters)
        r = check(log, stopped, rig, 200, run_at_s - RUN_AFTER_S + rest_after_s, run_at_s)
        rig.close()
        ok = r["missed_counts"] == 0 and r["overruns"] == 0
        print(
            f"  {rate:7d} edges/s per wheel ({3 * rate:7d} in all, {rate * 2 * math.pi / CPR * 0.035:.2f} m/s): "
            f"{describe(r)}, CPU busy {busy:.1%}  (rig {speed:.2f}x real time)",
            flush=True,
        )
        if not ok:
            break
        best = rate
    return best


def bench_sample_rate(rates: list[int], tmp: Path) -> int:
    best = 0
    rest_after_s = MOVE_AFTER_S + HOLD_S + 2 * RAMP_S
    for hz in rates:
        log, stopped, rig, _, run_at_s, _ = run_trial(edge_rate_wheels(10_000), hz, rest_after_s + 0.3, tmp)
        r = check(log, stopped, rig, hz, run_at_s - RUN_AFTER_S + rest_after_s, run_at_s)
        rig.close()
        print(f"  {hz:5d} Hz ({stopped['samples']} samples): {describe(r)}", flush=True)
        if r["overruns"] or not r["period_ok"]:
            break
        best = hz
    return best


def reply_bytes(offset: int, length: int) -> int:
    """Bytes of the text line that comes before a chunk: "$SS ok read name=LOG00001.BIN offset=.. length=.. crc=XXXX*CCCC\n"."""
    return len(f"$00 ok read name=LOG00001.BIN offset={offset} length={length} crc=0000*0000\n")


def bench_download(tmp: Path, card_mb: int, cluster_kib: int) -> dict:
    """Fetch a 1 MiB log over the clean link: fractions of the line rate (transfer, whole call), cycles per byte sent."""
    tool = sample_logs.build(tmp)
    script = ["log_id 0x5eed3333", "board mega_logger", "fw 0.1.0", "build bench", "rate_hz 1000", "imu_decimation 1"]
    for i in range(15_000):
        script += [
            f"enc {1000 * i} {i} {-i} {i} 0 1",
            f"imu_head {1000 * i + 100} 1 2 3 4 5 6 7 8 9 3",
            f"imu_tail {1000 * i + 200} 9 8 7 6 5 4 3 2 1 3",
        ]
    script.append("close 0")
    sample_logs.write(tool, "\n".join(script) + "\n", tmp / "big.bin")
    data = (tmp / "big.bin").read_bytes()
    image = make_card_image(tmp / "card.img", card_mb, {"LOG00001.BIN": data}, cluster_kib=cluster_kib)
    out = tmp / "out"
    marks = {}
    with make_rig(image=image) as rig, connect_logger(rig) as session:

        def progress(done: int, total: int) -> None:
            if "first_s" not in marks:  # before the first request goes out
                marks["first_s"], marks["first_tx"] = rig.time_s, rig.chip.irq_counts(USART0_UDRE_VECTOR)
            if done == total:
                marks["last_s"], marks["last_tx"] = rig.time_s, rig.chip.irq_counts(USART0_UDRE_VECTOR)

        t0 = rig.time_s
        result = session.client.download("LOG00001.BIN", out, progress=progress)
        whole_s = rig.time_s - t0
    assert result.verified and result.retransmissions == 0 and (out / "LOG00001.BIN").read_bytes() == data
    (out / "LOG00001.BIN").unlink()
    transfer_s = marks["last_s"] - marks["first_s"]
    chunk = CODEC_CHUNK_MAX
    wire = len(data) + sum(reply_bytes(at, min(chunk, len(data) - at)) for at in range(0, len(data), chunk))
    tx_bytes = marks["last_tx"].entries - marks["first_tx"].entries
    return {
        "transfer": len(data) / transfer_s / LINE_BYTES_S,
        "whole": len(data) / whole_s / LINE_BYTES_S,
        "cycles_per_byte": transfer_s * F_CPU_HZ / wire,
        "bytes": len(data),
        "chunks": result.chunks,
        "tx_isr_cycles": (marks["last_tx"].cycles - marks["first_tx"].cycles) / max(tx_bytes, 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    parser.add_argument(
        "--edge-rates",
        type=lambda text: [int(r) for r in text.split(",")],
        metavar="R1,R2,...",
        help="edge rates per wheel to try, in order, up to the first that misses counts",
    )
    parser.add_argument(
        "--simavr-irq",
        action="store_true",
        help="simavr 1.6's own interrupt timing, a zero-cycle entry and wake-up (the figures before the "
        "bridge charged the datasheets' interrupt response)",
    )
    args = parser.parse_args()
    OPTIONS["simavr_irq"] = args.simavr_irq
    edge_rates = (
        [10_000, 30_000, 50_000] if args.quick else [10_000, 20_000, 30_000, 40_000, 50_000, 60_000, 70_000, 80_000, 100_000]
    )
    counter_rates = [60_000, 170_000] if args.quick else [60_000, 120_000, 170_000, 200_000, 300_000]
    edge_rates = args.edge_rates or edge_rates
    sample_rates = [200, 500, 1000] if args.quick else [200, 400, 600, 700, 800, 900, 1000]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print("wheel edge rate, all three encoders together, logging at 200 Hz with both IMUs every tick:")
        print(" the port K pin-change interrupt (pcint_x4):")
        best_edges = bench_edge_rate(edge_rates, tmp, "none")
        print(" three LS7366R counters (ls7366r_x4):")
        best_counters = bench_edge_rate(counter_rates, tmp, "ls7366r")
        print("sample rate with both IMUs every tick (wheels at 10,000 edges/s each):")
        best_hz = bench_sample_rate(sample_rates, tmp)
        print("download (1 MiB log, 4 KiB chunks):")
        downloads = {}
        for card_mb, cluster_kib, label in ((4096, 32, "4 GiB card, 32 KiB clusters"), (64, 0, "64 MiB card, 512-byte clusters")):
            d = downloads[label] = bench_download(tmp, card_mb, cluster_kib)
            print(
                f"  {label}: {d['transfer']:.3f} of the line rate over the transfer, {d['whole']:.3f} over the whole "
                f"call; {d['cycles_per_byte']:.1f} cycles per byte on the wire ({d['chunks']} chunks); the UART "
                f"transmit interrupt {d['tx_isr_cycles']:.1f} cycles a byte",
                flush=True,
            )
    for name, best in (("pcint_x4", best_edges), ("ls7366r_x4", best_counters)):
        print(
            f"highest edge rate with zero missed counts, {name}: {best} edges/s per wheel "
            f"({best * 2 * math.pi / CPR * 0.035:.3f} m/s on a 70 mm wheel)"
        )
    print(f"highest sample rate with zero overruns: {best_hz} Hz")
    big, small = downloads.values()
    print(
        f"download throughput: {big['transfer']:.3f} of the 1,000,000 baud line rate over the transfer "
        f"({big['bytes']} bytes, 4 GiB card; {small['transfer']:.3f} on a 64 MiB card with 512-byte clusters); "
        f"4 KiB chunks with their reply lines carry at most 0.983 (160 cycles a byte)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
