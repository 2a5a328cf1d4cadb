"""The logger client: framed requests to the Mega 2560 logger, its logs listed and deleted, and verified downloads.

A download asks for the file in chunks (`read NAME OFFSET LENGTH`: a text reply with the chunk's
CRC-16, then exactly LENGTH raw bytes), keeping two more requests queued behind the one being answered:
the logger reads the next chunk from its card while it sends one, so the link never idles.
A chunk whose CRC-16 fails, or whose reply was lost, is asked for again; after errors the chunks
shrink, after a clean run they grow back. Verified chunks go to NAME.part in file order, so a broken
link leaves a verified prefix that `resume=True` continues from. The finished file is checked end to
end against the trailer's CRC-32 (the one `ls` reports) before it is renamed into place. A file name
from the device is only used if it is a plain 8.3 name, and only inside the chosen folder.
"""

from __future__ import annotations

import binascii
import collections
import dataclasses
import heapq
import os
import re
import zlib
from collections.abc import Callable
from pathlib import Path

from host import protocol
from host.device_client import TRANSPORT_ERRORS, DeviceClient
from host.logs import LogFormatError, parse_log
from host.logs.format import BLOCK_SIZE
from host.protocol import Identify, ProtocolError, Reply
from host.transport import SerialLine, TransportError

CODEC = protocol.LOGGER
CHUNK_MAX = CODEC.spec.chunk_max
CHUNK_MIN = 256  # the smallest chunk after repeated errors
# Requests in flight: one being sent, one the logger reads from its card meanwhile, one waiting in its 128-byte
# receive ring (a request line is at most 46 bytes; more could overflow the ring while the logger is busy).
WINDOW = 3
GROW_AFTER = 8  # clean chunks in a row before the chunk size doubles again
MAX_SILENCES = 3  # reply timeouts in a row before a download gives up (the link is broken)
RESET_WAIT_S = 3.0  # a real Mega's reset when its port opens: the bootloader, then the firmware's boot message
LINK_BYTES_S = CODEC.spec.baud / 10  # 8N1
# Commands that may run twice when a reply is lost: they change nothing, or set what they set again.
# The wheel decoders, in the order of the log header's wheel_decoder number (the status reply's `wheels` names them),
# and the edges per second each counts without loss per wheel, all three turning, logging at 200 Hz with both IMUs
# (BENCHMARKS.md, bench_logger.py). None: beyond any landfish (the LS7366R counts up to 40 MHz at 5 V).
WHEEL_DECODERS = ("pcint_x4", "ls7366r_x4")
WHEEL_DECODER_EDGES_PER_S = {"pcint_x4": 54_000, "ls7366r_x4": None}

