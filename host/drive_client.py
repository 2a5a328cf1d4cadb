"""The tail drive client: framed requests with sequence numbers and CRC, asynchronous messages kept aside."""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable

from hil_sim.errors import ParameterError
from host import protocol
from host.analysis.phi import fit_phi
from host.device_client import DeviceClient
from host.protocol import Notice, ProtocolError, Telemetry
from host.transport import SerialLine, TransportError


class DriveError(ProtocolError):
    """The drive refused a request or reported a fault."""


# Status requests during a run at most this often (s): poll() returns at every telemetry line, and a status a line
# would be one request per telemetry sample.
STATUS_POLL_S = 0.1

# The amplitude a run reaches may fall this far below amp_deg before the run counts as motor-limited: status prints
# amp_run_deg with 2 decimals.
MOTOR_LIMIT_TOLERANCE_DEG = 0.01


@dataclasses.dataclass
class RunRecord:
    """What a gait run produced: the telemetry samples, the state messages seen and the motor limit found before it."""

    telemetry: list[Telemetry]
    notices: list[Notice]
    start_ms: int
    end_ms: int
    motor_limit: dict | None = None


def motor_limit_of(status: dict, amp_deg: float, freq_hz: float) -> dict:
    """The motor-limit report of a gait from the drive's status (after calibration) and the commanded gait.

    Keys: limited (bool: the motor cannot follow a omega, so the drive's governor lowers the amplitude),
    commanded_amp_deg, reach_amp_deg (the amplitude the run will reach: the command when not limited), freq_hz,
    needed_rad_s (a omega of the command at the tail), top_rad_s (the tail's top speed from the calibration).
    """
    reach = float(status["amp_run_deg"])
    return {
        "limited": reach < amp_deg - MOTOR_LIMIT_TOLERANCE_DEG,
        "commanded_amp_deg": float(amp_deg),
        "reach_amp_deg": reach,
        "freq_hz": float(freq_hz),
        "needed_rad_s": math.radians(amp_deg) * 2.0 * math.pi * freq_hz,
        "top_rad_s": float(status["top_rad_s"]),
    }


def gait_summary(samples: list[Telemetry], freq_hz: float, start_ms: int, end_ms: int) -> dict:
    """Realized amplitude, phase lag and tracking of the telemetry samples in [start_ms, end_ms] (a steady window).

    The tail angle and the drive's reference are each fitted with a sine at freq_hz and its harmonics
    (host.analysis.phi.fit_phi): realized_amp_deg is the tail's fundamental, ref_amp_deg the reference's (the
    amplitude loop's corrected one), phase_lag_deg how far the tail's fundamental trails the reference's (positive:
    behind), tracking_rms_deg the RMS of phi - phi_ref and shape_rms_deg the RMS of phi less its fitted sine (how
    far from a sine it is: flattened troughs show here). NaN values with fewer than 16 samples.
    """
    steady = [s for s in samples if start_ms <= s.t_ms <= end_ms]
    result = {
        "samples": len(steady),
        "realized_amp_deg": math.nan,
        "ref_amp_deg": math.nan,
        "phase_lag_deg": math.nan,
        "offset_deg": math.nan,
        "tracking_rms_deg": math.nan,
        "shape_rms_deg": math.nan,
    }
    if len(steady) < 16:
        return result
    t = [s.t_ms / 1000.0 for s in steady]
    phi = fit_phi(t, [math.radians(s.phi_deg) for s in steady], freq_hz, fit_frequency=False)
    ref = fit_phi(t, [math.radians(s.phi_ref_deg) for s in steady], freq_hz, fit_frequency=False)
    lag = math.degrees((ref.phase_rad - phi.phase_rad + math.pi) % (2.0 * math.pi) - math.pi)
    errors = [s.phi_deg - s.phi_ref_deg for s in steady]
    result.update(
        realized_amp_deg=math.degrees(phi.amplitude_rad),
        ref_amp_deg=math.degrees(ref.amplitude_rad),
        phase_lag_deg=lag,
        offset_deg=math.degrees(phi.offset_rad),
        tracking_rms_deg=math.sqrt(sum(e * e for e in errors) / len(errors)),
        shape_rms_deg=math.degrees(phi.rms_residual_rad),
    )
    return result


