"""A trial's status: ok, doubtful or failed, with machine-readable reasons, from the plausibility of its data.

A trial is **ok** when it ran to its end and nothing in its log or its analysis casts doubt on the data;
**doubtful** when it ran to its end but something does (records lost, wheels faster than the logger
counts, a joint reading or a model run that does not fit the odometry); **failed** when the rig faulted,
the log could not be analysed, or the data are known to be wrong (a wheel rate no wheel can reach, most
of the records lost, the odometry far from the virtual plant's truth). The thresholds are below and in
docs/trial.md. What the drive did on purpose is not a doubt: a motor-limited trial (its `motor_limit`
field) is checked against the amplitude the drive said it would reach, and a tail that lags or swings
short is reported by the analysis, not here.

Each reason is {"code", "severity", "detail", "value", "limit"}; the status is the worst severity.
log_checks reads the parsed log (host/logs) generically: any wheel-error counter the logger records
(illegal quadrature transitions, counter overflows) in the encoder records, the parse report or the
header counts, whatever its exact name; record_checks reads trial.json's fields.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
from scipy.ndimage import median_filter

from host.logger_client import WHEEL_DECODER_EDGES_PER_S, WHEEL_DECODERS

OK, DOUBTFUL, FAILED = "ok", "doubtful", "failed"
STATUSES = (OK, DOUBTFUL, FAILED)
SEVERITY_ORDER = {OK: 0, DOUBTFUL: 1, FAILED: 2}
MARKS = {OK: "✓", DOUBTFUL: "?", FAILED: "✗"}
CHECKS_VERSION = 3  # trial.json's status_checks: which version of these checks set its status

LOGGER_MAX_EDGES_PER_S = WHEEL_DECODER_EDGES_PER_S["pcint_x4"]  # the pin-change decoder's, the default limit
WHEEL_MAX_PLAUSIBLE_M_S = 5.0  # no wheel of a landfish rolls this fast (the plant's top is 1.7 m/s)
RATE_SPAN_S = 0.02  # wheel rates over this span at least, so one odd time stamp cannot spike them
JUMP_FACTOR = 2.0  # a wheel's rate between two records above this times its local median ...
JUMP_MARGIN_M_S = 0.5  # ... and above that median plus this: its counts jumped (corrupt): failed
JUMP_HALF_WINDOW = 25  # records each side of the local median (a quarter second at 200 Hz)
RECORDS_LOST_FAIL_FRACTION = 0.05  # lost records above this share of the log: failed, not doubtful
WHEEL_ERROR_FAIL_FRACTION = 0.005  # counts the wheel errors may have cost, above this share of the counts: failed
WHEEL_ERROR_COUNTS = 2  # counts one illegal transition may have cost (4x decoding: a skipped state pair)
JOINT_ERROR_FRACTION = 0.01  # joint samples with a read error, above this share of the run: doubtful
PHI_AMPLITUDE_TOL_DEG = 3.0  # realized amplitude this far from the expected one (or 20 %, the larger) ...
PHI_AMPLITUDE_TOL_FRACTION = 0.2  # ... is doubtful: the joint's reading or the drive
PHI_OFFSET_MAX_DEG = 4.0  # realized phi's offset from the calibrated zero beyond this: doubtful
MODEL_SPEED_FACTOR = 3.0  # the measured-phi model's v_ss more than this factor off the odometry's: doubtful
MODEL_SPEED_MIN_M_S = 0.01  # below this both are "at rest" and their ratio means nothing
REAR_MISMATCH_FRACTION = 0.02  # rear wheel's path off the tail's (RMS) by this share of the distance: doubtful
TRUTH_DOUBT_FRACTION = 0.02  # virtual rig: odometry v_ss this far from the plant's truth: doubtful ...
TRUTH_FAIL_FRACTION = 0.10  # ... and this far: failed

WHEELS = ("fl", "fr", "r")
_WHEEL_ERROR_NAME = re.compile(r"illegal|overflow|invalid|err|bad|miss|skip", re.I)
_WHEEL_EVENT = re.compile(r"wheel|enc|quad|illegal|overflow", re.I)
_NOT_WHEEL = re.compile(r"joint|imu|accel|gyro|mag|read_err|card|rtc", re.I)
_DECODE_NAME = re.compile(r"decod", re.I)


@dataclasses.dataclass(frozen=True)
class Reason:
    """One finding about a trial: a stable code, its severity (doubtful or failed), one line for people, and the
    value and limit it compared when there are numbers."""

    code: str
    severity: str
    detail: str
    value: float | None = None
    limit: float | None = None

    def as_dict(self) -> dict:
        """trial.json's form."""
        return {"code": self.code, "severity": self.severity, "detail": self.detail, "value": self.value, "limit": self.limit}