REPEATABLE = frozenset({"help", "id", "status", "get", "set", "save", "ls", "read", "rtc", "zero", "selftest"})
_NAME_83 = re.compile(r"[A-Za-z0-9_-]{1,8}(\.[A-Za-z0-9_-]{1,3})?")
_RESERVED = frozenset({"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)), *(f"LPT{i}" for i in range(10))})


class LoggerError(ProtocolError):
    """The logger refused a request or reported a fault (`error` is the protocol's error name)."""


class DownloadError(LoggerError):
    """A download could not be completed or verified; a .part file keeps what was verified."""


class UnsafeNameError(DownloadError):
    """A file name from the device that is not a plain 8.3 name (a path, '..', an absolute name)."""


def safe_log_name(name: str) -> str:
    """The name if it is a plain 8.3 file name (LOG00001.BIN); UnsafeNameError for anything that could be a path."""
    if not isinstance(name, str) or not _NAME_83.fullmatch(name) or name.split(".")[0].upper() in _RESERVED:
        raise UnsafeNameError(
            f"refusing the device's file name {name!r}: not a plain 8.3 name (a log is called like LOG00001.BIN)", error="BAD_ARG"
        )
    return name


def log_path(folder: str | Path, name: str) -> Path:
    """Where a device file goes: folder / name, for a safe name only, and never outside folder."""
    folder = Path(folder)
    path = folder / safe_log_name(name)
    if path.resolve().parent != folder.resolve():
        raise UnsafeNameError(f"refusing {name!r}: it would land outside {folder}")
    return path


@dataclasses.dataclass(frozen=True)
class LogEntry:
    """One log on the card, as `ls` reports it. crc32 is the trailer's whole-file CRC-32 (None when incomplete)."""

    index: int
    name: str
    size: int
    complete: bool
    crc32: int | None

    @classmethod
    def from_reply(cls, reply: Reply) -> LogEntry:
        f = reply.fields
        crc = f["crc32"]
        try:
            crc32 = None if crc in ("-", "") else int(crc, 16)
        except ValueError:
            raise LoggerError(f"`ls` gave a CRC-32 that is not hex: {crc!r}") from None
        return cls(int(f["index"]), str(f["name"]), int(f["size"]), bool(f["complete"]), crc32)


@dataclasses.dataclass
class DownloadResult:
    """What a download fetched and how it checked out.

    verified: the whole file matches the CRC-32 the logger computed while writing it (its trailer, and
    `ls`). A log without a trailer (a power cut) cannot be; `checksum` then says how far its CRC-32 chain
    holds ("no_trailer": every block present is verified).
    """

    name: str
    path: Path
    size: int
    verified: bool
    checksum: str
    crc32: int | None
    resumed_from: int
    chunks: int
    retransmissions: int
    bad_chunks: int
    lost_replies: int
    seconds: float
    note: str = ""
    timeouts: int = 0

    @property
    def bytes_per_s(self) -> float:
        fetched = self.size - self.resumed_from
        return fetched / self.seconds if self.seconds > 0 else float("nan")

    def line(self) -> str:
        """One line saying what was verified."""
        how = f"CRC-32 {self.crc32:08x} verified end to end" if self.verified else f"NOT verified: {self.note or self.checksum}"
        extra = f", resumed at byte {self.resumed_from}" if self.resumed_from else ""
        return (
            f"{self.name}: {self.size} bytes to {self.path}, {how} ({self.chunks} chunks, {self.retransmissions} re-sent{extra})"
        )


@dataclasses.dataclass
class _Fetch:
    """The state of one download: ranges to ask for, requests in flight, chunks verified but not yet written."""

    name: str
    size: int
    next_offset: int
    chunk: int
    retry: list = dataclasses.field(default_factory=list)  # heap of (offset, length)
    inflight: collections.OrderedDict = dataclasses.field(default_factory=collections.OrderedDict)  # seq -> range
    received: dict = dataclasses.field(default_factory=dict)  # offset -> bytes
    chunks: int = 0
    retransmissions: int = 0
    bad_chunks: int = 0
    lost_replies: int = 0
    timeouts: int = 0
    clean_run: int = 0

    def take(self) -> tuple[int, int] | None:
        """The next range to ask for: the lowest one to retry (split to the chunk size), else the next new one."""
        if self.retry and (self.next_offset >= self.size or self.retry[0][0] < self.next_offset):
            offset, length = heapq.heappop(self.retry)
            if length > self.chunk:
                heapq.heappush(self.retry, (offset + self.chunk, length - self.chunk))
                length = self.chunk
            self.retransmissions += 1
            return offset, length
        if self.next_offset < self.size:
            rng = (self.next_offset, min(self.chunk, self.size - self.next_offset))
            self.next_offset += rng[1]
            return rng
        return None

    def again(self, rng: tuple[int, int], bad: bool) -> None:
        """Ask for a range again; after a bad chunk the chunk size halves."""
        heapq.heappush(self.retry, rng)
        if bad:
            self.bad_chunks += 1
            self.chunk = max(CHUNK_MIN, self.chunk // 2)
            self.clean_run = 0

    def good(self, limit: int) -> None:
        self.chunks += 1
        self.clean_run += 1
        if self.clean_run >= GROW_AFTER:
            self.chunk = min(limit, self.chunk * 2)
            self.clean_run = 0


class LoggerClient(DeviceClient):
    """Talks to one logger over a SerialLine. identify() must succeed before anything else is trusted."""

    board = "logger"
    error_class = LoggerError
    repeatable = REPEATABLE

    def __init__(self, line: SerialLine, reply_timeout_s: float = 2.0):
        super().__init__(line, CODEC, reply_timeout_s)

    def identify_after_reset(self, boot_wait_s: float = RESET_WAIT_S) -> Identify:
        """identify() on a port just opened: a real Mega resets then and ignores requests for about 1.5 s (its
        bootloader), so on silence wait for its boot message and ask again."""
        try:
            return self.identify()
        except TransportError:
            self.wait_boot(boot_wait_s)
            return self.identify()

    # ---- commands (identify, status, get, set, save: DeviceClient)
    def start(self, trial_id: str) -> dict:
        """Open a new log for the trial and start sampling: {file, blocks}."""
        return dict(self.request("start", trial_id, timeout_s=max(self.reply_timeout_s, 10.0)).fields)

    def stop(self) -> dict:
        """Close the log (trailer, size) or clear a fault: {file, samples, blocks, overruns, crc32}."""
        return dict(self.request("stop", timeout_s=max(self.reply_timeout_s, 10.0)).fields)

    def ls(self) -> list[LogEntry]:
        """Every log on the card, in directory order (an empty list for an empty card)."""
        try:
            first = LogEntry.from_reply(reply := self.request("ls", 0))
        except LoggerError as exc:
            if exc.error == "NO_FILE":
                return []
            raise
        entries = [first]
        for index in range(1, int(reply.fields["count"])):
            try:
                entries.append(LogEntry.from_reply(self.request("ls", index)))
            except LoggerError as exc:
                if exc.error == "NO_FILE":  # deleted meanwhile
                    break
                raise
        return entries

    def entry(self, name: str) -> LogEntry:
        """The ls entry of one log; LoggerError NO_FILE if the card has none of that name."""
        for e in self.ls():
            if e.name == name:
                return e
        raise LoggerError(f"the logger has no log named {name}", error="NO_FILE")

    def rm(self, name: str) -> None:
        """Delete one log."""
        self.request("rm", safe_log_name(name))

    def rtc(self, unix_s: int | None = None) -> dict:
        """Read the shield's clock, or set it (seconds since 1970, UTC): {unix_s, valid}."""
        return dict(self.request("rtc", *([int(unix_s)] if unix_s is not None else [])).fields)

    def zero(self) -> int:
        """Take the joint encoder's reading now as its zero; returns it (raw counts)."""
        return int(self.request("zero").fields["joint_zero_raw"])

    def selftest(self) -> dict:
        """Probe the card, the joint encoder, both IMUs and the RTC: {part: ok | absent | error | ...}."""
        return dict(self.request("selftest", timeout_s=max(self.reply_timeout_s, 5.0)).fields)

    def wait_state(self, states: set[str], timeout_s: float) -> dict:
        """Poll status until the state is one of states; returns the status."""
        deadline = self.line.now() + timeout_s
        while True:
            status = self.status()
            if status["state"] in states:
                return status
            if self.line.now() > deadline:
                raise TransportError(f"the logger stayed {status['state']} for {timeout_s:g} s")
            self.poll(0.05)

    # ---- downloads
    def download(
        self,
        name: str,
        folder: str | Path,
        resume: bool = False,
        progress: Callable[[int, int], None] | None = None,
        entry: LogEntry | None = None,
        chunk_bytes: int = CHUNK_MAX,
        window: int = WINDOW,
    ) -> DownloadResult:
        """Fetch one log into folder/name, verified; see the module docstring.

        resume: continue from folder/name.part (what an earlier, broken download verified). progress(done, total)
        is called as bytes are verified. window: requests in flight (WINDOW by default).
        DownloadError when the link breaks (the .part keeps the verified prefix) or the file fails its check.
        """
        final = log_path(folder, name)
        part = final.with_name(final.name + ".part")
        entry = entry or self.entry(name)
        if entry.name != name:
            raise DownloadError(f"asked for {name}, the logger listed {entry.name}")
        chunk_bytes = max(CHUNK_MIN, min(CHUNK_MAX, int(chunk_bytes)))
        final.parent.mkdir(parents=True, exist_ok=True)
        start = part.stat().st_size if resume and part.exists() else 0
        if start > entry.size:
            start = 0  # not a prefix of this file
        began = self.line.now()
        result = self._download_from(entry, part, start, progress, chunk_bytes, window)
        if not result.verified and start > 0 and entry.complete:
            # The kept prefix came from another file of that name (a reformatted card): fetch it all again.
            result = self._download_from(entry, part, 0, progress, chunk_bytes, window)
            result.note = (result.note + "; " if result.note else "") + "the kept .part did not match: fetched again"
        result.seconds = self.line.now() - began
        if entry.complete and not result.verified:
            raise DownloadError(f"{name}: downloaded, but {result.note or 'it does not match its CRC-32'}; kept as {part}")
        os.replace(part, final)
        result.path = final
        return result

    def _download_from(self, entry: LogEntry, part: Path, start: int, progress, chunk_bytes: int, window: int) -> DownloadResult:
        """Fetch entry from byte start on into part (truncated to start), then check the whole file."""
        fetch = _Fetch(entry.name, entry.size, start, chunk_bytes)
        with open(part, "r+b" if start and part.exists() else "wb") as out:
            out.truncate(start)
            out.seek(start)
            written = start
            if progress:
                progress(written, entry.size)
            silences = 0
            while written < entry.size:
                while len(fetch.inflight) < max(1, window) and (rng := fetch.take()) is not None:
                    fetch.inflight[self._send("read", entry.name, *rng)] = rng
                outcome = self._read_chunk(fetch)
                if outcome == "silence":
                    silences += 1
                    if silences >= MAX_SILENCES:
                        raise DownloadError(
                            f"{entry.name}: the link broke after {written} of {entry.size} bytes "
                            f"(no answer for {MAX_SILENCES * self.reply_timeout_s:g} s); "
                            f"the verified part is in {part}: run again with --resume"
                        )
                    continue
                silences = 0
                while written in fetch.received:
                    data = fetch.received.pop(written)
                    out.write(data)
                    written += len(data)
                    out.flush()
                    if progress:
                        progress(written, entry.size)
        note, checksum, verified = self._verify(part, entry)
        return DownloadResult(
            entry.name,
            part,
            entry.size,
            verified,
            checksum,
            entry.crc32,
            start,
            fetch.chunks,
            fetch.retransmissions,
            fetch.bad_chunks,
            fetch.lost_replies,
            0.0,
            note,
            fetch.timeouts,
        )

    def _read_chunk(self, fetch: _Fetch) -> str:
        """Take in one reply and its bytes: 'ok', 'bad', 'other' or 'silence' (every request in flight is lost)."""
        raw = self.line.read_line(self.reply_timeout_s)
        if raw is None:
            fetch.timeouts += 1
            fetch.lost_replies += len(fetch.inflight)
            for rng in fetch.inflight.values():
                fetch.again(rng, bad=False)
            fetch.inflight.clear()
            return "silence"
        message = self._parse(raw)
        if not isinstance(message, Reply) or (message.ok and message.command != "read"):
            return "other"
        seq = message.seq
        if not message.ok:
            rng = fetch.inflight.pop(seq, None) if isinstance(seq, int) else None
            if rng is None:
                return "other"
            self._lost_before(fetch, seq, rng)
            if message.error in TRANSPORT_ERRORS:
                fetch.again(rng, bad=True)
                return "bad"
            raise DownloadError(
                f"the logger refused to read {fetch.name} at {rng[0]}: {message.error} {message.message}".rstrip(),
                error=message.error,
            )
        f = message.fields
        got = (int(f["offset"]), int(f["length"]))
        if not 0 < got[1] <= CHUNK_MAX:
            return "other"
        data = self.line.read_exact(got[1], self.reply_timeout_s + got[1] / LINK_BYTES_S * 4)
        rng = fetch.inflight.get(seq) if isinstance(seq, int) else None
        if rng is not None:
            del fetch.inflight[seq]
            self._lost_before(fetch, seq, rng)
        elif got in fetch.retry:  # a late reply to a request given up on: as good as any
            fetch.retry.remove(got)
            heapq.heapify(fetch.retry)
            rng = got
        else:
            return "other"
        crc_ok = len(data) == got[1] and f"{binascii.crc_hqx(data, 0xFFFF):04X}" == str(f["crc"]).upper()
        if f["name"] != fetch.name or got != rng or not crc_ok:
            fetch.again(rng, bad=True)
            return "bad"
        fetch.received[rng[0]] = data
        fetch.good(CHUNK_MAX)
        return "ok"

    @staticmethod
    def _lost_before(fetch: _Fetch, seq: int, rng) -> None:
        """The logger answers in order: requests sent before seq that got no reply are lost."""
        while fetch.inflight:
            first_seq, first_rng = next(iter(fetch.inflight.items()))
            if (seq - first_seq) % 256 >= 128:  # sent after seq
                break
            del fetch.inflight[first_seq]
            fetch.lost_replies += 1
            fetch.again(first_rng, bad=False)

    @staticmethod
    def _verify(part: Path, entry: LogEntry) -> tuple[str, str, bool]:
        """(note, checksum status, verified) of a downloaded file against its log's own CRC-32 and `ls`."""
        data = part.read_bytes()
        if len(data) != entry.size:
            return f"{len(data)} bytes, the logger listed {entry.size}", "incomplete", False
        try:
            report = parse_log(data).report
        except LogFormatError as exc:
            return f"not a readable log: {exc}", "unreadable", False
        if report.checksum != "ok":
            return (
                {
                    "no_trailer": "no trailer (the log was not closed: a power cut?); "
                    f"blocks 0..{report.verified_through_seq} verified by their CRC-32 chain",
                    "incomplete": f"blocks missing after block {report.verified_through_seq}",
                    "mismatch": f"the CRC-32 chain breaks after block {report.verified_through_seq}",
                }[report.checksum],
                report.checksum,
                False,
            )
        trailer_end = BLOCK_SIZE * (report.verified_through_seq + 1)
        whole = zlib.crc32(data[: trailer_end - BLOCK_SIZE])
        if report.file_crc32 != whole:
            return "the blocks before the trailer do not give its CRC-32", "mismatch", False
        if entry.crc32 is not None and entry.crc32 != whole:
            return f"CRC-32 {whole:08x} but the logger listed {entry.crc32:08x}", "mismatch", False
        return "", "ok", True
