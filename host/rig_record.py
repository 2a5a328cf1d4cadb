"""Recording a virtual rig's links and replaying them: every byte each way on each board's link with its emulated
cycle, then the boards' current ELFs run against the recorded host bytes, to find the first byte they answer
differently (a regression check for firmware changes; docs/trial.md, "Record and replay").

A recording is JSON lines. The first is the header:

    {"record": "landfish-rig", "version": 1, "rig": "drive" | "logger" | "landfish", "settings": {...},
     "params": {...} | null, "f_cpu_hz": 16000000, "elf_sha256": {"drive": "...", ...}, "card_sha256": "..." | null}

then one object per chunk of bytes, in the order they happened:

    {"step": 7, "cycle": 56001, "board": "drive", "from": "host" | "board", "bytes": "status\\n"}

where "bytes" is the chunk decoded as Latin-1 (so every byte value maps to one character and back), "host" bytes are
what the host wrote (they entered the chip's UART after slice "step", at emulated cycle "cycle") and "board" bytes
what the board sent during slice "step", which ended at "cycle"; the last line is {"end_step": N, "end_cycle": C},
when the session closed. Replay keys on the slice: a changed ELF may end a slice a few cycles off (the last
instruction overshoots) without answering any differently.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from hil_sim.errors import LandfishError, ParameterError
from hil_sim.params import Params, load_params
from hil_sim.rig.boards import RIG_BOARDS, build_rig, card_image_of, rig_links
from hil_sim.rig.drive_rig import F_CPU_HZ, find_drive_firmware
from hil_sim.rig.logger_rig import find_logger_firmware
from host.transport import RigClock

RECORD_KIND = "landfish-rig"
RECORD_VERSION = 1
CONTEXT_BYTES = 48  # how much of each side a divergence report shows from the first differing byte


class RecordingError(LandfishError):
    """A recording file is missing, unreadable or not a landfish rig recording."""


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _elf_paths(board: str, drive_elf: Path | None, logger_elf: Path | None) -> dict[str, Path]:
    boards = ("drive", "logger") if board == "landfish" else (board,)
    paths = {
        "drive": (drive_elf or find_drive_firmware()) if "drive" in boards else None,
        "logger": (logger_elf or find_logger_firmware()) if "logger" in boards else None,
    }
    return {name: Path(path) for name, path in paths.items() if path is not None}


class RigRecorder:
    """Writes one rig session's recording as it happens (RigClock calls host_bytes and board_bytes); close() ends it
    with the session's last cycle. The file is written whole under a temporary name and renamed at close, so a path
    holds either a complete recording or none."""

    def __init__(
        self,
        path: str | Path,
        board: str,
        settings: dict,
        params: Params | None = None,
        drive_elf: Path | None = None,
        logger_elf: Path | None = None,
    ):
        self.path = Path(path)
        self._clock: RigClock | None = None
        header = {
            "record": RECORD_KIND,
            "version": RECORD_VERSION,
            "rig": board,
            "settings": settings,
            "params": params.as_dict() if params is not None else None,
            "f_cpu_hz": F_CPU_HZ,
            "elf_sha256": {name: _sha256_file(p) for name, p in _elf_paths(board, drive_elf, logger_elf).items()},
        }
        image = card_image_of(board, settings)
        header["card_sha256"] = _sha256_file(image) if image is not None and image.exists() else None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = self.path.with_name(self.path.name + ".part")
            self._file = open(self._tmp, "w")
        except OSError as exc:
            raise ParameterError(f"cannot write the recording {self.path}: {exc.strerror}") from None
        self._write(header)

    def _write(self, obj: dict) -> None:
        self._file.write(json.dumps(obj, separators=(",", ":")) + "\n")

    def attach(self, rig) -> None:
        """Record every link on the rig from now on (before the first line joins it)."""
        self._clock = RigClock.of(rig)
        self._clock.recorder = self

    def host_bytes(self, board: str, step: int, time_s: float, data: bytes) -> None:
        self._chunk(board, "host", step, time_s, data)

    def board_bytes(self, board: str, step: int, time_s: float, data: bytes) -> None:
        self._chunk(board, "board", step, time_s, data)

    def _chunk(self, board: str, source: str, step: int, time_s: float, data: bytes) -> None:
        self._write(
            {"step": step, "cycle": round(time_s * F_CPU_HZ), "board": board, "from": source, "bytes": data.decode("latin-1")}
        )

    def close(self) -> None:
        """End the recording at the rig's present cycle and put it in place."""
        if self._file.closed:
            return
        if self._clock is not None:
            self._write({"end_step": self._clock.steps, "end_cycle": round(self._clock.now() * F_CPU_HZ)})
            self._clock.recorder = None
        self._file.close()
        os.replace(self._tmp, self.path)


