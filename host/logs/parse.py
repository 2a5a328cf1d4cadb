"""Reading a log file: find its valid blocks, rebuild the header, decode every record into numpy arrays.

    log = read_log("trial07.bin")
    enc = log["enc"]
    enc.raw["wheel_fl_counts"]   # int32 counts, as recorded
    enc.si["wheel_fl_rad"]       # float64 radians, scaled as the header says
    enc.si["t_s"]                # seconds from the log's start, the u32 clock unwrapped
    enc.bits["run"]              # bool, the RUN line at each sample
    log.events                   # RUN edges, errors, marks at their exact times
    log.report                   # what was read, skipped, missing, dropped; checksum status

Any input gives either a Log whose report says what was wrong, or a LogFormatError (no header, or a
header that cannot be decoded). A header value the format does not allow is one of the report's problems.
read_log(path, progress) calls progress(bytes scanned, file bytes) as the scan goes. The format is
docs/log-format.md.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from host.logs.format import (
    BLOCK_SIZE,
    END_REASONS,
    HEAD_SIZE,
    KIND_DATA,
    KIND_HEADER,
    KIND_NAMES,
    KIND_TRAILER,
    Block,
    LogFormatError,
    block_candidates,
    check_block,
)
from host.logs.header import ExpressionError, Header, StreamSchema, evaluate, parse_header

Progress = Callable[[int, int], None]  # progress(bytes scanned, file bytes)
SCAN_CHUNK = 4 << 20  # bytes searched for candidate blocks at a time, and between progress reports
EVENT_STREAM = "event"  # the stream of RUN edges, errors and marks (docs/log-format.md, "Events")


@dataclasses.dataclass(frozen=True)
class Skip:
    """Bytes the reader passed over, and why."""

    offset: int
    length: int
    reason: str


@dataclasses.dataclass
class ParseReport:
    """What reading one file found. Block counts are of this log's valid blocks unless said otherwise."""

    file_bytes: int = 0
    blocks_read: int = 0
    header_blocks: int = 0
    data_blocks: int = 0
    bad_blocks: int = 0  # 512-byte slots that failed their checks, and valid blocks that contradict others
    skipped_bytes: int = 0  # bytes between this log's blocks that are not one of them
    skips: list[Skip] = dataclasses.field(default_factory=list)
    foreign_blocks: int = 0  # valid blocks of another log (stale card space, a second log appended)
    duplicate_blocks: int = 0  # byte-identical copies of a block already read
    out_of_order_blocks: int = 0  # blocks found after one with a higher seq
    seq_gaps: list[tuple[int, int]] = dataclasses.field(default_factory=list)  # (first missing seq, count)
    missing_blocks: int = 0
    torn_tail_bytes: int = 0  # bytes after the last block when there is no trailer: a torn final write
    after_trailer_bytes: int = 0  # bytes after the trailer: unused card space
    dropped_records: int = 0  # records the logger could not store (its ring buffer was full)
    drops: list[tuple[int, float, int]] = dataclasses.field(default_factory=list)  # (seq, t_s, records lost before)
    has_trailer: bool = False
    end_reason: str | None = None
    trailer_records: int | None = None
    checksum: str = "incomplete"  # ok | mismatch | incomplete | no_trailer
    file_crc32: int | None = None  # the logger's whole-file CRC-32, from the trailer
    verified_through_seq: int = -1  # blocks 0 .. this one match the logger's CRC-32 chain
    records: dict[str, int] = dataclasses.field(default_factory=dict)
    duration_s: float = 0.0
    problems: list[str] = dataclasses.field(default_factory=list)

    @property
    def checksum_ok(self) -> bool:
        return self.checksum == "ok"

    @property
    def clean(self) -> bool:
        """Complete and verified: trailer, checksum ok, nothing skipped, missing or torn, no problems."""
        return (
            self.checksum_ok
            and not self.skipped_bytes
            and not self.missing_blocks
            and not self.torn_tail_bytes
            and not self.problems
            and not self.duplicate_blocks
            and not self.out_of_order_blocks
        )

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["skips"] = [dataclasses.asdict(s) for s in self.skips]
        d["file_crc32"] = f"{self.file_crc32:08x}" if self.file_crc32 is not None else None
        d["checksum_ok"] = self.checksum_ok
        d["clean"] = self.clean
        return d

    def lines(self) -> list[str]:
        """A human-readable account, one finding per line."""
        out = [
            f"blocks: {self.blocks_read} read ({self.header_blocks} header, {self.data_blocks} data"
            f"{', trailer' if self.has_trailer else ''}) of {self.file_bytes} bytes"
        ]
        checksum = {
            "ok": f"ok (CRC-32 {self.file_crc32:08x})" if self.file_crc32 is not None else "ok",
            "mismatch": f"MISMATCH after block {self.verified_through_seq}",
            "incomplete": f"unverifiable past block {self.verified_through_seq} (blocks missing)",
            "no_trailer": f"no trailer (power cut?): blocks 0..{self.verified_through_seq} verified",
        }
        out.append(f"checksum: {checksum[self.checksum]}")
        if self.skipped_bytes or self.bad_blocks:
            out.append(f"skipped: {self.skipped_bytes} bytes in {len(self.skips)} places ({self.bad_blocks} bad blocks)")
        for name, value in (
            ("blocks of another log", self.foreign_blocks),
            ("duplicate blocks", self.duplicate_blocks),
            ("blocks out of order", self.out_of_order_blocks),
            ("missing blocks", self.missing_blocks),
            ("torn tail bytes", self.torn_tail_bytes),
            ("bytes after the trailer", self.after_trailer_bytes),
            ("records dropped by the logger", self.dropped_records),
        ):
            if value:
                out.append(f"{name}: {value}")
        out.extend(self.problems)
        return out


