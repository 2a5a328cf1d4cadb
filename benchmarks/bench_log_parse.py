"""Log format figures: record sizes and card bytes per second, the encoder's cost on the Mega, parse speed.

Writes logs with the firmware's own encoder (tools/logfmt_tool over firmware/lib/logfmt): a 45 s trial at
200 Hz with the IMUs every 2nd tick, and a long log (10 min at 500 Hz, IMUs every 5th tick) for the parse
throughput, which is the best of three parse_log calls on the bytes in memory (file reading excluded).
The encoder's cycles per call are exact: firmware/lib/logfmt built for the ATmega2560 (-Os) runs in the
emulator (hil_sim.emu) and raises PB7 around each call; the pin trace gives the cycles.

    .venv/bin/python benchmarks/bench_log_parse.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tools/

from host.logs import parse_log  # noqa: E402
from host.logs.format import BLOCK_SIZE  # noqa: E402
from tools.logfmt_tool import sample_logs  # noqa: E402


def trial_script(seconds: float, rate_hz: int, decimation: int, seed: int = 1) -> str:
    """A trial's records, interleaved as the logger appends them: enc every tick, both IMUs every decimation-th."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    period_us = 1_000_000 // rate_hz
    wheels = np.cumsum(rng.integers(0, 40, (n, 3)), axis=0)
    joint = (2048 + 400 * np.sin(np.arange(n) * 2 * np.pi * 1.5 / rate_hz)).astype(int)
    imu = rng.integers(-2000, 2000, (n, 9))
    lines = [
        "log_id 0xbe4c0001",
        "board mega_logger",
        "fw 0.1.0",
        "build bench",
        "rtc 2026 12 15 13 26 0 1",
        "t0_us 0",
        f"rate_hz {rate_hz}",
        f"imu_decimation {decimation}",
        "meta trial_id=bench",
        "meta amp_deg=25",
        "meta freq_hz=1.5",
    ]
    for i in range(n):
        t = i * period_us
        lines.append(f"enc {t} {wheels[i, 0]} {wheels[i, 1]} {wheels[i, 2]} {joint[i]} {int(i > rate_hz)}")
        if i == rate_hz:
            lines.append(f"event {t - 37} 1 0 1")
        if i % decimation == 0:
            v = " ".join(map(str, imu[i]))
            lines.append(f"imu_head {t + 200} {v} 3")
            lines.append(f"imu_tail {t + 800} {v} 3")
    lines.append("close 0")
    return "\n".join(lines) + "\n"


ROOT = Path(__file__).resolve().parents[1]
AVR_MAIN = r"""
#include <avr/io.h>
#include <string.h>
#include "logfmt_block.h"
#include "logfmt_header.h"
static uint8_t block[LOGFMT_BLOCK_SIZE];
static LogfmtWriter w;
#define MARK(call) do { PORTB |= 0x80; call; PORTB &= 0x7F; } while (0)
int main() {
    DDRB = 0x80;
    LogfmtHeaderInfo info;
    memset(&info, 0, sizeof(info));
    info.board = "mega_logger"; info.fw = "0.1.0"; info.build = "bench"; info.meta = "trial_id=7\namp_deg=25";
    info.calib = logfmt_calib_defaults(); info.rate_hz = 200; info.imu_decimation = 2;
    logfmt_writer_init(&w, 1);
    MARK(logfmt_header_block(block, 0, &info));
    MARK(logfmt_block_finish(&w, block));
    logfmt_data_begin(block, 0);
    LogfmtEnc e; memset(&e, 0x5A, sizeof(e));
    LogfmtImu m; memset(&m, 0xA5, sizeof(m));
    MARK(logfmt_data_append(block, LOGFMT_STREAM_ENC, &e, sizeof(e)));
    MARK(logfmt_data_append(block, LOGFMT_STREAM_IMU_HEAD, &m, sizeof(m)));
    while (logfmt_data_append(block, LOGFMT_STREAM_ENC, &e, sizeof(e))) {}
    MARK(logfmt_block_finish(&w, block));
    for (;;) {}
}
"""
AVR_CALLS = [
    "header block (render one)",
    "finish a block (CRC-16 + CRC-32)",
    "append an enc record",
    "append an IMU record",
    "finish a data block",
]


