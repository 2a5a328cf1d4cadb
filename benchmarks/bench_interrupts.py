"""Interrupt costs of both boards' firmware in the emulated rigs: per vector, interrupts per second and cycles per
interrupt, and the CPU's share in interrupts (cycle-exact).

Cycles per interrupt run from the entry, the interrupt response (4 cycles on the ATmega328P, 5 on the ATmega2560) and
any wake-up from sleep (as many again) included, to the end of RETI (the bridge's Chip.irq_counts). An interrupt that
nests in another (the logger's sampling tick is interruptible) counts in both vectors' figures, once in the total.
--simavr measures with simavr 1.6's own timing instead: a zero-cycle entry and wake-up (the figures before the bridge
charged the response).

1. Drive: the RedBoard in the drive rig (bench load), calibrated, the gait at 25 deg / 1.5 Hz with telemetry at 100 Hz,
   measured over --seconds after the ramp-in.
2. Logger: the Mega in the logger rig with all three wheels turning at --edges-per-s each (the middle one backwards,
   3 % and 6 % slower, as in bench_logger.py), first at rest (not logging), then logging at 200 Hz with both IMUs every
   tick, --seconds each (the wheels turn at full speed throughout).

    .venv/bin/python benchmarks/bench_interrupts.py [--edges-per-s 38000] [--seconds 1] [--simavr]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for bench_drive and bench_logger

from bench_drive import wait_for  # noqa: E402
from bench_logger import CPR  # noqa: E402

from hil_sim.emu import Chip  # noqa: E402
from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet  # noqa: E402
from hil_sim.rig.drive_rig import F_CPU_HZ, DriveRig  # noqa: E402
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions  # noqa: E402
from host.board_session import connect_logger  # noqa: E402

# Vector numbers (avr-libc's <avr/iom328p.h>, <avr/iom2560.h>) of the interrupts the two firmwares use.
DRIVE_VECTORS = {1: "INT0 (encoder)", 2: "INT1 (encoder)", 7: "TIMER2_COMPA (1 kHz tick)", 18: "USART_RX", 19: "USART_UDRE"}
LOGGER_VECTORS = {
    11: "PCINT2 (wheel encoders)",
    20: "TIMER1_OVF",
    25: "USART0_RX",
    26: "USART0_UDRE",
    32: "TIMER3_COMPA (sampling tick)",
    39: "TWI",
}


def snapshot(chip: Chip, vectors) -> dict:
    """Cumulative counts: the cycle, and (entries, cycles) per vector and for all (None)."""
    return {"cycle": chip.cycle, **{v: chip.irq_counts(v) for v in (*vectors, None)}}


def report(title: str, before: dict, after: dict, names: dict[int, str]) -> None:
    """Print interrupts per second, cycles per interrupt and CPU share between two snapshots."""
    span = after["cycle"] - before["cycle"]
    seconds = span / F_CPU_HZ
    print(f"{title} ({seconds:.2f} emulated s):")
    for v, name in names.items():
        n = after[v].entries - before[v].entries
        cycles = after[v].cycles - before[v].cycles
        if n:
            print(f"  {name:28s} {n / seconds:9.0f} /s  {cycles / n:7.1f} cycles each  {100 * cycles / span:5.1f} % CPU")
    n = after[None].entries - before[None].entries
    cycles = after[None].cycles - before[None].cycles
    print(
        f"  {'all interrupts':28s} {n / seconds:9.0f} /s  {cycles / max(n, 1):7.1f} cycles each  "
        f"{100 * cycles / span:5.1f} % CPU",
        flush=True,
    )


def turning_wheels(edges_per_s: float, start_s: float, hold_s: float, ramp_s: float = 0.2) -> WheelSet:
    """The three wheels at edges_per_s, 97 % and 94 % of it (the middle one backwards) from start_s + ramp_s on."""
    speeds = [edges_per_s * f * 2 * math.pi / CPR for f in (1.0, 0.97, 0.94)]
    return WheelSet(
        [
            WheelEncoder(SpeedProfile.trapezoids([(hold_s + ramp_s, s * sign)], start_s, ramp_s), CPR)
            for s, sign in zip(speeds, (1, -1, 1))
        ]
    )


def bench_drive(seconds: float, simavr: bool) -> None:
    rig = DriveRig()
    if simavr:
        rig.chip.set_irq_timing(False)
    rig.step_to(0.1)
    rig.chip.uart_write(b"calibrate\n")
    wait_for(rig, b"state READY", 30.0)
    rig.chip.uart_write(b"telemetry 100\n")
    rig.chip.uart_write(b"run\n")
    wait_for(rig, b"state RUNNING", 1.0)
    rig.step_to(rig.time_s + 1.5)  # past the ramp-in
    before = snapshot(rig.chip, DRIVE_VECTORS)
    rig.step_to(rig.time_s + seconds)
    report("drive, gait 25 deg / 1.5 Hz, telemetry 100 Hz", before, snapshot(rig.chip, DRIVE_VECTORS), DRIVE_VECTORS)
    rig.close()


def bench_logger(edges_per_s: int, seconds: float, simavr: bool) -> None:
    rig = LoggerRig(LoggerRigOptions())
    if simavr:
        rig.chip.set_irq_timing(False)
    with connect_logger(rig) as session:
        client = session.client
        for name, value in (("sample_hz", 200), ("imu_div", 1), ("file_mb", 2)):
            client.set(name, value)
        ramped = rig.time_s + 0.3  # the rig is on the virtual clock: it stands still until stepped
        rig.wheels = turning_wheels(edges_per_s, ramped - 0.2, hold_s=2 * seconds + 5.0)
        rig.step_to(ramped)
        before = snapshot(rig.chip, LOGGER_VECTORS)
        rig.step_to(ramped + seconds)
        rest = snapshot(rig.chip, LOGGER_VECTORS)
        client.start("BENCH")
        logging_from = snapshot(rig.chip, LOGGER_VECTORS)
        rig.step_to(rig.time_s + seconds)
        logging_to = snapshot(rig.chip, LOGGER_VECTORS)
        client.stop()
    rig.close()
    title = f"logger, wheels at {edges_per_s} edges/s each"
    report(f"{title}, at rest", before, rest, LOGGER_VECTORS)
    report(f"{title}, logging at 200 Hz with both IMUs every tick", logging_from, logging_to, LOGGER_VECTORS)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edges-per-s", type=int, default=38_000, help="each wheel's edge rate (default 38,000)")
    parser.add_argument(
        "--seconds", type=float, default=1.0, help="emulated seconds measured (the logger: at rest, then as many logging)"
    )
    parser.add_argument("--simavr", action="store_true", help="simavr 1.6's own interrupt timing (zero-cycle entry)")
    args = parser.parse_args()
    wall = time.perf_counter()
    print(
        "interrupt timing:",
        "simavr 1.6's own (zero-cycle entry and wake-up)"
        if args.simavr
        else "the datasheets' (response 4 cycles on the 328P, 5 on the 2560, as many again from sleep)",
    )
    bench_drive(args.seconds, args.simavr)
    bench_logger(args.edges_per_s, args.seconds, args.simavr)
    print(f"({time.perf_counter() - wall:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