def status_of(reasons) -> str:
    """The worst severity among reasons (dicts or Reason), ok when there are none."""
    worst = OK
    for reason in reasons:
        severity = reason["severity"] if isinstance(reason, dict) else reason.severity
        if SEVERITY_ORDER.get(severity, 2) > SEVERITY_ORDER[worst]:
            worst = severity if severity in SEVERITY_ORDER else FAILED
    return worst


def status_fields(reasons) -> dict:
    """What trial.json carries about its status: status, reason (the details on one line, None when ok),
    reasons (the dicts), warnings (the doubts' details, as the trial runner printed them before) and
    status_checks (this module's version)."""
    dicts = [r.as_dict() if isinstance(r, Reason) else dict(r) for r in reasons]
    status = status_of(dicts)
    return {
        "status": status,
        "reason": "; ".join(r["detail"] for r in dicts) or None,
        "reasons": dicts,
        "warnings": [r["detail"] for r in dicts if r["severity"] == DOUBTFUL],
        "status_checks": CHECKS_VERSION,
    }


def failure(code: str, detail: str) -> Reason:
    """A reason that fails the trial by itself (a rig fault, a log that cannot be analysed)."""
    return Reason(code, FAILED, detail)


# --- the log ------------------------------------------------------------------------------------------------


def _number(value) -> float | None:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def _peak_rate(t_s: np.ndarray, counts: np.ndarray, span_s: float = RATE_SPAN_S) -> float:
    """The highest |count rate| (counts/s) over any span of at least span_s between records."""
    if t_s.size < 2:
        return 0.0
    j = np.searchsorted(t_s, t_s + span_s)
    i = np.nonzero(j < t_s.size)[0]
    if i.size == 0:
        i, j = np.array([0]), np.array([t_s.size - 1])
    else:
        j = j[i]
    dt = t_s[j] - t_s[i]
    good = dt > 0
    if not np.any(good):
        return 0.0
    return float(np.max(np.abs(counts[j[good]] - counts[i[good]]) / dt[good]))


def count_jumps(t_s: np.ndarray, counts: np.ndarray, counts_per_m: float) -> tuple[int, float, float]:
    """Intervals between records where a wheel's rate leaps above its neighbours': (how many, the worst rate in
    counts/s, the local median rate there). A wheel's speed cannot double within a few milliseconds; corrupt counts
    (a decoder that lost track, a wrapped counter across lost records) do."""
    if t_s.size < 3:
        return 0, 0.0, 0.0
    dt = np.diff(t_s)
    good = dt > 0
    rate = np.where(good, np.abs(np.diff(counts)) / np.where(good, dt, 1.0), 0.0)
    median = median_filter(rate, size=2 * JUMP_HALF_WINDOW + 1, mode="nearest")
    limit = np.maximum(JUMP_FACTOR * median, median + JUMP_MARGIN_M_S * counts_per_m)
    bad = rate > limit
    if not np.any(bad):
        return 0, 0.0, 0.0
    worst = int(np.argmax(np.where(bad, rate / limit, 0.0)))
    return int(np.count_nonzero(bad)), float(rate[worst]), float(median[worst])


def _counter_total(values: np.ndarray) -> int:
    """Errors a per-record field holds: a counter's last value when it never decreases (counted since the log
    started), else the sum of per-record counts."""
    v = np.asarray(values, np.int64)
    if v.size == 0:
        return 0
    if np.all(np.diff(v) >= 0):
        return int(v[-1])
    return int(np.sum(np.abs(v)))