@dataclasses.dataclass
class Stream:
    """One stream's records: raw values as recorded, SI values, flag bits; every array one entry per record."""

    schema: StreamSchema
    raw: dict[str, np.ndarray]
    si: dict[str, np.ndarray]
    bits: dict[str, np.ndarray]
    block_seq: np.ndarray  # the data block each record came from

    @property
    def name(self) -> str:
        return self.schema.name

    def __len__(self) -> int:
        return int(self.block_seq.size)

    def labels(self, field: str) -> np.ndarray:
        """An enum field's values as the header's names (the number as text where it names none)."""
        names = self.schema.enums.get(field, {})
        return np.array([names.get(int(v), str(int(v))) for v in self.raw[field]], dtype=object)

    def columns(self) -> dict[str, np.ndarray]:
        """Every array in field order: each raw value then its SI value; then bits, then enum names."""
        cols: dict[str, np.ndarray] = {}
        for f in self.schema.fields:
            cols[f.name] = self.raw[f.name]
            if f.si_name:
                cols[f.si_name] = self.si[f.si_name]
        cols.update(self.bits)
        for field in self.schema.enums:
            cols[f"{field}_name"] = self.labels(field)
        return cols


@dataclasses.dataclass(frozen=True)
class Event:
    """One record of the event stream, with its enum values named."""

    t_s: float
    t_us: int
    kind: str
    code: str
    value: int


@dataclasses.dataclass
class Log:
    header: Header
    streams: dict[str, Stream]
    report: ParseReport

    def __getitem__(self, name: str) -> Stream:
        return self.streams[name]

    @property
    def events(self) -> list[Event]:
        s = self.streams.get(EVENT_STREAM)
        if s is None or not {"kind", "code", "value"} <= set(s.raw):
            return []
        t_s = s.si.get(s.schema.clock.si_name, np.full(len(s), np.nan))
        return [
            Event(float(t), int(us), k, c, int(v))
            for t, us, k, c, v in zip(t_s, s.raw["t_us"], s.labels("kind"), s.labels("code"), s.raw["value"])
        ]

    def summary(self) -> dict:
        return {"header": self.header.summary(), "report": self.report.as_dict()}


def read_log(path: str | Path, progress: Progress | None = None) -> Log:
    """Reads and parses a log file (OSError if it cannot be read). progress(done, total): called as the scan
    moves through the file's bytes, every 4 MiB and at the end."""
    path = Path(path)
    data = path.read_bytes()
    try:
        return parse_log(data, progress)
    except LogFormatError as exc:
        raise LogFormatError(f"{path}: {exc}") from None


def parse_log(data: bytes, progress: Progress | None = None) -> Log:
    """Parses a whole log held in memory; progress as for read_log."""
    try:
        return _parse(bytes(data), progress)
    except LogFormatError:
        raise
    except Exception as exc:  # the contract is LogFormatError or a Log, whatever the bytes
        raise LogFormatError(f"cannot parse ({type(exc).__name__}: {exc}); a reader bug, please report it") from exc


