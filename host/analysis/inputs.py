"""A trial's data from a native log (host/logs) or from a CSV of another rig, as TrialData.

CSV columns: t (s), wheel_fl, wheel_fr (counts), joint (rad), and optionally wheel_rear (counts).
A native log's times start at the drive's first RUN edge when the log has one (the start of
motion), else at its first sample; its commanded amplitude, frequency and phase come from the
header's trial metadata. Its IMU streams (imu_head, imu_tail), when present, give each body's specific force
and rate (the records with new accelerometer/gyroscope data and no read error), on the same clock; the encoder
samples before the RUN edge give the wheels' counts before the start of motion.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError
from host.analysis.imu import ImuSamples
from host.analysis.trial import TrialData
from host.logs import LogFormatError, read_log

CSV_COLUMNS = ("t", "wheel_fl", "wheel_fr", "joint")
IMU_STREAMS = {"head": "imu_head", "tail": "imu_tail"}
ACCEL_FIELDS = ("accel_x_m_s2", "accel_y_m_s2", "accel_z_m_s2")
GYRO_FIELDS = ("gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s")


def _is_native_log(path: Path) -> bool:
    with open(path, "rb") as handle:
        return handle.read(4) == b"LFLG"


def trial_from_csv(path: Path) -> TrialData:
    """TrialData from a CSV; InputError naming what is wrong."""
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            names = reader.fieldnames or []
            missing = [c for c in CSV_COLUMNS if c not in names]
            if missing:
                raise InputError(f"{path}: the CSV needs columns {', '.join(CSV_COLUMNS)} (missing {', '.join(missing)})")
            rows = list(reader)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a readable CSV ({exc})") from None
    columns = {name: np.empty(len(rows)) for name in names if name}
    for number, row in enumerate(rows, start=2):  # line 1 is the header
        for name, column in columns.items():
            try:
                value = float(row[name])
            except (TypeError, ValueError):
                raise InputError(f"{path}: line {number}: {name} '{row[name]}' is not a number") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: line {number}: {name} is {row[name]}; every value must be finite")
            column[number - 2] = value
    if len(rows) < 2:
        raise InputError(f"{path}: the CSV needs at least two rows of samples")
    steps = np.diff(columns["t"])
    if not np.all(steps > 0):
        bad = int(np.argmax(steps <= 0)) + 3
        raise InputError(
            f"{path}: line {bad}: t must increase from row to row (it goes from "
            f"{columns['t'][bad - 3]:g} to {columns['t'][bad - 2]:g} s)"
        )
    rear = columns.get("wheel_rear")
    return TrialData(columns["t"], columns["wheel_fl"], columns["wheel_fr"], columns["joint"], rear)


def trial_from_log(path: Path) -> TrialData:
    """TrialData from a native log: the enc stream's counts and joint angle, the header's metadata."""
    log = read_log(path)
    if "enc" not in log.streams:
        raise InputError(f"{path}: the log holds no encoder samples")
    enc = log["enc"]
    t = np.asarray(enc.si["t_s"], float)
    starts = [e.t_s for e in log.events if e.kind == "run_edge" and e.value == 1]
    t0 = starts[0] if starts else t[0]
    keep = t >= t0
    header = log.header
    imus = {body: _imu_samples(log, stream, t0) for body, stream in IMU_STREAMS.items()}
    pre_t = pre_counts = None
    # Counts as the wheel rolls forward: an encoder mounted the other way round has cal wheel_<w>_sign=-1.
    counts = {w: _wheel_sign(header, w) * np.asarray(enc.raw[f"wheel_{w}_counts"], np.int64) for w in ("fl", "fr", "r")}
    if starts:  # the wheels before the start of motion, for finding the IMUs' still period
        pre_t = t[~keep] - t0
        pre_counts = np.column_stack([counts[w][~keep] for w in ("fl", "fr", "r")])
    return TrialData(
        t[keep] - t0,
        counts["fl"][keep],
        counts["fr"][keep],
        np.asarray(enc.si["phi_rad"], float)[keep],
        counts["r"][keep],
        getattr(header, "amp_deg", None),
        getattr(header, "freq_hz", None),
        getattr(header, "beta_rad", None) or 0.0,
        head_imu=imus["head"],
        tail_imu=imus["tail"],
        pre_motion_t_s=pre_t,
        pre_motion_wheel_counts=pre_counts,
    )


def _wheel_sign(header, wheel: str) -> int:
    """The header's cal wheel_<wheel>_sign (1 when absent); InputError unless it is 1 or -1."""
    text = header.cal.get(f"wheel_{wheel}_sign", "1")
    try:
        sign = int(float(text))
    except ValueError:
        sign = 0
    if sign not in (1, -1):
        raise InputError(f"the log's cal wheel_{wheel}_sign must be 1 or -1, not {text!r}")
    return sign


def _imu_samples(log, stream: str, t0: float) -> ImuSamples | None:
    """One IMU stream as ImuSamples on the trial's clock (None when the log lacks it or its fields)."""
    if stream not in log.streams:
        return None
    s = log[stream]
    if not all(name in s.si for name in ("t_s", *ACCEL_FIELDS, *GYRO_FIELDS)):
        return None
    accel = np.column_stack([np.asarray(s.si[f], float) for f in ACCEL_FIELDS])
    gyro = np.column_stack([np.asarray(s.si[f], float) for f in GYRO_FIELDS])
    t = np.asarray(s.si["t_s"], float)
    keep = np.isfinite(t) & np.all(np.isfinite(accel), axis=1) & np.all(np.isfinite(gyro), axis=1)
    if "xg_new" in s.bits:
        keep &= s.bits["xg_new"]
    if "read_err" in s.bits:
        keep &= ~s.bits["read_err"]
    cal = log.header.cal
    return ImuSamples(
        t[keep] - t0,
        accel[keep],
        gyro[keep],
        _cal(cal, "accel_lsb_mg") * 9.80665e-3,
        math.radians(_cal(cal, "gyro_lsb_mdps") * 1e-3),
    )


def _cal(cal: dict, name: str) -> float:
    """A calibration constant from the header (0 when absent or not a number)."""
    try:
        value = float(cal.get(name, 0.0))
    except (TypeError, ValueError):
        return 0.0
    return value if math.isfinite(value) else 0.0


def load_trial(path: str | Path) -> TrialData:
    """TrialData from a native log or a CSV; InputError (one line) for a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such file: {path}")
    try:
        return trial_from_log(path) if _is_native_log(path) else trial_from_csv(path)
    except LogFormatError as exc:
        raise InputError(f"{path}: {exc}") from None