def wheel_error_counts(log) -> dict[str, int]:
    """Every wheel-error count the log carries, by where it was found ('enc.wheel_fl_illegal', 'report.x',
    'header.x', 'event.x'): encoder-record fields and flag bits, parse-report attributes and header numbers whose
    names say illegal, overflow, invalid, error, bad, missed or skipped and are not about the joint, the IMUs or
    the card; and error events whose code names a wheel, the encoders or quadrature (each counts its value, at
    least 1)."""
    found: dict[str, int] = {}
    enc = log.streams.get("enc")
    if enc is not None:
        for name, values in enc.raw.items():
            if name != "flags" and _WHEEL_ERROR_NAME.search(name) and not _NOT_WHEEL.search(name):
                found[f"enc.{name}"] = _counter_total(values)
        for name, values in enc.bits.items():
            if _WHEEL_ERROR_NAME.search(name) and not _NOT_WHEEL.search(name):
                found[f"enc.{name}"] = int(np.count_nonzero(values))
    report = getattr(log, "report", None)
    for name in list(getattr(report, "__dict__", {})):
        if (
            _WHEEL_ERROR_NAME.search(name)
            and ("wheel" in name or "illegal" in name or "overflow" in name)
            and not _NOT_WHEEL.search(name)
        ):
            value = getattr(report, name)
            if isinstance(value, dict):
                for key, sub in value.items():
                    if _number(sub) is not None:
                        found[f"report.{name}.{key}"] = int(_number(sub))
            elif _number(value) is not None and not isinstance(value, bool):
                found[f"report.{name}"] = int(_number(value))
    header = log.header
    for group in ("cal", "meta", "extra"):
        for key, text in (getattr(header, group, None) or {}).items():
            if _WHEEL_ERROR_NAME.search(key) and not _NOT_WHEEL.search(key) and _number(text) is not None:
                found[f"header.{key}"] = int(_number(text))
    for event in getattr(log, "events", None) or []:
        if event.kind == "error" and _WHEEL_EVENT.search(event.code) and not _NOT_WHEEL.search(event.code):
            found[f"event.{event.code}"] = found.get(f"event.{event.code}", 0) + max(1, int(event.value))
    return found


def decode_mode(log) -> str | None:
    """The wheel decode mode the log's header records: its wheel_decoder by name (host.logger_client.WHEEL_DECODERS),
    else any header entry whose name says decode, else None."""
    header = log.header
    number = _number((getattr(header, "cal", None) or {}).get("wheel_decoder"))
    if number is not None and number.is_integer() and 0 <= int(number) < len(WHEEL_DECODERS):
        return WHEEL_DECODERS[int(number)]
    for group in ("cal", "meta", "extra"):
        for key, text in (getattr(header, group, None) or {}).items():
            if _DECODE_NAME.search(key):
                return str(text).strip()
    return None


def _wheel_diameter_m(log, default_m: float) -> float:
    """The wheel diameter the log's header gives (cal wheel_diameter_um), else default_m."""
    um = _number(log.header.cal.get("wheel_diameter_um"))
    return um * 1e-6 if um else default_m


def wheel_facts(log, counts_per_rev: float, diameter_m: float) -> dict:
    """What the log says of its wheels: decode mode, counts per revolution in force, each wheel's peak count
    rate (counts/s) and speed (m/s), counts travelled, and the wheel errors found."""
    cpr = _number(log.header.cal.get("wheel_counts_per_rev")) or counts_per_rev
    diameter = _wheel_diameter_m(log, diameter_m)
    facts = {
        "decode_mode": decode_mode(log),
        "counts_per_rev": cpr,
        "peak_counts_per_s": {},
        "peak_speed_m_s": {},
        "counts_travelled": {},
        "count_jumps": {},
        "errors": wheel_error_counts(log),
    }
    per_m = cpr / (math.pi * diameter) if cpr and diameter else None
    facts["error_total"] = int(sum(facts["errors"].values()))
    enc = log.streams.get("enc")
    if enc is None or len(enc) < 2:
        return facts
    t = np.asarray(enc.si["t_s"], float)
    for w in WHEELS:
        name = f"wheel_{w}_counts"
        if name not in enc.raw:
            continue
        counts = np.asarray(enc.raw[name], np.int64)
        rate = _peak_rate(t, counts)
        facts["peak_counts_per_s"][w] = rate
        facts["peak_speed_m_s"][w] = rate / cpr * math.pi * diameter if cpr else math.nan
        facts["counts_travelled"][w] = int(np.sum(np.abs(np.diff(counts))))
        if per_m:
            jumps = count_jumps(t, counts, per_m)
            facts["count_jumps"][w] = {"n": jumps[0], "counts_per_s": jumps[1], "median_counts_per_s": jumps[2]}
    return facts


