"""Tail-drive firmware and emulated-rig figures: cycles per control step, the loop's CPU share, image size, rig speed.

Runs the real RedBoard ELF in the emulated rig (bench load), calibrates, and runs the gait at
25 deg / 1.5 Hz with telemetry at 100 Hz. The firmware raises its BUSY pin (PD5) for the whole
control step, so the bridge's pin trace gives each step's length in emulated cycles, exactly
(interrupts during a step count in it, each with the chip's interrupt response, which the bridge
charges). The rig's speed is emulated seconds per wall second over the same run (wall clock:
noisy), and per CPU second of the process.

    .venv/bin/python benchmarks/bench_drive.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tools/

from hil_sim.board_pins import DRIVE_PINS  # noqa: E402
from hil_sim.rig.drive_rig import F_CPU_HZ, DriveRig, find_drive_firmware  # noqa: E402
from tools.firmware_size import BOARDS, sections  # noqa: E402

CONTROL_HZ = 1000


def wait_for(rig: DriveRig, text: bytes, timeout_s: float) -> bytes:
    """Run the rig until the UART output contains text."""
    seen = b""
    end = rig.time_s + timeout_s
    while text not in seen:
        if rig.time_s > end:
            raise SystemExit(f"timed out waiting for {text!r}; got {seen[-200:]!r}")
        rig.step_to(rig.time_s + 0.05)
        seen += rig.chip.uart_read()
    return seen


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="emulated seconds of gait to measure")
    args = parser.parse_args()

    rig = DriveRig()
    rig.step_to(0.1)
    rig.chip.uart_write(b"calibrate\n")
    wait_for(rig, b"state READY", 30.0)
    rig.chip.uart_write(b"telemetry 100\n")
    rig.chip.uart_write(b"run\n")
    wait_for(rig, b"state RUNNING", 1.0)
    rig.step_to(rig.time_s + 1.5)  # past the ramp-in
    rig.chip.trace_pin(*DRIVE_PINS["BUSY"], capacity=4 * int(args.seconds * CONTROL_HZ) + 16)
    start_cycle = rig.chip.cycle
    wall, cpu = time.perf_counter(), time.process_time()
    rig.step_to(rig.time_s + args.seconds)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    end_cycle = rig.chip.cycle
    cycles, levels = rig.chip.read_trace()
    # Then 2 s more with a `status` request every 0.2 s: how late the ticks run behind the replies.
    rig.chip.trace_pin(*DRIVE_PINS["BUSY"], capacity=4 * 2 * CONTROL_HZ + 16)
    for k in range(20):
        if k % 2 == 0:
            rig.chip.uart_write(b"status\n")
        rig.step_to(rig.time_s + 0.1)
    rig.chip.uart_read()
    poll_cycles, poll_levels = rig.chip.read_trace()
    rig.close()

    rises = cycles[levels == 1].astype(np.int64)
    falls = cycles[levels == 0].astype(np.int64)
    if falls.size and rises.size and falls[0] < rises[0]:
        falls = falls[1:]
    n = min(rises.size, falls.size)
    busy = falls[:n] - rises[:n]
    if n == 0:
        raise SystemExit("no BUSY pulses on PD5: is the firmware built with the busy pin?")
    share = busy.sum() / (end_cycle - start_cycle)
    print(f"control steps measured: {n} over {args.seconds:g} emulated s of gait (25 deg, 1.5 Hz, telemetry 100 Hz)")
    print(
        f"cycles per control step: mean {busy.mean():.0f}, p99 {np.percentile(busy, 99):.0f}, max {busy.max()} "
        f"(budget at 1 kHz: {F_CPU_HZ // CONTROL_HZ})"
    )
    print(f"control loop CPU share at 1 kHz: {100 * share:.1f} %   (goal <= 30 %)")
    nominal = F_CPU_HZ // CONTROL_HZ
    for name, (c, lv) in (
        ("telemetry lines", (cycles, levels)),
        ("telemetry and status every 0.2 s", (poll_cycles, poll_levels)),
    ):
        gaps = np.diff(c[lv == 1].astype(np.int64))
        late = np.sort(gaps[gaps > nominal + 500]) - nominal
        print(
            f"ticks late behind the main loop's replies ({name}): {late.size} of {gaps.size}, by {np.median(late):.0f} "
            f"cycles median, {late.max()} max"
            if late.size
            else f"ticks late ({name}): none"
        )
    s = sections(find_drive_firmware())
    flash_max, ram_max, _ = BOARDS["redboard_offline"]
    flash = s.get(".text", 0) + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
    print(f"image: flash {flash} B ({100 * flash / flash_max:.1f} %), static RAM {ram} B ({100 * ram / ram_max:.1f} %)")
    print(
        f"rig speed: {args.seconds / wall:.2f} emulated s per wall s (bench load, goal >= 5); {args.seconds / cpu:.2f} per CPU s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