@contextlib.contextmanager
def recording(
    path: str | Path | None,
    board: str,
    settings: dict,
    rig,
    params: Params | None = None,
    drive_elf: Path | None = None,
    logger_elf: Path | None = None,
) -> Iterator[RigRecorder | None]:
    """Record the session on a freshly built rig into path (nothing when path is None); enter it before any line
    joins the rig. The recording is closed, and so complete, however the session ends."""
    if path is None:
        yield None
        return
    recorder = RigRecorder(path, board, settings, params, drive_elf, logger_elf)
    recorder.attach(rig)
    try:
        yield recorder
    finally:
        recorder.close()


@dataclasses.dataclass(frozen=True)
class Chunk:
    step: int
    cycle: int
    board: str
    source: str  # "host" or "board"
    data: bytes


@dataclasses.dataclass(frozen=True)
class Recording:
    header: dict
    chunks: list[Chunk]
    end_step: int
    end_cycle: int

    @property
    def board(self) -> str:
        return self.header["rig"]


def read_recording(path: str | Path) -> Recording:
    """Parse a recording; RecordingError (one line, with the line number) when it is not a complete one."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise RecordingError(f"no such recording: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"cannot read the recording {path}: {exc}") from None
    try:
        header = json.loads(lines[0]) if lines else {}
    except json.JSONDecodeError:
        header = {}
    if not isinstance(header, dict) or header.get("record") != RECORD_KIND:
        raise RecordingError(f'{path} is not a landfish rig recording (see docs/trial.md, "Record and replay")')
    if header.get("version") != RECORD_VERSION or header.get("rig") not in RIG_BOARDS:
        raise RecordingError(
            f"{path}: a recording of version {header.get('version')} for rig "
            f"'{header.get('rig')}'; this landfish reads version {RECORD_VERSION}"
        )
    chunks: list[Chunk] = []
    end = None
    for number, text in enumerate(lines[1:], start=2):
        try:
            obj = json.loads(text)
            if "end_step" in obj:
                end = (int(obj["end_step"]), int(obj["end_cycle"]))
                continue
            chunks.append(
                Chunk(
                    int(obj["step"]), int(obj["cycle"]), str(obj["board"]), str(obj["from"]), str(obj["bytes"]).encode("latin-1")
                )
            )
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeEncodeError):
            raise RecordingError(f"{path}: line {number} is not a recorded chunk") from None
    if end is None:
        raise RecordingError(f"{path} has no end: the recorded session did not close (an interrupted command?)")
    return Recording(header, chunks, *end)


@dataclasses.dataclass(frozen=True)
class Divergence:
    """The first byte a board sent differently from the recording: another value, in another slice, or not at all."""

    board: str
    byte_index: int  # in that board's output since power-up
    step: int | None  # the slice the replay sent it in (None: the replay never sent it)
    cycle: int | None  # the emulated cycle that slice ended at
    expected_step: int | None  # the slice the recording had it in (None: the recording has no such byte)
    expected: bytes  # the recording's bytes from there (up to CONTEXT_BYTES)
    got: bytes  # the replay's bytes from there (that slice's)

    def describe(self) -> str:
        def show(data: bytes) -> str:
            return repr(data.decode("latin-1")) if data else "nothing"

        where = f"slice {self.step} (cycle {self.cycle})" if self.step is not None else f"slice {self.expected_step} (recorded)"
        late = (
            f" in slice {self.expected_step}"
            if self.expected_step is not None and self.step is not None and self.expected_step != self.step
            else ""
        )
        return (
            f"the {self.board} diverges at its output byte {self.byte_index}, {where}: expected "
            f"{show(self.expected)}{late}, got {show(self.got)}"
        )

    def as_dict(self) -> dict:
        return {
            "board": self.board,
            "byte_index": self.byte_index,
            "step": self.step,
            "cycle": self.cycle,
            "expected_step": self.expected_step,
            "expected": self.expected.decode("latin-1"),
            "got": self.got.decode("latin-1"),
        }


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    board: str
    identical: bool
    divergence: Divergence | None
    end_step: int
    end_cycle: int
    host_bytes: dict[str, int]
    board_bytes: dict[str, int]  # compared and equal, per board
    elf_changed: dict[str, bool]  # the ELF's sha256 differs from the recorded one

    def as_dict(self) -> dict:
        return {
            "rig": self.board,
            "identical": self.identical,
            "end_step": self.end_step,
            "end_cycle": self.end_cycle,
            "emulated_s": self.end_cycle / F_CPU_HZ,
            "host_bytes": self.host_bytes,
            "board_bytes": self.board_bytes,
            "elf_changed": self.elf_changed,
            "divergence": self.divergence.as_dict() if self.divergence is not None else None,
        }


class _Expected:
    """One board's recorded output as a byte stream with the slice of each byte."""

    def __init__(self, chunks: list[Chunk]):
        self.data = b"".join(c.data for c in chunks)
        self.steps = [c.step for c in chunks for _ in c.data]
        self.pos = 0

    def check(self, board: str, step: int, cycle: int, got: bytes) -> Divergence | None:
        """Compare the replay's next bytes, sent in slice step; the first difference, if any."""
        for i, byte in enumerate(got):
            k = self.pos + i
            if k >= len(self.data) or self.data[k] != byte or self.steps[k] != step:
                return Divergence(
                    board,
                    k,
                    step,
                    cycle,
                    self.steps[k] if k < len(self.data) else None,
                    self.data[k : k + CONTEXT_BYTES],
                    got[i : i + CONTEXT_BYTES],
                )
        self.pos += len(got)
        return None

    def missing(self, board: str) -> Divergence | None:
        """The first recorded byte the replay never sent, if any."""
        if self.pos >= len(self.data):
            return None
        return Divergence(board, self.pos, None, None, self.steps[self.pos], self.data[self.pos : self.pos + CONTEXT_BYTES], b"")


