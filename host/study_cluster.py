"""A study's trials as dask.distributed tasks, for studies that outgrow one machine (`landfish study --scheduler`).

Each task runs one trial into a temporary folder on its worker and returns the trial's record and every
file of its folder as bytes; the study writes them into its own folder, so the workers need no shared
disk. What a trial needs from the study's machine travels in the task: the trial runner (pickled, sent
once to every worker) and, for the virtual landfish, both boards' firmware ELFs as bytes (ShippedFirmware),
written to a worker-local temporary folder, not looked for at a path. Resuming, the progress bar and what
is recorded are those of host/study.py's run_study, which calls run_on_cluster.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import tempfile
import time
import traceback
import uuid
from pathlib import Path

from hil_sim.errors import LandfishError
from hil_sim.params import Params
from hil_sim.rig.drive_rig import find_drive_firmware
from hil_sim.rig.logger_rig import find_logger_firmware
from host import board_session

FIRMWARE_DIR = "landfish-firmware"  # under the worker's temporary folder, one subfolder per pair of ELFs
PROFILER_CALLBACKS = ("profile", "profile-cycle")  # a dask worker's statistical profiler (distributed/worker.py)


@dataclasses.dataclass(frozen=True)
class ShippedFirmware:
    """Both boards' firmware ELFs as bytes, to run on a machine that has not built them."""

    drive_elf: bytes
    logger_elf: bytes

    @classmethod
    def from_checkout(cls) -> ShippedFirmware:
        """This checkout's ELFs ($LANDFISH_DRIVE_ELF / $LANDFISH_LOGGER_ELF, else the offline builds)."""
        return cls(find_drive_firmware().read_bytes(), find_logger_firmware().read_bytes())

    @property
    def digest(self) -> str:
        """A short hash of both ELFs: their folder's name on a worker."""
        return hashlib.sha256(self.drive_elf + b"\0" + self.logger_elf).hexdigest()[:16]

    def paths(self, root: str | Path | None = None) -> tuple[Path, Path]:
        """The drive's and the logger's ELF written under root (default: this machine's temporary folder), each
        written once and renamed into place, so trials running at once on one worker share them safely."""
        folder = Path(root or tempfile.gettempdir()) / FIRMWARE_DIR / self.digest
        folder.mkdir(parents=True, exist_ok=True)
        out = []
        for name, data in (("drive.elf", self.drive_elf), ("logger.elf", self.logger_elf)):
            path = folder / name
            if not (path.is_file() and path.read_bytes() == data):
                tmp = folder / f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, path)
            out.append(path)
        return out[0], out[1]


@dataclasses.dataclass(frozen=True)
class ShippedVirtualBoards:
    """connect() for host.trial.run_trial on a worker: a fresh virtual landfish running the firmware it was given."""

    virtual: board_session.VirtualRig
    params: Params
    firmware: ShippedFirmware

    def __call__(self, record: Path | None = None) -> contextlib.AbstractContextManager[board_session.RobotSession]:
        drive_elf, logger_elf = self.firmware.paths()
        elfs = {"drive_elf": drive_elf, "logger_elf": logger_elf}
        return board_session.robot_on_rig(self.virtual, self.params, **elfs, **({"record": record} if record else {}))


def remote_trial(run_trial, spec) -> tuple[dict, dict[str, bytes], float]:
    """One trial on a worker: run_trial(spec, folder) in a temporary folder; its result, the folder's files
    (name -> bytes) and the wall time."""
    with tempfile.TemporaryDirectory(prefix=f"landfish-{spec.trial_id}-") as tmp:
        folder = Path(tmp) / spec.trial_id
        folder.mkdir()
        start = time.monotonic()
        outcome = run_trial(spec, folder)
        elapsed = time.monotonic() - start
        files = {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
    return outcome, files, elapsed


def unpack(folder: Path, files: dict[str, bytes]) -> None:
    """A trial's files from a worker written into its study folder, each through a temporary file renamed into
    place; names are plain file names (a path from a worker is refused)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        if Path(name).name != name or name in ("", ".", ".."):
            raise LandfishError(f"a worker returned the file name {name!r}, not a plain name")
        tmp = folder / f".{name}.part"
        tmp.write_bytes(data)
        os.replace(tmp, folder / name)


def connect(address: str):
    """A dask.distributed client of the scheduler at address; one clear LandfishError when it cannot be reached."""
    try:
        from distributed import Client  # dask: an optional dependency, loaded by a study on a cluster only
    except ImportError:
        raise LandfishError("--scheduler needs dask.distributed: pip install 'landfish[dask]'") from None
    try:
        return Client(address, timeout="15s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise LandfishError(f"cannot reach the dask scheduler at {address}: {exc}") from None


def _profiler(on: bool, dask_worker=None) -> bool:
    """Start or stop a worker's statistical profiler (client.run calls it on every worker); True if it has one.

    The profiler samples every thread's stack every 10 ms while holding the GIL: it slowed a virtual trial
    1.7x on a loaded machine."""
    found = False
    for name in PROFILER_CALLBACKS:
        callback = getattr(dask_worker, "periodic_callbacks", {}).get(name)
        if callback is not None:
            found = True
            callback.start() if on else callback.stop()
    return found


def run_on_cluster(todo: list, out_dir: Path, run_trial, client, begin, stopped, crashed, finish, checked) -> None:
    """The trials of todo as tasks on the cluster of client (see connect), each outcome recorded as it comes back (the
    hooks are run_study's: begin, stopped, crashed, finish, and checked(outcome, spec) for the runner's result). A
    LandfishError from a trial (a user's mistake) or an interrupt cancels the rest and is raised, every finished
    trial kept. The workers' profilers are off while the study runs (see _profiler)."""
    from distributed import as_completed  # dask: an optional dependency (connect has checked it is there)

    profiled = [w for w, has in client.run(_profiler, False).items() if has]
    try:
        _run_tasks(todo, out_dir, run_trial, client, begin, stopped, crashed, finish, checked, as_completed)
    finally:
        if profiled:
            with contextlib.suppress(Exception):  # a worker that left meanwhile
                client.run(_profiler, True, workers=profiled)


def _run_tasks(todo, out_dir, run_trial, client, begin, stopped, crashed, finish, checked, as_completed) -> None:
    runner = client.scatter(run_trial, broadcast=True, hash=False)
    session = uuid.uuid4().hex[:8]
    futures = {}
    for spec in todo:
        begin(spec, "queued")
        futures[client.submit(remote_trial, runner, spec, key=f"landfish-trial-{spec.trial_id}-{session}", pure=False)] = spec
    done: set[str] = set()
    try:
        for future in as_completed(futures):
            spec = futures[future]
            done.add(spec.trial_id)
            try:
                outcome, files, elapsed = future.result()
                unpack(out_dir / spec.trial_id, files)
                outcome = checked(outcome, spec)
            except LandfishError as exc:
                stopped(spec, str(exc))
                raise
            except Exception as exc:
                outcome, elapsed = crashed(spec, exc, "".join(traceback.format_exception(exc))), math.nan
            finish(spec, outcome, elapsed)
    except BaseException as exc:
        client.cancel(list(futures))
        for spec in todo:
            if spec.trial_id not in done:
                stopped(spec, str(exc) if isinstance(exc, LandfishError) else "interrupted")
        raise