def log_checks(
    log, counts_per_rev: float, diameter_m: float, logger_overruns: int | None = None, max_counts_per_s: float | None = None
) -> tuple[list[Reason], dict]:
    """The log's doubts (records lost, wheels beyond the logger's counting, wheel errors, joint read errors) and
    its wheel facts. max_counts_per_s: the logger's counting limit per wheel (default: the header's
    wheel_max_counts_per_s, else LOGGER_MAX_EDGES_PER_S)."""
    reasons: list[Reason] = []
    report = log.report
    dropped = int(getattr(report, "dropped_records", 0) or 0)
    overruns = int(logger_overruns or 0)
    lost = max(dropped, overruns)
    if lost:
        stored = int(sum((getattr(report, "records", {}) or {}).values()))
        share = lost / max(1, stored + lost)
        severity = FAILED if share > RECORDS_LOST_FAIL_FRACTION else DOUBTFUL
        reasons.append(
            Reason(
                "records_lost",
                severity,
                f"the log is missing {lost:,} records ({100 * share:.1f} % of the log: the logger overran, or blocks were lost)",
                float(lost),
                RECORDS_LOST_FAIL_FRACTION,
            )
        )
    facts = wheel_facts(log, counts_per_rev, diameter_m)
    limit = max_counts_per_s or _number(log.header.cal.get("wheel_max_counts_per_s")) or LOGGER_MAX_EDGES_PER_S
    rates, speeds = facts["peak_counts_per_s"], facts["peak_speed_m_s"]
    if rates:
        fastest = max(rates, key=rates.get)
        rate, speed = rates[fastest], speeds[fastest]
        if math.isfinite(speed) and speed > WHEEL_MAX_PLAUSIBLE_M_S:
            reasons.append(
                Reason(
                    "wheel_rate_impossible",
                    FAILED,
                    f"wheel {fastest} counted {rate:,.0f} counts/s ({speed:.1f} m/s), faster than any "
                    f"landfish wheel rolls ({WHEEL_MAX_PLAUSIBLE_M_S:g} m/s): its counts are corrupt",
                    rate,
                    WHEEL_MAX_PLAUSIBLE_M_S,
                )
            )
        elif rate > limit:
            reasons.append(
                Reason(
                    "wheels_over_capacity",
                    DOUBTFUL,
                    f"the wheels reached {rate:,.0f} counts/s ({speed:.2f} m/s), above the {limit:,.0f} per "
                    "wheel the logger counts without loss: the odometry may fall short",
                    rate,
                    float(limit),
                )
            )
    jumped = {w: j for w, j in facts["count_jumps"].items() if j["n"]}
    if jumped:
        w = max(jumped, key=lambda k: jumped[k]["counts_per_s"])
        j, per_m = jumped[w], facts["counts_per_rev"] / (math.pi * _wheel_diameter_m(log, diameter_m))
        reasons.append(
            Reason(
                "wheel_count_jump",
                FAILED,
                f"wheel {w}'s counts leapt to {j['counts_per_s']:,.0f} counts/s "
                f"({j['counts_per_s'] / per_m:.2f} m/s) where its neighbours read "
                f"{j['median_counts_per_s'] / per_m:.2f} m/s ({sum(x['n'] for x in jumped.values())} such "
                f"intervals on {', '.join(sorted(jumped))}): its counts are corrupt",
                j["counts_per_s"],
                JUMP_FACTOR,
            )
        )
    errors = facts["error_total"]
    if errors:
        travelled = max(1, sum(facts["counts_travelled"].values()))
        share = WHEEL_ERROR_COUNTS * errors / travelled
        where = ", ".join(f"{k} {v:,}" for k, v in facts["errors"].items() if v)
        reasons.append(
            Reason(
                "wheel_errors",
                FAILED if share > WHEEL_ERROR_FAIL_FRACTION else DOUBTFUL,
                f"the wheels outran their decoding: {errors:,} errors ({where}), up to {100 * share:.2f} % of the counts",
                float(errors),
                WHEEL_ERROR_FAIL_FRACTION,
            )
        )
    enc = log.streams.get("enc")
    if enc is not None and len(enc):
        bad = np.zeros(len(enc), bool)
        for name in ("joint_err", "joint_magnet_bad"):
            if name in enc.bits:
                bad |= np.asarray(enc.bits[name], bool)
        running = np.asarray(enc.bits["run"], bool) if "run" in enc.bits else np.ones(len(enc), bool)
        share = float(np.count_nonzero(bad & running)) / max(1, int(np.count_nonzero(running)))
        if share > JOINT_ERROR_FRACTION:
            reasons.append(
                Reason(
                    "joint_read_errors",
                    DOUBTFUL,
                    f"{100 * share:.1f} % of the joint's samples during the gait had a read error or a "
                    "weak magnet: phi is doubtful",
                    share,
                    JOINT_ERROR_FRACTION,
                )
            )
    return reasons, facts