class _Reporter:
    """Calls progress(done, total) as the scan moves forward, at most once per SCAN_CHUNK and once at the end."""

    def __init__(self, progress: Progress | None, total: int):
        self.progress, self.total, self.done = progress, total, 0

    def update(self, done: int) -> None:
        done = min(done, self.total)
        if self.progress is not None and (done - self.done >= SCAN_CHUNK or done == self.total > self.done):
            self.done = done
            self.progress(done, self.total)


class _Candidates:
    """The file's possible block starts (format.block_candidates), found a chunk at a time as the scan reaches
    them, each CRC-checked at most once."""

    def __init__(self, buf: bytes, view: memoryview, reporter: _Reporter):
        self.buf, self.view, self.reporter = buf, view, reporter
        self.searched = 0  # candidates below this offset are in self.offsets
        self.offsets = np.zeros(0, dtype=np.int64)
        self.index = 0

    def next_valid(self, after: int) -> int | None:
        """Offset of the first valid block after `after` (the first at any byte offset, so that a stretch of lost or
        inserted bytes costs only the blocks it touches), or None when there is none."""
        n = len(self.buf)
        while True:
            offsets, i = self.offsets, self.index
            i += int(np.searchsorted(offsets[i:], after, side="right"))
            while i < offsets.size:
                offset = int(offsets[i])
                i += 1
                if check_block(self.buf, offset, self.view)[0] is not None:
                    self.index = i
                    return offset
            self.index = i
            if self.searched > n - BLOCK_SIZE:
                return None
            lo = max(self.searched, after + 1)
            self.offsets, self.index = block_candidates(self.buf, lo, lo + SCAN_CHUNK), 0
            self.searched = lo + SCAN_CHUNK
            self.reporter.update(self.searched)


def _scan(buf: bytes, progress: Progress | None = None) -> tuple[list[Block], list[Skip]]:
    """Every valid block in file order, and the bad stretches between and after them: 512-byte steps while the
    blocks are valid; past a bad one, the first valid block at any offset."""
    blocks, skips = [], []
    pos, n = 0, len(buf)
    view = memoryview(buf)
    reporter = _Reporter(progress, n)
    candidates = _Candidates(buf, view, reporter)
    while pos + BLOCK_SIZE <= n:
        block, reason = check_block(buf, pos, view)
        if block is not None:
            blocks.append(block)
            pos += BLOCK_SIZE
            if progress is not None:
                reporter.update(pos)
            continue
        nxt = candidates.next_valid(pos)
        end = n if nxt is None else nxt
        skips.append(Skip(pos, end - pos, reason))
        if nxt is None:
            pos = n
            break
        pos = nxt
    if pos < n:
        skips.append(Skip(pos, n - pos, "short"))
    reporter.update(n)
    return blocks, skips


def _header(buf: bytes, by_seq: dict[int, Block], first: Block) -> Header:
    """The header text from blocks 0 .. count-1, parsed."""
    count = first.count
    parts = []
    for seq in range(count):
        b = by_seq.get(seq)
        if b is None or b.kind != KIND_HEADER or b.count != count or b.word_a != first.word_a:
            raise LogFormatError(
                f"header block {seq + 1} of {count} is missing or corrupt: the records cannot be decoded without it"
            )
        parts.append(buf[b.offset + HEAD_SIZE : b.offset + HEAD_SIZE + b.used])
    raw = b"".join(parts)
    if len(raw) != first.word_a:
        raise LogFormatError(f"header text is {len(raw)} bytes, its blocks say {first.word_a}")
    if any(c != 10 and not 32 <= c <= 126 for c in raw):
        raise LogFormatError("header text holds bytes that are not printable ASCII")
    return parse_header(raw.decode("ascii"), first.log_id, count)


@dataclasses.dataclass
class _Resolved:
    """One log's blocks by seq, after copies are dropped and the CRC-32 chain has picked out corrupt blocks."""

    by_seq: dict[int, Block]
    skips: list[Skip]
    duplicates: int = 0
    bad: int = 0
    out_of_order: int = 0


