"""Log reader scan speed: the block scan on files without valid blocks and on a valid log, new against old.

The scan (host/logs/parse.py, _scan) finds every valid block of a file. Past a bad block it looks for the next
valid one at any byte offset. The old code path, kept here as the baseline, tried every "LFLG" that bytes.find
found and computed the CRC-16 of each, so a file of nothing but magics cost a CRC every 4 bytes. The new one
finds candidate block starts with numpy (the magic, a known kind, the version and a consistent head) and
computes CRCs only for those. Both run on the same bytes and must find the same blocks and skips.

Files: 50 MB of block magics ("LFLG" repeated), 50 MB of random bytes, 50 MB of forged block heads (one per
512 bytes, every check passed but the CRC-16, so each costs a CRC in both), and a valid log (10 min at 500 Hz, IMUs
every 5th tick, written by the firmware's encoder through tools/logfmt_tool). Times are wall clock, the best of
--repeat runs in memory (the baseline runs once on the 50 MB files: it takes about half a minute each).

    .venv/bin/python benchmarks/bench_log_scan.py [--mb 50] [--minutes 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tools/ and benchmarks/

from benchmarks.bench_log_parse import trial_script  # noqa: E402
from host.logs import LogFormatError, parse_log  # noqa: E402
from host.logs.format import BLOCK_SIZE, HEAD, KIND_DATA, MAGIC, VERSION, check_block  # noqa: E402
from host.logs.parse import Skip, _scan  # noqa: E402
from tools.logfmt_tool import sample_logs  # noqa: E402


def baseline_next_block(buf: bytes, after: int) -> int | None:
    """The old host/logs/format.find_next_block: the next 512-byte steps, then every magic before the first valid
    one of them, each CRC-checked."""
    n = len(buf)
    aligned = None
    for offset in range(after + BLOCK_SIZE, n - BLOCK_SIZE + 1, BLOCK_SIZE):
        if buf[offset : offset + 4] == MAGIC and check_block(buf, offset)[0] is not None:
            aligned = offset
            break
    limit = aligned if aligned is not None else n - BLOCK_SIZE + 1
    offset = buf.find(MAGIC, after + 1, limit + 3)
    while 0 <= offset < limit:
        if (offset - after) % BLOCK_SIZE and check_block(buf, offset)[0] is not None:
            return offset
        offset = buf.find(MAGIC, offset + 1, limit + 3)
    return aligned


def baseline_scan(buf: bytes):
    """The old host/logs/parse._scan."""
    blocks, skips = [], []
    pos, n = 0, len(buf)
    view = memoryview(buf)
    while pos + BLOCK_SIZE <= n:
        block, reason = check_block(buf, pos, view)
        if block is not None:
            blocks.append(block)
            pos += BLOCK_SIZE
            continue
        nxt = baseline_next_block(buf, pos)
        end = n if nxt is None else nxt
        skips.append(Skip(pos, end - pos, reason))
        if nxt is None:
            return blocks, skips
        pos = nxt
    if pos < n:
        skips.append(Skip(pos, n - pos, "short"))
    return blocks, skips


def forged_heads(size: int) -> bytes:
    """size bytes of 512-byte slots, each a data block's head that passes every check but the CRC-16: the case
    where the scan cannot avoid a CRC per candidate."""
    head = HEAD.pack(MAGIC, KIND_DATA, VERSION, 100, 1, 0, 0, 0, 0, 20, 0)
    return (head.ljust(BLOCK_SIZE, b"\x5a")) * (size // BLOCK_SIZE)


def best_time(fn, data: bytes, repeat: int):
    """(best seconds, the last result) of repeat calls of fn(data)."""
    best, result = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn(data)
        best = min(best, time.perf_counter() - start)
    return best, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=50.0, help="size of the files without valid blocks (default 50)")
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the valid log (default 10)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of the new scan, best taken (default 3)")
    args = parser.parse_args()
    size = int(args.mb * 1e6) // 4 * 4
    with tempfile.TemporaryDirectory() as tmp:
        tool = sample_logs.build(tmp)
        path = Path(tmp) / "long.bin"
        sample_logs.write(tool, trial_script(60.0 * args.minutes, 500, 5, seed=2), path)
        files = {
            f"{size / 1e6:.0f} MB of block magics": MAGIC * (size // 4),
            f"{size / 1e6:.0f} MB of random bytes": random.Random(11).randbytes(size),
            f"{size / 1e6:.0f} MB of forged heads, one per 512 bytes, bad CRCs": forged_heads(size),
            f"valid log, {args.minutes:g} min at 500 Hz": path.read_bytes(),
        }
    for name, data in files.items():
        mb = len(data) / 1e6
        new_s, new = best_time(_scan, data, args.repeat)
        old_s, old = best_time(baseline_scan, data, 1 if len(data) > 20e6 and not new[0] else args.repeat)
        assert new == old, f"{name}: the new scan finds other blocks or skips than the old one"
        blocks, skips = new
        print(f"{name}: {mb:.1f} MB, {len(blocks):,} valid blocks, {len(skips)} skipped stretches")
        print(f"  scan, old code path: {old_s:.3f} s = {mb / old_s:,.1f} MB/s")
        print(f"  scan, new:           {new_s:.3f} s = {mb / new_s:,.1f} MB/s ({old_s / new_s:,.1f}x)")
        try:
            parse_s, log = best_time(parse_log, data, args.repeat)
            print(f"  parse_log, whole:    {parse_s:.3f} s = {mb / parse_s:,.1f} MB/s, clean={log.report.clean}")
        except LogFormatError as exc:
            print(f"  parse_log: {exc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