class DriveClient(DeviceClient):
    """Talks to one drive over a SerialLine. identify() must succeed before anything else is trusted.

    No request is sent again when its reply is lost: the drive's link is a short USB cable, and a silent drive should
    be reported at once.
    """

    board = "drive"
    error_class = DriveError

    def __init__(self, line: SerialLine, reply_timeout_s: float = 2.0):
        super().__init__(line, protocol.DRIVE, reply_timeout_s)
        self.telemetry: collections.deque[Telemetry] = collections.deque(maxlen=100_000)

    # ---- commands (identify, status, get, set, save: DeviceClient)
    def _keep(self, message) -> None:
        if isinstance(message, Telemetry):
            self.telemetry.append(message)
        super()._keep(message)

    def stop(self) -> None:
        """Stop whatever runs: ramp out a gait, abort a calibration, clear a fault."""
        self.request("stop")

    def wait_state(self, states: set[str], timeout_s: float) -> dict:
        """Poll until the drive's state is one of states; returns the status. DriveError on a fault."""
        deadline = self.line.now() + timeout_s
        while True:
            status = self.status()
            if status["state"] in states:
                return status
            if status["state"] == "FAULT":
                raise DriveError(f"the drive faulted: {status['fault']}", error=status["fault"])
            if self.line.now() > deadline:
                raise TransportError(f"the drive stayed {status['state']} for {timeout_s:g} s")
            self.poll(0.05)

    def _drain(self, seconds: float) -> None:
        """Keep the lines that arrive for seconds (telemetry, notices) without sending anything."""
        until = self.line.now() + seconds
        while (left := until - self.line.now()) > 0:
            self.poll(left)

    def motor_limit(self) -> dict:
        """Whether a run of the drive's amp_deg at freq_hz is motor-limited, and the amplitude it will reach.

        Ask after calibration (the top speed comes from it); see motor_limit_of for the keys.
        """
        params = self.get()
        return motor_limit_of(self.status(), float(params["amp_deg"]), float(params["freq_hz"]))

    def calibrate(self, timeout_s: float = 60.0) -> dict:
        """Run the end-stop centering calibration and wait for READY; DriveError with the fault code otherwise."""
        self.request("calibrate")
        return self.wait_state({"READY"}, timeout_s)

    def run(
        self,
        duration_s: float,
        telemetry_hz: int = 100,
        timeout_s: float | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> RunRecord:
        """Run the gait for duration_s of the drive's own clock with telemetry, stop, wait for READY.

        The motor limit is read before `run` (the record's motor_limit). progress(fraction) is called as the drive's
        clock advances through the run. A duration that is not a positive number of seconds is refused before anything
        is sent (ParameterError).
        """
        if (
            isinstance(duration_s, bool)
            or not isinstance(duration_s, (int, float))
            or not (math.isfinite(duration_s) and duration_s > 0)
        ):
            raise ParameterError(f"the run's duration must be a positive number of seconds, not {duration_s!r}")
        limit = self.motor_limit()
        self.request("telemetry", telemetry_hz)
        self.telemetry.clear()
        start_ms = int(self.status()["t_ms"])
        self.request("run")
        end_ms = start_ms + int(duration_s * 1000)
        deadline = self.line.now() + (timeout_s if timeout_s is not None else 10 * duration_s + 30)
        try:
            while True:
                status = self.status()
                if status["state"] == "FAULT":
                    raise DriveError(f"the drive faulted during the run: {status['fault']}", error=status["fault"])
                if progress is not None:
                    progress(min(1.0, max(0.0, (status["t_ms"] - start_ms) / max(1, end_ms - start_ms))))
                if status["t_ms"] >= end_ms:
                    break
                if self.line.now() > deadline:
                    raise TransportError("the run did not finish in time")
                self._drain(STATUS_POLL_S)
        finally:
            try:
                self.stop()
            except (DriveError, TransportError):
                pass
        self.wait_state({"READY"}, 30.0)
        self.request("telemetry", 0)
        samples = [s for s in self.telemetry if s.t_ms >= start_ms]
        return RunRecord(samples, list(self.notices), start_ms, end_ms, limit)