def _resolve(buf: bytes, ours: list[Block]) -> _Resolved:
    """Each seq's block: a byte-identical copy is a duplicate; a block whose CRC-32 does not lead to the next
    block's crc32_prev is corrupt although its CRC-16 matched (1 in 65,536 for random damage), and of two
    different blocks with one seq the one the chain confirms is kept."""
    res = _Resolved({}, [])
    candidates: dict[int, list[Block]] = {}
    top = -1
    for b in ours:
        same = candidates.setdefault(b.seq, [])
        if any(buf[o.offset : o.end] == buf[b.offset : b.end] for o in same):
            res.duplicates += 1
            res.skips.append(Skip(b.offset, BLOCK_SIZE, f"copy of block {b.seq}"))
            continue
        if b.seq < top:
            res.out_of_order += 1
        top = max(top, b.seq)
        same.append(b)
    for seq, same in candidates.items():
        successors = {c.crc32_prev for c in candidates.get(seq + 1, ())}
        chosen = None
        for c in same:
            if chosen is None and (not successors or zlib.crc32(buf[c.offset : c.end], c.crc32_prev) in successors):
                chosen = c
                continue
            res.bad += 1
            why = "fails the CRC-32 chain (corrupt, though its CRC-16 matched)" if chosen is None else "a second, different copy"
            res.skips.append(Skip(c.offset, BLOCK_SIZE, f"block {seq}: {why}"))
        if chosen is not None:
            res.by_seq[seq] = chosen
    return res


def _choose_log(buf: bytes, blocks: list[Block], headers: list[Block]) -> tuple[Header, int, _Resolved]:
    """The first log in the file whose header is complete (stale blocks of an older log may come first):
    its header, id and blocks; the first log's error when no header is complete."""
    error = None
    for log_id in dict.fromkeys(b.log_id for b in headers):
        res = _resolve(buf, [b for b in blocks if b.log_id == log_id])
        heads = [b for b in res.by_seq.values() if b.kind == KIND_HEADER]
        if not heads:
            error = error or LogFormatError("no header block: the log's first blocks are missing or corrupt")
            continue
        try:
            return _header(buf, res.by_seq, res.by_seq.get(0) or min(heads, key=lambda b: b.seq)), log_id, res
        except LogFormatError as exc:
            error = error or exc
    raise error


