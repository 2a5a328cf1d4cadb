"""Running a lock-step rig in a background thread: start()/stop() around its step(), close() at the end of a with block."""

from __future__ import annotations

import abc
import math
import threading
import time
from typing import Self

from hil_sim.errors import ParameterError


class BackgroundRig(abc.ABC):
    """A rig that a thread can run as fast as the machine allows, for a host on its pseudo-terminals.

    A subclass defines step() (which holds self._lock) and close() (which calls stop() first), and calls
    super().__init__() before anything steps it. stop() keeps the rig's state: start() again runs on from it.
    """

    thread_name = "rig"

    def __init__(self) -> None:
        self._lock = threading.RLock()  # re-entrant: a locked method may call another (step -> apply)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.clock_held = False  # set by a host that steps the rig itself (host.transport.RigLine)

    @abc.abstractmethod
    def step(self) -> object:
        """Advance the rig one slice (the subclass's lock step)."""

    def start(self, speed: float | None = None) -> None:
        """Run step() in a background thread until stop(); does nothing when already running.

        speed: None runs as fast as the machine allows; a positive number paces the rig at that many emulated seconds
        per wall second (1.0: real time, so a person sees the board's true timing), never ahead of it (a loaded
        machine may fall behind). The subclass has time_s. Refused once a host holds the rig's clock
        (host.transport.RigLine steps it itself): two steppers would race.
        """
        if self.clock_held:
            raise RuntimeError(f"{self.thread_name}: a host steps this rig on its virtual clock; it cannot also run free")
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise ParameterError(f"the rig's speed must be a positive number of emulated seconds per second, not {speed}")
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, args=(speed,), name=self.thread_name, daemon=True)
        self._thread.start()

    def _loop(self, speed: float | None) -> None:
        if speed is None:
            while not self._stop.is_set():
                self.step()
            return
        wall0, emulated0 = time.monotonic(), self.time_s
        while not self._stop.is_set():
            self.step()
            # Sleep until the wall clock has caught up with the emulated time this slice reached.
            ahead_s = (self.time_s - emulated0) / speed - (time.monotonic() - wall0)
            if ahead_s > 0:
                self._stop.wait(ahead_s)

    def stop(self) -> None:
        """Stop the background thread and wait for its last step (the rig keeps its state)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        """Stop the thread; a subclass also frees its chips."""
        self.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
