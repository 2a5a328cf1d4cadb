"""The log's blocks as docs/log-format.md defines them: 512 bytes, a 32-byte head, the payload, a CRC-16.

This module knows the block layout only; what the records hold comes from the header text
(host/logs/header.py), which the logger writes from the firmware's one schema table.
"""

from __future__ import annotations

import binascii
import dataclasses
import struct

import numpy as np

from hil_sim.errors import LandfishError

MAGIC = b"LFLG"
VERSION = 1
BLOCK_SIZE = 512
HEAD_SIZE = 32
PAYLOAD_SIZE = 478
CRC_OFFSET = 510
KIND_HEADER = ord("H")
KIND_DATA = ord("D")
KIND_TRAILER = ord("T")
KIND_NAMES = {KIND_HEADER: "header", KIND_DATA: "data", KIND_TRAILER: "trailer"}
MIN_RECORD = 5  # a tag and a clock
# The trailer's count: why the log ended (firmware/lib/logfmt/logfmt_block.h, LogfmtEnd).
END_REASONS = {0: "stop", 1: "card_full", 2: "card_error", 3: "low_power"}

MAGIC_WORD = int.from_bytes(MAGIC, "little")
SPARSE_MAGICS = 256  # magics block_candidates finds with bytes.find before it turns to numpy
_KIND_WORDS = tuple(kind | VERSION << 8 for kind in (KIND_HEADER, KIND_DATA, KIND_TRAILER))  # bytes 4, 5 of a head

# magic, kind, version, used, log_id, seq, crc32_prev, word_a, word_b, count, reserved
HEAD = struct.Struct("<4sBBHIIIIIHH")
assert HEAD.size == HEAD_SIZE


class LogFormatError(LandfishError):
    """A file that cannot be read as a landfish log: no header, an incomplete or malformed header."""


@dataclasses.dataclass(slots=True)
class Block:
    """One valid block: its place in the file and its head. word_a / word_b / count mean, by kind:
    header: text length, 0, header blocks; data: first t_us, records dropped before it, records;
    trailer: records in the log, records dropped in all, end reason."""

    offset: int
    kind: int
    used: int
    log_id: int
    seq: int
    crc32_prev: int
    word_a: int
    word_b: int
    count: int

    @property
    def end(self) -> int:
        return self.offset + BLOCK_SIZE


def crc16(data) -> int:
    """CRC-16/CCITT-FALSE (the project's one CRC-16, firmware/lib/proto/proto_crc16): crc_hqx from 0xFFFF."""
    return binascii.crc_hqx(data, 0xFFFF)


def check_block(buf: bytes, offset: int, view: memoryview | None = None) -> tuple[Block | None, str]:
    """The block at offset if it is valid (magic, CRC-16, version, a consistent head), else (None, why not).
    view: a memoryview of buf, to spare a copy of each block (scanning a file)."""
    if offset < 0 or offset + BLOCK_SIZE > len(buf):
        return None, "short"
    if not buf.startswith(MAGIC, offset):
        return None, "bad magic"
    body = (view if view is not None else memoryview(buf))[offset : offset + CRC_OFFSET]
    if binascii.crc_hqx(body, 0xFFFF) != buf[offset + CRC_OFFSET] | (buf[offset + CRC_OFFSET + 1] << 8):
        return None, "bad CRC"
    _, kind, version, used, log_id, seq, crc32_prev, word_a, word_b, count, _ = HEAD.unpack_from(buf, offset)
    if version != VERSION:
        return None, f"format version {version}"
    if kind not in KIND_NAMES or used > PAYLOAD_SIZE:
        return None, "inconsistent head"
    if kind == KIND_DATA and count * MIN_RECORD > used:
        return None, "inconsistent head"
    if kind == KIND_HEADER and not (seq < count and used > 0):
        return None, "inconsistent head"
    return Block(offset, kind, used, log_id, seq, crc32_prev, word_a, word_b, count), ""


def block_candidates(buf: bytes, lo: int, hi: int) -> np.ndarray:
    """Offsets in [lo, hi), ascending, where a block may start: the magic, a known kind, this version and a head
    that check_block would accept; only their CRC-16 is left to check. The first SPARSE_MAGICS magics are found
    with bytes.find; past them (a file of nothing but magics) numpy reads the rest as little-endian u32 words in
    each of the four byte phases: a word equal to the magic followed by one that holds a kind and the version."""
    hi = min(hi, len(buf) - BLOCK_SIZE + 1)
    if hi <= lo:
        return np.zeros(0, dtype=np.int64)
    found, at = [], buf.find(MAGIC, lo, hi + 3)
    while at >= 0 and len(found) < SPARSE_MAGICS:
        found.append(at)
        at = buf.find(MAGIC, at + 4, hi + 3)
    phases = [np.asarray(found, dtype=np.int64)]
    if at >= 0:  # many magics: the rest of the stretch in numpy
        for start in range(at, min(at + 4, hi)):
            words = (hi - start + 3) // 4  # offsets start, start + 4, ... below hi; the word after each is in buf
            v = np.frombuffer(buf, "<u4", count=words + 1, offset=start)
            kind_version = v[1:] & 0xFFFF
            hit = (v[:-1] == MAGIC_WORD) & (
                (kind_version == _KIND_WORDS[0]) | (kind_version == _KIND_WORDS[1]) | (kind_version == _KIND_WORDS[2])
            )
            phases.append(np.flatnonzero(hit) * 4 + start)
    at = np.sort(np.concatenate(phases)).astype(np.int64)
    arr = np.frombuffer(buf, dtype=np.uint8)
    kind, version = arr[at + 4], arr[at + 5]
    used, seq, count = (_gather_le(arr, at + offset, size) for offset, size in ((6, 2), (12, 4), (28, 2)))
    ok = (version == VERSION) & (used <= PAYLOAD_SIZE) & ((kind == KIND_HEADER) | (kind == KIND_DATA) | (kind == KIND_TRAILER))
    ok &= ~(((kind == KIND_DATA) & (count * MIN_RECORD > used)) | ((kind == KIND_HEADER) & ((seq >= count) | (used == 0))))
    return at[ok]


def _gather_le(arr: np.ndarray, at: np.ndarray, size: int) -> np.ndarray:
    """The little-endian unsigned integers of size bytes at each offset in at, as int64."""
    value = np.zeros(at.size, dtype=np.int64)
    for k in range(size):
        value |= arr[at + k].astype(np.int64) << (8 * k)
    return value