def _walk(arr: np.ndarray, data: list[Block], sizes: dict[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Every record of the data blocks, all blocks stepped together (one numpy step per record position):
    (block index, payload offset, tag) in block order, and why each block whose records do not fit the
    schema was left out."""
    lut = np.full(256, -1, dtype=np.int64)
    for tag, size in sizes.items():
        lut[tag] = size
    n = len(data)
    ends = np.asarray([b.offset + HEAD_SIZE + b.used for b in data], dtype=np.int64)
    pos = np.asarray([b.offset + HEAD_SIZE for b in data], dtype=np.int64)
    counts = np.zeros(n, dtype=np.int64)
    why: dict[int, str] = {}
    found = []
    active = np.flatnonzero(pos < ends)
    while active.size:
        p = pos[active]
        tags = arr[p]
        size = lut[tags]
        unknown = size < 0
        over = ~unknown & (p + 1 + size > ends[active])
        for i in active[unknown]:
            why.setdefault(int(i), f"record tag {int(arr[pos[i]])} is no stream of the header")
        for i in active[over]:
            why.setdefault(int(i), "a record runs past the block's used bytes")
        ok = ~(unknown | over)
        active, p, tags, size = active[ok], p[ok], tags[ok], size[ok]
        found.append((active, p + 1, tags))
        pos[active] = p + 1 + size
        counts[active] += 1
        active = active[pos[active] < ends[active]]
    expected = np.asarray([b.count for b in data], dtype=np.int64)
    for i in np.flatnonzero(counts != expected):
        why.setdefault(int(i), f"{int(counts[i])} records where the head says {int(expected[i])}")
    block = np.concatenate([f[0] for f in found]) if found else np.zeros(0, np.int64)
    offset = np.concatenate([f[1] for f in found]) if found else np.zeros(0, np.int64)
    tag = np.concatenate([f[2] for f in found]).astype(np.int64) if found else np.zeros(0, np.int64)
    if why:
        keep = ~np.isin(block, np.fromiter(why, dtype=np.int64))
        block, offset, tag = block[keep], offset[keep], tag[keep]
    order = np.lexsort((offset, block))  # the log's order: blocks by seq, records by place in their block
    return block[order], offset[order], tag[order], why


def _unwrap(t: np.ndarray, start: int | None) -> np.ndarray:
    """A u32 microsecond clock in record order as int64 with each wrap (every 71.6 min) undone, from start if given."""
    v = t.astype(np.int64)
    prev = np.concatenate(([start if start is not None else (v[0] if v.size else 0)], v[:-1]))
    d = v - prev
    return v + np.cumsum(np.where(d < -(2**31), 2**32, 0) - np.where(d > 2**31, 2**32, 0))


def _decode(buf: bytes, header: Header, data: list[Block], report: ParseReport) -> dict[str, Stream]:
    """Every record of the data blocks (in seq order) into per-stream arrays."""
    schemas = {s.id: s for s in header.streams.values()}
    arr = np.frombuffer(buf, dtype=np.uint8)
    rec_block, rec_offset, rec_tag, why = _walk(arr, data, {sid: s.size for sid, s in schemas.items()})
    for i, reason in sorted(why.items()):
        report.skips.append(Skip(data[i].offset, BLOCK_SIZE, f"data block {data[i].seq}: {reason}"))
        report.bad_blocks += 1
    block_seq = np.asarray([b.seq for b in data], dtype=np.int64)
    data[:] = [b for i, b in enumerate(data) if i not in why]
    structured, keys, seqs = {}, {}, {}
    for sid, s in schemas.items():
        mine = rec_tag == sid
        offs, idx = rec_offset[mine], rec_block[mine]
        # a record view starting at every byte of the file, indexed at the records' offsets (one copy)
        every = np.ndarray((max(len(buf) - s.size + 1, 0),), dtype=s.dtype, buffer=buf, strides=(1,))
        structured[sid] = every[offs] if offs.size else np.zeros(0, dtype=s.dtype)
        keys[sid] = np.flatnonzero(mine)  # the record's place in the log
        seqs[sid] = block_seq[idx]
    all_keys = np.concatenate([keys[sid] for sid in schemas])
    all_clock = np.concatenate([structured[sid][s.clock.name].astype(np.uint32) for sid, s in schemas.items()])
    order = np.argsort(all_keys, kind="stable")
    names = header.numbers()
    unwrapped_all = np.empty(all_clock.size, dtype=np.int64)
    unwrapped_all[order] = _unwrap(all_clock[order], _clock_start(header, names))
    streams, first = {}, 0
    for sid, s in schemas.items():
        rec = structured[sid]
        unwrapped = unwrapped_all[first : first + rec.size]
        first += rec.size
        raw = {f.name: rec[f.name].astype(rec.dtype[f.name].newbyteorder("=")) for f in s.fields}
        si = {
            f.si_name: _si(raw[f.name], unwrapped if f.clock else None, f, names, s.name, report) for f in s.fields if f.si_name
        }
        bits = {name: ((raw[field].astype(np.int64) >> bit) & 1).astype(bool) for field, bit, name in s.bits}
        streams[s.name] = Stream(s, raw, si, bits, seqs[sid])
    return streams


def _clock_start(header: Header, names: dict[str, float]) -> int | None:
    """The clock's offset (t0_us) as the unwrap's starting point, when it is a u32 value."""
    for s in header.streams.values():
        expr = s.clock.offset_expr
        if expr:
            try:
                value = evaluate(expr, names)
            except ExpressionError:
                return None
            return int(value) if 0 <= value < 2**32 and value == int(value) else None
    return None


def _si(
    raw: np.ndarray, unwrapped: np.ndarray | None, f, names: dict[str, float], stream: str, report: ParseReport
) -> np.ndarray:
    """SI values of one field: ((raw - off) wrapped mod N) * scale; NaN, with a problem noted, if the header's
    expressions do not evaluate."""
    try:
        scale = evaluate(f.scale_expr, names)
        offset = evaluate(f.offset_expr, names) if f.offset_expr else 0.0
    except ExpressionError as exc:
        report.problems.append(f"{stream}.{f.name}: {exc}; {f.si_name} is NaN")
        return np.full(raw.size, np.nan)
    if unwrapped is not None and offset == int(offset):
        d = (unwrapped - int(offset)).astype(np.float64)  # exact integer microseconds first
    else:
        d = (unwrapped if unwrapped is not None else raw).astype(np.float64) - offset
    if f.mod:
        d = np.mod(d + f.mod / 2, f.mod) - f.mod / 2
    return d * scale


def _gaps(present: set[int], last: int) -> list[tuple[int, int]]:
    """(first missing seq, how many) for every run of seqs 0..last that is not present."""
    gaps, expected = [], 0
    for seq in sorted(s for s in present if s <= last):
        if seq > expected:
            gaps.append((expected, seq - expected))
        expected = seq + 1
    if last >= expected:
        gaps.append((expected, last + 1 - expected))
    return gaps


def _parse(buf: bytes, progress: Progress | None = None) -> Log:
    report = ParseReport(file_bytes=len(buf))
    blocks, scan_skips = _scan(buf, progress)
    if not blocks:
        raise LogFormatError(f"not a landfish log: no valid block in its {len(buf)} bytes")
    headers = [b for b in blocks if b.kind == KIND_HEADER]
    if not headers:
        raise LogFormatError("no header block: the log's first blocks are missing or corrupt")
    header, log_id, res = _choose_log(buf, blocks, headers)
    by_seq = res.by_seq
    report.duplicate_blocks, report.bad_blocks, report.out_of_order_blocks = res.duplicates, res.bad, res.out_of_order
    skips = list(res.skips)
    last_end = max(b.end for b in blocks if b.log_id == log_id)  # after it: the tail
    for b in blocks:
        if b.log_id != log_id and b.offset < last_end:
            report.foreign_blocks += 1
            skips.append(Skip(b.offset, BLOCK_SIZE, f"block of another log ({b.log_id:08x})"))

    n_header = header.header_blocks
    report.problems.extend(header.problems)
    trailers = sorted((b for b in by_seq.values() if b.kind == KIND_TRAILER), key=lambda b: b.seq)
    trailer = trailers[0] if trailers else None
    data = []
    for seq in sorted(by_seq):
        b = by_seq[seq]
        if b.kind == KIND_DATA and seq >= n_header:
            data.append(b)
        elif (b.kind == KIND_HEADER) != (seq < n_header) or (b.kind == KIND_TRAILER and b is not trailer):
            report.bad_blocks += 1
            skips.append(Skip(b.offset, BLOCK_SIZE, f"block {seq}: a {KIND_NAMES[b.kind]} block where none belongs"))
            del by_seq[seq]
    if trailer is not None and data and data[-1].seq > trailer.seq:
        report.problems.append(f"data blocks numbered after the trailer ({trailer.seq}) were read too")

    for s in scan_skips:
        if s.offset < last_end:  # later ones are the tail
            skips.append(s)
            report.bad_blocks += -(-s.length // BLOCK_SIZE)
    tail = len(buf) - last_end

    streams = _decode(buf, header, data, report)
    skips.extend(report.skips)
    report.skips = sorted(skips, key=lambda s: s.offset)
    report.skipped_bytes = sum(s.length for s in report.skips)

    report.blocks_read = n_header + len(data) + (trailer is not None)
    report.header_blocks = n_header
    report.data_blocks = len(data)
    report.has_trailer = trailer is not None
    if trailer is not None:
        report.end_reason = END_REASONS.get(trailer.count, str(trailer.count))
        if trailer.count not in END_REASONS:
            known = ", ".join(f"{code} {name}" for code, name in END_REASONS.items())
            report.problems.append(f"trailer: end reason {trailer.count} is not one the format defines ({known})")
        report.trailer_records = trailer.word_a
        report.file_crc32 = trailer.crc32_prev
        report.after_trailer_bytes = tail
    else:
        report.torn_tail_bytes = tail
    last = trailer.seq if trailer is not None else max(by_seq)
    report.seq_gaps = _gaps(set(by_seq), last)
    report.missing_blocks = sum(n for _, n in report.seq_gaps)

    dropped = 0
    t0 = header.t0_us or 0
    for b in data:
        if b.word_b > dropped:
            report.drops.append((b.seq, ((b.word_a - t0) % 2**32) * 1e-6, b.word_b - dropped))
            dropped = b.word_b
        elif b.word_b < dropped:
            report.problems.append(f"data block {b.seq}: the dropped-records count went down")
    report.dropped_records = trailer.word_b if trailer is not None else dropped

    running, status = 0, None
    for seq in range(last + 1):
        b = by_seq.get(seq)
        if b is None:
            status = "incomplete"
            break
        if b.crc32_prev != running:
            status = "mismatch"
            break
        running = zlib.crc32(buf[b.offset : b.end], running)
        report.verified_through_seq = seq
    if status is None:
        status = "ok" if trailer is not None else "no_trailer"
    report.checksum = status

    report.records = {name: len(s) for name, s in streams.items()}
    total = sum(report.records.values())
    if status == "ok" and trailer is not None and trailer.word_a != total:
        report.problems.append(f"the trailer counts {trailer.word_a} records, the blocks hold {total}")
    clocks = [s.si[s.schema.clock.si_name] for s in streams.values() if len(s) and s.schema.clock.si_name in s.si]
    finite = [c[np.isfinite(c)] for c in clocks]
    finite = [c for c in finite if c.size]
    if finite:
        report.duration_s = float(max(c.max() for c in finite) - min(c.min() for c in finite))
    return Log(header, streams, report)