def replay(
    path: str | Path,
    drive_elf: Path | None = None,
    logger_elf: Path | None = None,
    progress: Callable[[float], None] | None = None,
) -> ReplayResult:
    """Run the boards' ELFs (default: this checkout's builds) against a recording's host bytes, each written after
    the slice it was recorded after, comparing every byte the boards send with the recording (value and slice);
    stops at the first divergence."""
    rec = read_recording(path)
    board = rec.board
    settings = dict(rec.header.get("settings") or {})
    params = load_params().replace(**rec.header["params"]) if rec.header.get("params") else None
    elfs = _elf_paths(board, drive_elf, logger_elf)
    for name, elf in elfs.items():
        if not elf.exists():
            raise ParameterError(f"no {name} firmware at {elf} (run `make firmware`, or give --{name}-elf PATH)")
    elf_changed = {name: _sha256_file(p) != rec.header.get("elf_sha256", {}).get(name) for name, p in elfs.items()}
    with tempfile.TemporaryDirectory(prefix="landfish-replay-") as scratch:
        image = card_image_of(board, settings)
        if image is not None:
            # The recorded card, never the user's: replay on a copy, and only of the card as it was recorded.
            if rec.header.get("card_sha256") is None or not image.exists():
                raise ParameterError(
                    f"the recording used the card image {image}, which is gone or was new then; replay needs the card as it was"
                )
            if _sha256_file(image) != rec.header["card_sha256"]:
                raise ParameterError(f"the card image {image} changed since the recording; replay needs the card as it was")
            settings["card_image"] = str(shutil.copyfile(image, Path(scratch) / "card.img"))
        result = _replay_rig(
            rec, build_rig(board, settings, params, drive_elf=elfs.get("drive"), logger_elf=elfs.get("logger")), progress
        )
    return dataclasses.replace(result, elf_changed=elf_changed)


def _replay_rig(rec: Recording, rig, progress) -> ReplayResult:
    """Step the rig slice by slice as the recorded host did, writing its bytes after the slices it wrote them after
    and comparing what the boards send in each slice."""
    board = rec.board
    host = [c for c in rec.chunks if c.source == "host"]
    divergence = None
    try:
        links = rig_links(board, rig)
        unknown = {c.board for c in rec.chunks} - set(links)
        if unknown:
            raise RecordingError(f"the recording has bytes for {', '.join(sorted(unknown))}, which a {board} rig does not have")
        expected = {name: _Expected([c for c in rec.chunks if c.source == "board" and c.board == name]) for name in links}
        step, nxt = 0, 0

        def take() -> Divergence | None:
            # in the order RigClock takes them: the lines' attach order, which rig_links gives
            cycle = round(rig.time_s * F_CPU_HZ)
            for name, link in links.items():
                got = link.uart_read()
                if got:
                    found = expected[name].check(name, step, cycle, got)
                    if found is not None:
                        return found
            return None

        divergence = take()  # what the boards sent before the host's lines joined (nothing, at power-up)
        while divergence is None:
            while nxt < len(host) and host[nxt].step <= step:
                links[host[nxt].board].uart_write(host[nxt].data)
                nxt += 1
            if step >= rec.end_step:
                break
            rig.step()
            step += 1
            divergence = take()
            if progress is not None and step % 256 == 0:
                progress(step / max(1, rec.end_step))
        for name, stream in expected.items():
            if divergence is None:
                divergence = stream.missing(name)
    finally:
        rig.close()
        if board != "drive":
            rig.remove_image()
    host_bytes = {name: sum(len(c.data) for c in host if c.board == name) for name in expected}
    compared = {name: stream.pos for name, stream in expected.items()}
    return ReplayResult(board, divergence is None, divergence, rec.end_step, rec.end_cycle, host_bytes, compared, {})