def avr_cycles(tmp: Path) -> list[int] | None:
    """Cycles of each AVR_CALLS call on the emulated ATmega2560, or None without avr-g++ or the emulator."""
    try:
        from hil_sim.emu.chip import Chip
    except Exception:
        return None
    src = tmp / "avr_main.cpp"
    src.write_text(AVR_MAIN)
    lib = ROOT / "firmware" / "lib"
    elf = tmp / "avr_main.elf"
    cmd = [
        "avr-g++",
        "-mmcu=atmega2560",
        "-Os",
        "-std=gnu++11",
        f"-I{lib / 'logfmt'}",
        f"-I{lib / 'proto'}",
        str(src),
        *map(str, sorted((lib / "logfmt").glob("*.cpp"))),
        str(lib / "proto" / "proto_crc16.cpp"),
        "-o",
        str(elf),
    ]
    try:
        if subprocess.run(cmd, capture_output=True, timeout=300).returncode != 0:
            return None
        with Chip("atmega2560", 16_000_000, elf) as chip:
            chip.trace_pin("B", 7)
            chip.run_until_s(0.2)
            cycles, levels = chip.read_trace()
    except Exception:
        return None
    rises = cycles[levels == 1].astype(np.int64)
    falls = cycles[levels == 0].astype(np.int64)
    return (falls[: len(rises)] - rises).tolist()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the throughput log (default 10)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tool = sample_logs.build(tmp)
        trial = Path(tmp) / "trial.bin"
        printed = sample_logs.write(tool, trial_script(45.0, 200, 2), trial)
        data = trial.read_bytes()
        log = parse_log(data)
        sizes = {name: s.schema.size + 1 for name, s in log.streams.items()}
        print("record bytes (tag + payload):", ", ".join(f"{k} {v}" for k, v in sizes.items()))
        print(f"header: {log.header.header_blocks} blocks ({len(log.header.text)} bytes of text)")
        for rate, dec in ((200, 1), (200, 2), (500, 1), (500, 5)):
            payload = rate * sizes["enc"] + 2 * (rate / dec) * sizes["imu_head"]
            path = Path(tmp) / f"rate_{rate}_{dec}.bin"
            sample_logs.write(tool, trial_script(20.0, rate, dec), path)
            blocks_s = parse_log(path.read_bytes()).report.data_blocks / 20.0
            print(
                f"{rate} Hz, IMUs every {dec}: {payload:,.0f} record bytes/s, {blocks_s:.1f} blocks/s "
                f"= {blocks_s * BLOCK_SIZE / 1024:.1f} KiB/s on the card"
            )
        per_s = (len(data) - (log.header.header_blocks + 1) * BLOCK_SIZE) / 45.0
        print(
            f"45 s trial at 200 Hz, IMUs every 2nd tick: {len(data):,} bytes, {log.report.data_blocks} data blocks "
            f"({log.report.data_blocks / 45:.1f} blocks/s, {per_s / 1024:.2f} KiB/s measured), "
            f"{sum(log.report.records.values())} records, checksum {log.report.checksum} "
            f"(crc32 {printed['crc32']:08x})"
        )

        cycles = avr_cycles(Path(tmp))
        if cycles is None:
            print("AVR cycles: skipped (needs avr-g++ and the emulator bridge: make setup)")
        else:
            for name, n in zip(AVR_CALLS, cycles):
                print(f"ATmega2560 at 16 MHz, {name}: {n:,} cycles = {n / 16:.0f} us")

        big = Path(tmp) / "long.bin"
        sample_logs.write(tool, trial_script(60.0 * args.minutes, 500, 5, seed=2), big)
        data = big.read_bytes()
        best = float("inf")
        for _ in range(3):
            start = time.perf_counter()
            log = parse_log(data)
            best = min(best, time.perf_counter() - start)
        records = sum(log.report.records.values())
        print(
            f"parse: {len(data) / 1e6:.1f} MB ({records:,} records, {log.report.data_blocks:,} data blocks) in "
            f"{best * 1000:.0f} ms: {len(data) / 1e6 / best:.1f} MB/s, {records / best / 1e6:.2f} M records/s"
        )
        assert log.report.clean
    return 0


if __name__ == "__main__":
    sys.exit(main())