# --- the analysis -------------------------------------------------------------------------------------------


def expected_amplitude_deg(record: dict) -> float | None:
    """The amplitude the tail should reach: the drive's announced reach when it is motor-limited, else the
    commanded amplitude."""
    limit = record.get("motor_limit")
    if isinstance(limit, dict) and limit.get("limited") and _number(limit.get("reach_amp_deg")) is not None:
        return _number(limit["reach_amp_deg"])
    phi = record.get("phi") or {}
    return _number(phi.get("commanded_amp_deg", record.get("amp_deg")))


def record_checks(record: dict) -> list[Reason]:
    """The analysis's doubts from trial.json's fields: the realized phi against what the drive was to do, the
    measured-phi model against the odometry, the rear wheel against the front wheels and the joint, and
    (virtual) the odometry against the plant's truth."""
    reasons: list[Reason] = []
    phi = record.get("phi") or {}
    realized = phi.get("realized") or {}
    amp, expected = _number(realized.get("amplitude_deg")), expected_amplitude_deg(record)
    if amp is not None and expected:
        tolerance = max(PHI_AMPLITUDE_TOL_DEG, PHI_AMPLITUDE_TOL_FRACTION * expected)
        if abs(amp - expected) > tolerance:
            reasons.append(
                Reason(
                    "phi_amplitude_implausible",
                    DOUBTFUL,
                    f"the joint read an amplitude of {amp:.1f} deg where the drive was to reach "
                    f"{expected:.1f} deg (more than {tolerance:.1f} deg off): the joint's reading or the "
                    "drive",
                    amp - expected,
                    tolerance,
                )
            )
    offset = _number(realized.get("offset_deg"))
    if offset is not None and abs(offset) > PHI_OFFSET_MAX_DEG:
        reasons.append(
            Reason(
                "phi_offset_implausible",
                DOUBTFUL,
                f"the realized phi is centred {offset:+.1f} deg from the calibrated zero (more than "
                f"{PHI_OFFSET_MAX_DEG:g}): the joint's zero or its reading",
                offset,
                PHI_OFFSET_MAX_DEG,
            )
        )
    v = _number(record.get("v_ss_m_s"))
    model = _number(((record.get("model") or {}).get("measured_phi") or {}).get("v_ss_m_s"))
    if v is not None and model is not None and max(abs(v), abs(model)) > MODEL_SPEED_MIN_M_S:
        ratio = model / v if v else math.inf
        if not (1 / MODEL_SPEED_FACTOR <= ratio <= MODEL_SPEED_FACTOR):
            reasons.append(
                Reason(
                    "model_speed_implausible",
                    DOUBTFUL,
                    f"the model driven by the measured phi gives {model:.3f} m/s against the odometry's "
                    f"{v:.3f} m/s (more than {MODEL_SPEED_FACTOR:g} x apart): phi or the odometry is wrong",
                    ratio if math.isfinite(ratio) else None,
                    MODEL_SPEED_FACTOR,
                )
            )
    mismatch, distance = _number(record.get("rear_wheel_mismatch_m")), _number(record.get("distance_m"))
    if mismatch is not None and distance and mismatch > REAR_MISMATCH_FRACTION * distance:
        reasons.append(
            Reason(
                "rear_wheel_disagrees",
                DOUBTFUL,
                f"the rear wheel's path is {1000 * mismatch:.0f} mm (RMS) off the tail's over "
                f"{distance:.2f} m: a wheel slipped or lost counts",
                mismatch / distance,
                REAR_MISMATCH_FRACTION,
            )
        )
    truth = record.get("truth") or {}
    error, v_true = _number(truth.get("velocity_error")), _number(truth.get("v_ss_m_s"))
    if error is None and v is not None and v_true:
        error = v / v_true - 1
    if error is not None and abs(error) > TRUTH_DOUBT_FRACTION:
        reasons.append(
            Reason(
                "odometry_off_truth",
                FAILED if abs(error) > TRUTH_FAIL_FRACTION else DOUBTFUL,
                f"the odometry's v_ss is {100 * error:+.1f} % from the virtual plant's truth "
                f"({v_true if v_true is not None else math.nan:.3f} m/s)",
                error,
                TRUTH_DOUBT_FRACTION,
            )
        )
    return reasons
