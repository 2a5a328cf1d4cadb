"""One trial as the paper ran it, scripted: on the virtual landfish or on the real robot's two boards.

The protocol (run_trial): set the logger's clock and the trial's metadata, set the gait on the
drive, calibrate the drive (end stops, back to the centre), zero the joint encoder there, start the
log, keep still for STILL_S (the IMUs' bias is estimated from it), run the gait for the duration,
stop, close the log, download and verify it, parse it, analyse it, draw the figures. A virtual trial
also saves the plant's truth and compares the analysis with it.

The trial folder: the raw log (LOGnnnnn.BIN), the parsed data (log.csv), trial.json (the spec, the
status, the analysis, the model runs and, virtual, the truth), the figures (PNG) and truth.npz.
The status (host/trial_status.py) is ok, doubtful or failed with its reasons: a fault of the rig (a
drive fault, a logger or card error, a broken link) or a log that cannot be analysed fails the trial;
doubts about the data (records lost, wheels faster than the logger counts, implausible analysis
inputs) make it doubtful, or failed when the data are known wrong. A user's mistake (a bad value) raises.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import functools
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError, LandfishError, ParameterError
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.model.steady_state import check_window, steady_state_velocity
from hil_sim.params import Params
from hil_sim.plant.body_wheels import peak_edge_rate
from host import trial_status
from host.analysis.inputs import trial_from_log
from host.analysis.phi import fit_phi
from host.analysis.trial import DEFAULT_RAMP_S, analyze_trial
from host.analysis.window import DEFAULT_WINDOW_S, detrend, window_mask
from host.board_session import RobotSession, landfish_settings, rig_choice, robot_on_ports, robot_on_rig
from host.digest import run_digest
from host.drive_client import DriveError
from host.json_file import write_json
from host.logger_client import WHEEL_DECODER_EDGES_PER_S, WHEEL_DECODERS, LoggerError
from host.logs import LogFormatError, read_log
from host.logs.export import export
from host.protocol import LOGGER_SPEC, SPEC, ProtocolError
from host.study_cluster import ShippedFirmware, ShippedVirtualBoards
from host.transport import TransportError
from host.trial_status import Reason, failure, status_fields

VIRTUAL_RTC_EPOCH_S = 1_798_761_600  # 2027-01-01T00:00:00Z: the RTC a virtual trial sets
EDGE_MARGIN = 1.25  # a trial's predicted wheel edge rate times this must fit its decoder's capacity
STILL_S = 2.0  # emulated/device seconds of stillness logged before the gait starts
SETTLE_S = 0.5  # after the gait's ramp-out, before the log is closed
TRIAL_JSON = "trial.json"
RIG_RECORD_NAME = "rig-record.jsonl"  # a trial's recording of its rig's links in its folder (study --record)
Progress = Callable[[str, float], None]  # (stage, fraction of that stage done)


@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """What one trial runs: the gait and its length; trial_id names the folder and the log."""

    freq_hz: float
    amp_deg: float
    beta_rad: float = 0.0
    duration_s: float = 45.0
    trial_id: str = ""

    def __post_init__(self):
        for name in ("freq_hz", "amp_deg", "duration_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a number > 0, not {value!r}")
        if not math.isfinite(self.beta_rad):
            raise ParameterError(f"beta_rad must be finite, not {self.beta_rad!r}")
        if not self.trial_id:
            object.__setattr__(self, "trial_id", f"f{self.freq_hz:g}_a{self.amp_deg:g}")
        if not all(c.isalnum() or c in "._-" for c in self.trial_id) or len(self.trial_id) > 24:
            raise ParameterError(f"trial id '{self.trial_id}' must be up to 24 letters, digits, '.', '_' or '-'")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


Connect = Callable[[], contextlib.AbstractContextManager[RobotSession]]  # a fresh connection to the boards per trial


class TrialRunner:
    """runner(spec, out_dir, progress=None) -> dict: run_trial on the boards connect() opens. Picklable, so a study
    can run trials in worker processes or on a cluster (each trial opens its own connection).

    record: a file to record the virtual rig's links into (host.rig_record), or True for RIG_RECORD_NAME in each
    trial's folder (a study); connect then takes record=PATH. rtc_epoch_s: the logger clock's setting (None:
    run_trial's default)."""

    def __init__(
        self,
        connect: Connect,
        params: Params,
        window_s: tuple[float, float] | None = None,
        record: Path | bool | None = None,
        rtc_epoch_s: int | None = None,
    ):
        self.connect, self.params, self.window_s = connect, params, window_s
        self.record, self.rtc_epoch_s = record, rtc_epoch_s

    def __call__(self, spec: TrialSpec, out_dir: Path, progress: Progress | None = None) -> dict:
        record = self.record if isinstance(self.record, Path) else Path(out_dir) / RIG_RECORD_NAME if self.record else None
        connect = functools.partial(self.connect, record=record) if record is not None else self.connect
        return run_trial(
            spec, out_dir, connect, self.params, progress=progress, window_s=self.window_s, rtc_epoch_s=self.rtc_epoch_s
        )


def trial_runner(
    drive_port: str | None,
    logger_port: str | None,
    rig: str | None,
    rig_sets: list[str],
    params: Params,
    window_s: tuple[float, float] | None = None,
    ship_firmware: bool = False,
    record: Path | bool | None = None,
    rtc_epoch_s: int | None = None,
) -> TrialRunner:
    """The TrialRunner for the robot on its two ports or for the virtual landfish (host.board_session.rig_choice's
    rules); a bad rig option or setting raises before any trial. ship_firmware: the virtual landfish's ELFs travel
    with the runner as bytes (host/study_cluster.py), for machines that have not built them. record and rtc_epoch_s:
    see TrialRunner (record needs the virtual landfish)."""
    if rtc_epoch_s is not None and not 0 <= rtc_epoch_s < 2**32:
        raise ParameterError(f"--rtc-epoch must be seconds since 1970 within 0 .. {2**32 - 1}, not {rtc_epoch_s}")
    virtual = rig_choice(
        rig, rig_sets, {"--drive-port": drive_port, "--logger-port": logger_port}, Path(RIG_RECORD_NAME) if record else None
    )
    if virtual is None:
        return TrialRunner(
            functools.partial(robot_on_ports, drive_port, logger_port, params), params, window_s, rtc_epoch_s=rtc_epoch_s
        )
    landfish_settings(virtual)  # a bad name or value is refused before anything starts
    virtual = dataclasses.replace(virtual, record=None)  # each trial's own recording: TrialRunner names its file
    if ship_firmware:
        connect = ShippedVirtualBoards(virtual, params, ShippedFirmware.from_checkout())
    else:
        connect = functools.partial(robot_on_rig, virtual, params)
    return TrialRunner(connect, params, window_s, record, rtc_epoch_s)


def _wait_device_s(drive, seconds: float) -> None:
    """Wait seconds of the drive's own clock (emulated time on a virtual rig, which may run faster than the wall)."""
    start = int(drive.status()["t_ms"])
    deadline = drive.line.now() + 10 * seconds + 10
    while int(drive.status()["t_ms"]) - start < seconds * 1000:
        if drive.line.now() > deadline:
            raise TransportError(f"the drive's clock did not advance {seconds:g} s")
        drive.poll(0.05)


def predicted_edge_rate(spec: TrialSpec, params: Params) -> float:
    """The fastest wheel's 4x edges per second in this trial, as the model predicts it with the commanded gait."""
    gait = SinePhi(math.radians(spec.amp_deg), spec.freq_hz, spec.beta_rad, DEFAULT_RAMP_S)
    run = simulate(params, gait, spec.duration_s)
    return peak_edge_rate(params, run.t_s, run.u_m_s, run.theta_rad, run.phi_rad, run.x2_m, run.y2_m)


def wheel_speed_refusal(spec: TrialSpec, params: Params, decoder: str) -> str | None:
    """Why the logger's wheel decoder cannot count this trial (the model's wheel speed with EDGE_MARGIN), or None."""
    limit = WHEEL_DECODER_EDGES_PER_S.get(decoder)
    if limit is None:
        return None
    rate = predicted_edge_rate(spec, params)
    if rate * EDGE_MARGIN <= limit:
        return None
    return (
        f"the model puts the wheels at up to {rate:,.0f} edges/s, more than the {limit:,} per wheel "
        f"(with a {EDGE_MARGIN:g}x margin) the logger's {decoder} decoder counts: fit the LS7366R wheel counters "
        "(docs/wiring.md) or run a slower gait"
    )


def _failed(spec: TrialSpec, out_dir: Path, reasons: list[Reason], started: float, extra: dict | None = None) -> dict:
    result = {**spec.as_dict(), **(extra or {}), **status_fields(reasons), "wall_s": time.monotonic() - started}
    write_json(out_dir / TRIAL_JSON, result)
    return result


def check_trial_inputs(spec: TrialSpec, params: Params, window_s: tuple[float, float] | None = None) -> None:
    """Refuse, before anything is made or moved, what the boards or the analysis would refuse later: the gait's values
    against the drive's and the logger's ranges (their protocol specs), the rig constants against the logger's, and
    the steady window against the gait's length. ParameterError, one line."""
    values = {
        "amp_deg": spec.amp_deg,
        "freq_hz": spec.freq_hz,
        "beta_rad": spec.beta_rad,
        "wheel_counts_per_rev": params.wheel_counts_per_rev,
        "wheel_diameter_m": params.wheel_diameter,
        "track_width_m": params.track_width,
    }
    for board, board_spec in (("drive", SPEC), ("logger", LOGGER_SPEC)):
        for name, value in values.items():
            if name in board_spec.params:
                try:
                    board_spec.params[name].check(value)
                except ProtocolError as exc:
                    raise ParameterError(f"the {board} refuses {exc}") from None
    if window_s is not None:
        try:
            check_window(window_s, spec.duration_s, 1.0 / spec.freq_hz)
        except InputError as exc:
            raise ParameterError(f"--window: {exc} (the gait's --duration)") from None


def run_trial(
    spec: TrialSpec,
    out_dir: str | Path,
    connect: Connect,
    params: Params,
    progress: Progress | None = None,
    window_s: tuple[float, float] | None = None,
    rtc_epoch_s: int | None = None,
) -> dict:
    """Run one trial into out_dir (see the module docstring); returns what trial.json holds. rtc_epoch_s: what the
    logger's clock is set to (default: VIRTUAL_RTC_EPOCH_S on a virtual rig, this computer's clock on a real one)."""
    check_trial_inputs(spec, params, window_s)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    report = progress or (lambda stage, fraction: None)
    stage = "connecting"
    try:
        report(stage, 0.0)
        with connect() as boards:
            drive, logger = boards.drive, boards.logger
            stage = "checking the wheel decoder"
            refusal = wheel_speed_refusal(spec, params, logger.status()["wheels"])
            if refusal is not None:
                return _failed(spec, out_dir, [failure("wheel_speed_refused", f"{stage}: {refusal}")], started)
            stage = "setting up"
            report(stage, 0.0)
            # A virtual run takes nothing from the outside world: its clock starts at a fixed epoch.
            if rtc_epoch_s is None:
                rtc_epoch_s = VIRTUAL_RTC_EPOCH_S if boards.rig is not None else int(dt.datetime.now(dt.UTC).timestamp())
            logger.rtc(rtc_epoch_s)
            logger.set_all(
                [
                    ("amp_deg", spec.amp_deg),
                    ("freq_hz", spec.freq_hz),
                    ("beta_rad", spec.beta_rad),
                    ("wheel_counts_per_rev", params.wheel_counts_per_rev),
                    ("wheel_diameter_m", params.wheel_diameter),
                    ("track_width_m", params.track_width),
                ]
            )
            drive.set_all([("amp_deg", spec.amp_deg), ("freq_hz", spec.freq_hz), ("beta_rad", spec.beta_rad)])
            stage = "calibrating the drive"
            report(stage, 0.0)
            drive.calibrate()
            stage = "zeroing the joint"
            logger.zero()
            stage = "logging"
            started_log = logger.start(spec.trial_id)
            _wait_device_s(drive, STILL_S)
            stage = "running the gait"
            motor_limit = drive.run(
                spec.duration_s, telemetry_hz=0, progress=lambda fraction: report("running the gait", fraction)
            ).motor_limit
            _wait_device_s(drive, SETTLE_S)
            stage = "closing the log"
            closed = logger.stop()
            name = started_log["file"]
            stage = "downloading the log"
            entry = logger.entry(name)
            result = logger.download(
                name, out_dir, entry=entry, progress=lambda done, total: report("downloading the log", done / max(1, total))
            )
            truth = None
            if boards.rig is not None:
                boards.rig.stop()
                boards.rig.save_truth(out_dir / "truth.npz")
                truth = boards.rig.trajectory()
                # phi from the stops' middle, where a perfect calibration puts the joint's zero
                center = boards.rig.drive.true_center_deg
                truth["phi_rad"] = truth["phi_rad"] - math.radians(center)
                plant = boards.rig.drive.plant.params
                truth["stops_deg"] = (plant.stop_neg_deg - center, plant.stop_pos_deg - center)
                run_edges = list(boards.rig.run_edges)
                rig_seeds = boards.rig.settings.seeds()
    except (DriveError, LoggerError, TransportError) as exc:
        return _failed(spec, out_dir, [failure("rig_fault", f"{stage}: {exc}")], started)
    except ParameterError:
        raise
    except LandfishError as exc:
        return _failed(spec, out_dir, [failure("rig_fault", f"{stage}: {exc}")], started)
    report("analysing", 0.0)
    try:
        summary = analyse_trial_folder(
            spec,
            out_dir,
            result.path,
            params,
            window_s,
            truth,
            run_edges if truth is not None else None,
            closed.get("overruns"),
            motor_limit,
        )
    except LandfishError as exc:
        reasons = [failure("analysis_failed", f"analysing: {exc}")]
        with contextlib.suppress(LandfishError, OSError):
            reasons += log_checks(read_log(result.path), params, closed.get("overruns"))[0]
        return _failed(
            spec,
            out_dir,
            reasons,
            started,
            {"log": result.path.name, "log_crc32": f"{result.crc32:08x}" if result.crc32 else None},
        )
    truth_path = out_dir / "truth.npz"
    if truth is not None:
        with np.load(truth_path) as saved:
            truth_arrays = {name: saved[name] for name in saved.files}
    summary["digest"] = run_digest(result.path.read_bytes(), truth_arrays if truth is not None else None)
    if truth is not None:
        summary["rig_seeds"] = rig_seeds
    summary.update(
        {
            "log": result.path.name,
            "log_verified": result.verified,
            "log_samples": closed.get("samples"),
            "log_overruns": closed.get("overruns"),
            "download_bytes_per_s": result.bytes_per_s,
            "wall_s": time.monotonic() - started,
        }
    )
    write_json(out_dir / TRIAL_JSON, summary)
    report("done", 1.0)
    return summary


def analyse_trial_folder(
    spec: TrialSpec,
    out_dir: Path,
    log_path: Path,
    params: Params,
    window_s: tuple[float, float] | None = None,
    truth: dict | None = None,
    run_edges: list | None = None,
    logger_overruns: int | None = None,
    motor_limit: dict | None = None,
) -> dict:
    """Parse, export, analyse and draw one downloaded log; with a virtual rig's truth, compare with it; judge the
    data (host/trial_status.py: the status, its reasons, the wheels' facts), a motor-limited run against the
    amplitude the drive reported (motor_limit, DriveClient.motor_limit)."""
    from host import plots  # matplotlib: only a trial that draws its figures loads it

    window = tuple(window_s or DEFAULT_WINDOW_S)
    log = read_log(log_path)
    export(log, out_dir / "log.csv")
    data = trial_from_log(log_path)
    analysis = analyze_trial(data, params, window)
    payload = {**spec.as_dict(), "status": "ok", "reason": None, **analysis.as_dict(), "wheel_decoder": wheel_decoder_of(log)}
    if truth is not None:
        payload["truth"] = compare_with_truth(analysis, truth, run_edges or [], params, window)
    payload["motor_limit"] = motor_limit  # the drive's own report before the run
    reasons, payload["wheels"] = log_checks(log, params, logger_overruns)
    payload.update(status_fields(reasons + trial_status.record_checks(payload)))
    figures = plots.trial_figures(
        out_dir, analysis, params, title=f"trial {spec.trial_id}: {spec.amp_deg:g} deg at {spec.freq_hz:g} Hz"
    )
    payload["figures"] = [p.name for p in figures]
    return payload


def wheel_decoder_of(log) -> str:
    """The decoder that counted a log's wheels (the header's wheel_decoder; a log without it: the pin interrupt)."""
    number = log.header.cal.get("wheel_decoder", "0")
    try:
        return WHEEL_DECODERS[int(number)]
    except (ValueError, IndexError):
        raise LandfishError(f"the log's header names an unknown wheel decoder {number!r}") from None


def log_checks(log, params: Params, logger_overruns: int | None = None) -> tuple[list[Reason], dict]:
    """The log's doubts and its wheels' facts (host.trial_status.log_checks with the rig's wheel constants and the
    counting limit of the decoder the log names: none for the LS7366R counters)."""
    limit = WHEEL_DECODER_EDGES_PER_S[wheel_decoder_of(log)]
    reasons, facts = trial_status.log_checks(
        log,
        params.wheel_counts_per_rev,
        params.wheel_diameter,
        logger_overruns,
        max_counts_per_s=math.inf if limit is None else limit,
    )
    facts["decode_mode"] = wheel_decoder_of(log)
    return reasons, facts


def compare_with_truth(analysis, truth: dict, run_edges: list, params: Params, window_s) -> dict:
    """The plant's true steady-state velocity, phi and path, in the analysis's frame, and the analysis's errors."""
    rises = [t for t, level in run_edges if level == 1]
    if not rises:
        raise LandfishError("the virtual drive never raised the RUN line")
    t0 = rises[0]
    t = truth["t_s"] - t0
    keep = t >= 0
    t = t[keep]
    x, y, theta = truth["x_m"][keep], truth["y_m"][keep], truth["theta_rad"][keep]
    x2, y2, phi = truth["x2_m"][keep], truth["y2_m"][keep], truth["phi_rad"][keep]
    # Into the odometry's frame: the head at the origin heading along +x when the RUN line rises.
    c, s = math.cos(-theta[0]), math.sin(-theta[0])

    def frame(px, py):
        dx, dy = px - x[0], py - y[0]
        return c * dx - s * dy, s * dx + c * dy

    hx, hy = frame(x, y)
    tx, ty = frame(x2, y2)
    period = 1.0 / analysis.freq_hz
    det = detrend(t, hx, hy, tx, ty, window_s)
    steady = steady_state_velocity(det.t_s, det.x_m, period, (det.t_s[0], det.t_s[-1]))
    mask = window_mask(t, window_s)
    phi_fit = fit_phi(t[mask], phi[mask], analysis.freq_hz, fit_frequency=False)
    odo = analysis.odometry
    ox, oy = np.interp(t, odo.t_s, odo.x_m), np.interp(t, odo.t_s, odo.y_m)
    inside = t <= odo.t_s[-1]
    error = np.hypot(ox - hx, oy - hy)[inside]
    travelled = float(np.sum(np.hypot(np.diff(hx[inside]), np.diff(hy[inside]))))
    v_true = steady.v_ss_m_s
    margin = math.nan
    if "stops_deg" in truth and phi.size:  # the tail's nearest approach to either stop, from the RUN edge on
        lo, hi = truth["stops_deg"]
        phi_deg = np.degrees(phi)
        margin = float(min(hi - phi_deg.max(), phi_deg.min() - lo))
    return {
        "v_ss_m_s": v_true,
        "steady": steady.steady,
        "velocity_error": (analysis.steady.v_ss_m_s - v_true) / v_true if v_true else math.nan,
        "phi_amplitude_deg": math.degrees(phi_fit.amplitude_rad),
        "phi_offset_deg": math.degrees(phi_fit.offset_rad),
        "phi_amplitude_error_deg": math.degrees(analysis.phi.amplitude_rad - phi_fit.amplitude_rad),
        "stop_margin_deg": margin,
        "distance_m": travelled,
        "path_max_error_m": float(error.max()) if error.size else math.nan,
        "path_error_fraction": float(error.max()) / travelled if travelled > 0 else math.nan,
        "run_start_s": t0,
    }


def judge_again(folder: str | Path, record: dict, params: Params) -> dict:
    """A finished trial's record with its status set again by today's checks (host/trial_status.py) from the
    record's analysis and, when the folder still holds it, its log. A trial that failed before its analysis (a rig
    fault) keeps its status and reason; without its log, its old warnings stand as doubts. Returns the new record;
    writes nothing."""
    if record.get("status") == "failed" and "v_ss_m_s" not in record:
        reasons = [r for r in record.get("reasons") or [] if isinstance(r, dict)]
        return {**record, **status_fields(reasons or [failure("rig_fault", record.get("reason") or "failed")])}
    reasons: list = []
    log_name = record.get("log")
    if log_name and (Path(folder) / Path(str(log_name)).name).is_file():
        try:
            log = read_log(Path(folder) / Path(str(log_name)).name)
        except (LogFormatError, OSError) as exc:
            reasons.append(failure("log_unreadable", f"the log cannot be read again: {exc}"))
        else:
            found, record = log_checks(log, params, record.get("log_overruns")), dict(record)
            reasons += found[0]
            record["wheels"] = found[1]
    else:  # without the log its old warnings stand, as doubts
        reasons += [Reason("warning", trial_status.DOUBTFUL, str(w)) for w in record.get("warnings") or []]
    reasons += trial_status.record_checks(record)
    return {**record, **status_fields(reasons)}
