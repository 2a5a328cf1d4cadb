"""The paper's parameter study: one trial per (frequency, amplitude), each in its own folder, resumable.

A study folder holds study.json (the trials asked for, each one's status and timings, the sessions
that worked on it), study.csv (one row per trial, for spreadsheets and `landfish fit`) and one
folder per trial, named by its trial id, holding the trial runner's trial.json and figures. Every
JSON and CSV file is written to a temporary file and renamed into place, so an interrupted study
never loses or half-writes a finished trial. See docs/study.md.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import datetime
import fcntl
import math
import re
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from tqdm import tqdm

from hil_sim.errors import InputError, LandfishError
from hil_sim.model.sweep import PAPER_AMPS_DEG, PAPER_FREQS_HZ
from hil_sim.params import load_params
from hil_sim.workers import end_workers, worker_pool
from host import trial_status
from host.json_file import read_json, write_json
from host.study_cluster import connect, run_on_cluster
from host.tables import write_csv_rows
from host.trial import TrialSpec, judge_again
from host.trial_status import DOUBTFUL, FAILED, OK, Reason, failure, status_fields

STUDY_FORMAT = "landfish-study"
STUDY_VERSION = 1
STUDY_FILE = "study.json"
TABLE_FILE = "study.csv"
TRIAL_FILE = "trial.json"
LOCK_FILE = ".study.lock"
DEFAULT_DURATION_S = 45.0
SPEC_FIELDS = ("trial_id", "freq_hz", "amp_deg", "beta_rad", "duration_s")
TABLE_COLUMNS = (
    "trial_id",
    "freq_hz",
    "amp_deg",
    "status",
    "v_ss_m_s",
    "steady",
    "model_v_ss_m_s",
    "truth_v_ss_m_s",
    "phi_amplitude_deg",
    "amplitude_short",
    "elapsed_s",
    "reason",
    "reason_codes",
)
_SAFE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,23}")  # as TrialSpec takes them


class StudyMismatchError(InputError):
    """The study folder was started with other trials than the ones asked for now."""


class StudyBusyError(LandfishError):
    """Another process is working on the same study folder."""


RunTrial = Callable[[TrialSpec, Path], dict]  # run_trial(spec, folder) -> the trial.json record


def trial_id_for(freq_hz: float, amp_deg: float) -> str:
    """The folder name of a trial: 1.5 Hz, 25 deg -> 'f1.5_a25'."""
    return f"f{freq_hz:g}_a{amp_deg:g}"


def _now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def _same(a, b) -> bool:
    """Spec values equal after a JSON round trip (floats to a relative 1e-9)."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    except (TypeError, ValueError):
        return False


def spec_dict(spec) -> dict:
    """A spec's fields as JSON values."""
    return {
        "trial_id": spec.trial_id,
        "freq_hz": float(spec.freq_hz),
        "amp_deg": float(spec.amp_deg),
        "beta_rad": float(spec.beta_rad),
        "duration_s": float(spec.duration_s),
    }


def _spec_from_dict(fields: dict):
    return TrialSpec(
        freq_hz=float(fields["freq_hz"]),
        amp_deg=float(fields["amp_deg"]),
        beta_rad=float(fields.get("beta_rad", 0.0)),
        duration_s=float(fields["duration_s"]),
        trial_id=str(fields["trial_id"]),
    )


def _check_spec(freq_hz, amp_deg, beta_rad, duration_s, trial_id: str) -> None:
    """Refuse a trial the rig cannot run or a folder name that is not a plain name."""
    f, a, beta, d = float(freq_hz), float(amp_deg), float(beta_rad), float(duration_s)
    if not (math.isfinite(f) and f > 0):
        raise InputError(f"frequency must be > 0 Hz, not {f:g}")
    if not (math.isfinite(a) and 0 < a < 90):
        raise InputError(f"amplitude must be between 0 and 90 deg, not {a:g}")
    if not math.isfinite(beta):
        raise InputError(f"phase beta must be finite, not {beta}")
    if not (math.isfinite(d) and d > 0):
        raise InputError(f"trial duration must be > 0 s, not {d:g}")
    if not _SAFE_ID.fullmatch(trial_id):
        raise InputError(f"trial id '{trial_id}' is not a plain folder name (up to 24 letters, digits, '.', '_' or '-')")


def study_specs(
    freqs_hz: Sequence[float] = PAPER_FREQS_HZ,
    amps_deg: Sequence[float] = PAPER_AMPS_DEG,
    duration_s: float = DEFAULT_DURATION_S,
    beta_rad: float = 0.0,
) -> list:
    """Every (frequency, amplitude) trial, by frequency then amplitude; the defaults are the paper's 15.

    Raises InputError for an empty grid, a repeated value, or a value the rig cannot run.
    """
    freqs, amps = [float(f) for f in freqs_hz], [float(a) for a in amps_deg]
    if not freqs or not amps:
        raise InputError("empty grid: give at least one frequency and one amplitude")
    for name, values, unit in (("frequency", freqs, "Hz"), ("amplitude", amps, "deg")):
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise InputError(f"{name} {', '.join(f'{v:g}' for v in repeated)} {unit} given twice")
    for f in freqs:
        for a in amps:
            _check_spec(f, a, beta_rad, duration_s, trial_id_for(f, a))
    return [
        TrialSpec(freq_hz=f, amp_deg=a, beta_rad=float(beta_rad), duration_s=float(duration_s), trial_id=trial_id_for(f, a))
        for f in freqs
        for a in amps
    ]


def _with_ids(specs: Sequence) -> list:
    """The specs, each with its trial id filled in; refuses repeated ids."""
    out = [s if s.trial_id else dataclasses.replace(s, trial_id=trial_id_for(s.freq_hz, s.amp_deg)) for s in specs]
    if not out:
        raise InputError("a study needs at least one trial")
    ids = [s.trial_id for s in out]
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise InputError(f"trial id {', '.join(repeated)} given twice")
    for s in out:
        _check_spec(s.freq_hz, s.amp_deg, s.beta_rad, s.duration_s, s.trial_id)
    return out


# --- results ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrialOutcome:
    """One trial of a study: its spec, folder, trial.json contents ({} when it never ran) and timings."""

    spec: TrialSpec
    folder: Path
    record: dict
    elapsed_s: float | None = None
    kept: bool = False  # finished in an earlier session and not run again

    @property
    def status(self) -> str:
        """'ok', 'doubtful', 'failed', or 'pending' (never ran, or was interrupted)."""
        return self.record.get("status", "pending") if self.record else "pending"

    @property
    def reason(self) -> str | None:
        return self.record.get("reason") if self.record else None

    @property
    def reasons(self) -> list[dict]:
        """The machine-readable reasons of a doubtful or failed trial (host/trial_status.py)."""
        return [r for r in (self.record.get("reasons") or []) if isinstance(r, dict)] if self.record else []

    def table_row(self) -> dict:
        """The trial's study.csv row."""
        r = self.record
        phi = (r.get("phi") or {}).get("realized") or {}
        return {
            "trial_id": self.spec.trial_id,
            "freq_hz": float(self.spec.freq_hz),
            "amp_deg": float(self.spec.amp_deg),
            "status": self.status,
            "v_ss_m_s": number(r.get("v_ss_m_s")),
            "steady": bool(r.get("steady", False)),
            "model_v_ss_m_s": number((r.get("model") or {}).get("v_ss_m_s")),
            "truth_v_ss_m_s": number((r.get("truth") or {}).get("v_ss_m_s")),
            "phi_amplitude_deg": number(phi.get("amplitude_deg")),
            "amplitude_short": bool((r.get("phi") or {}).get("amplitude_short", False)),
            "elapsed_s": number(self.elapsed_s),
            "reason": self.reason or "",
            "reason_codes": " ".join(str(x.get("code")) for x in self.reasons),
        }


def number(value) -> float:
    """A JSON number, or NaN for null, missing or not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """The trials of a study folder, in the order they were asked for, and the study's record."""

    out_dir: Path
    trials: list[TrialOutcome]
    record: dict

    @property
    def ok(self) -> list[TrialOutcome]:
        return [t for t in self.trials if t.status == OK]

    @property
    def doubtful(self) -> list[TrialOutcome]:
        return [t for t in self.trials if t.status == DOUBTFUL]

    @property
    def failed(self) -> list[TrialOutcome]:
        return [t for t in self.trials if t.status == FAILED]

    @property
    def kept(self) -> list[TrialOutcome]:
        return [t for t in self.trials if t.kept]

    def as_dict(self) -> dict:
        """The summary `landfish study --json` prints (without the report's paths)."""

        def listed(trials):
            return [
                {"trial_id": t.spec.trial_id, "reason": t.reason, "codes": [r.get("code") for r in t.reasons]} for t in trials
            ]

        return {
            "out": str(self.out_dir),
            "study": str(self.out_dir / STUDY_FILE),
            "trials": len(self.trials),
            "ok": len(self.ok),
            "doubtful": len(self.doubtful),
            "failed": len(self.failed),
            "kept": len(self.kept),
            "ran": len(self.trials) - len(self.kept),
            "doubtful_trials": listed(self.doubtful),
            "failed_trials": listed(self.failed),
        }


# --- the study folder ---------------------------------------------------------------------------------------


def _grid_text(specs: Sequence[dict]) -> str:
    freqs = sorted({s["freq_hz"] for s in specs})
    amps = sorted({s["amp_deg"] for s in specs})
    durations = sorted({s["duration_s"] for s in specs})
    betas = sorted({s["beta_rad"] for s in specs})
    return (
        f"--freqs {' '.join(f'{f:g}' for f in freqs)} --amps-deg {' '.join(f'{a:g}' for a in amps)} "
        f"--duration {'/'.join(f'{d:g}' for d in durations)} --beta {'/'.join(f'{b:g}' for b in betas)}"
    )


def _mismatch(recorded: list[dict], asked: list[dict]) -> str | None:
    """Why the trials asked for are not the ones the study folder was started with (None: they are)."""
    by_id = {s["trial_id"]: s for s in recorded}
    if set(by_id) == {s["trial_id"] for s in asked} and all(
        all(_same(by_id[s["trial_id"]][k], s[k]) for k in SPEC_FIELDS) for s in asked
    ):
        return None
    return f"it was started with {_grid_text(recorded)}, not {_grid_text(asked)}"


def _study_record(out_dir: Path) -> dict | None:
    """study.json, None when there is none; InputError when it is there but unreadable."""
    path = out_dir / STUDY_FILE
    if not path.exists():
        return None
    record = read_json(path)
    if record is None or record.get("format") != STUDY_FORMAT or not isinstance(record.get("specs"), list):
        raise InputError(f"{path} is not a landfish study record; move it away or choose another --out")
    return record


def check_resume(out_dir: str | Path, specs: Sequence) -> dict | None:
    """The study record in out_dir, after checking it asks for the same trials (None: a new study).

    Raises StudyMismatchError when out_dir holds a study of other trials: a study is one grid at one
    duration and phase, so its heatmap compares like with like; use a new --out for another grid.
    """
    out_dir = Path(out_dir)
    record = _study_record(out_dir)
    if record is None:
        return None
    why = _mismatch(record["specs"], [spec_dict(s) for s in _with_ids(specs)])
    if why:
        raise StudyMismatchError(f"{out_dir} holds another study: {why}; resume with the same grid or choose a new --out")
    return record


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on the study folder (released when the process ends, however it ends)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / LOCK_FILE, "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StudyBusyError(f"another landfish study is running in {out_dir}") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _previous(folder: Path, spec) -> dict | None:
    """The trial.json a trial's folder holds from an earlier session, None when there is none or it is unreadable.

    Raises StudyMismatchError when it records another trial than spec (a folder copied in by hand).
    """
    record = read_json(folder / TRIAL_FILE)
    if record is None or record.get("status") not in trial_status.STATUSES:
        return None
    fields = spec_dict(spec)
    if not all(_same(record.get(k), fields[k]) for k in SPEC_FIELDS):
        raise StudyMismatchError(
            f"{folder / TRIAL_FILE} records another trial than {spec.trial_id} ({_grid_text([fields])}); move the folder away"
        )
    return record


def _malformed(out: dict, detail: str) -> dict:
    return dict(out, **status_fields([failure("runner_malformed", detail)]))


def _checked(result, spec) -> dict:
    """The runner's result with the spec's fields filled in and its status fields complete; a malformed one
    becomes a failed trial. A result the runner did not judge (no status_checks: not host.trial's) is judged
    here by host.trial_status.record_checks, so every study trial's status follows the same rules."""
    fields = spec_dict(spec)
    if not isinstance(result, dict):
        return _malformed(dict(fields), f"trial runner returned {type(result).__name__}, not a dict")
    out = dict(result)
    for key, value in fields.items():
        if key in out and not _same(out[key], value):
            return _malformed(out, f"trial runner reported {key} {out[key]!r} for {value!r}")
        out[key] = value
    status = out.get("status")
    if status not in trial_status.STATUSES:
        return _malformed(out, f"trial runner returned status {status!r}")
    if status != FAILED and not math.isfinite(number(out.get("v_ss_m_s"))):
        return _malformed(out, f"trial runner returned status {status} without a v_ss_m_s")
    reasons = [r for r in out.get("reasons") or [] if isinstance(r, dict) and r.get("severity") in (DOUBTFUL, FAILED)]
    if "status_checks" not in out and status != FAILED:
        reasons += [r.as_dict() for r in trial_status.record_checks(out)]
        reasons += [Reason("warning", DOUBTFUL, str(w)).as_dict() for w in out.get("warnings") or []]
    if trial_status.SEVERITY_ORDER[status] > trial_status.SEVERITY_ORDER[trial_status.status_of(reasons)]:
        # the runner said worse than its reasons do: its word stands, with its reason
        code = "trial_failed" if status == FAILED else "trial_doubtful"
        reasons.append(Reason(code, status, out.get("reason") or "trial runner gave no reason").as_dict())
    out.update(status_fields(reasons))
    return out


def _judged_again(folder: Path, record: dict, spec, params) -> dict:
    """A kept trial.json from before today's status checks, judged by them (host.trial.judge_again: its analysis
    and its log when the folder holds one)."""
    return _checked(judge_again(folder, record, params if params is not None else load_params()), spec)


def _result(out_dir: Path, specs: list, record: dict, kept: set[str]) -> StudyResult:
    trials = []
    for spec in specs:
        folder = out_dir / spec.trial_id
        entry = record.get("trials", {}).get(spec.trial_id, {})
        trial = read_json(folder / TRIAL_FILE) or {}
        trials.append(TrialOutcome(spec, folder, trial, entry.get("elapsed_s"), spec.trial_id in kept))
    return StudyResult(out_dir, trials, record)


def _write_table(result: StudyResult) -> None:
    write_csv_rows(result.out_dir / TABLE_FILE, TABLE_COLUMNS, ([t.table_row()[c] for c in TABLE_COLUMNS] for t in result.trials))


def load_study(out_dir: str | Path) -> StudyResult:
    """A study folder as it is on disk (every trial kept). Raises InputError when it holds no study."""
    out_dir = Path(out_dir)
    record = _study_record(out_dir)
    if record is None:
        raise InputError(f"no study at {out_dir} (a study folder holds {STUDY_FILE}; see `landfish study`)")
    specs = [_spec_from_dict(s) for s in record["specs"]]
    return _result(out_dir, specs, record, {s.trial_id for s in specs})


def _describe(outcome: dict) -> str:
    """One line: 'ok, v_ss ...', 'DOUBTFUL (codes), v_ss ...' (its reasons follow on lines of their own), or
    'FAILED: reason'."""
    status = outcome.get("status")
    if status in (OK, DOUBTFUL):
        codes = ", ".join(str(r.get("code")) for r in outcome.get("reasons") or [])
        text = ("ok" if status == OK else f"DOUBTFUL ({codes})") + f", v_ss {number(outcome.get('v_ss_m_s')):.4f} m/s"
        model = number((outcome.get("model") or {}).get("v_ss_m_s"))
        if math.isfinite(model) and model:
            text += f" (model {model:.4f}, {100 * (number(outcome.get('v_ss_m_s')) / model - 1):+.1f} %)"
        return text + ("" if outcome.get("steady", True) else ", NOT steady")
    return f"FAILED: {outcome.get('reason')}"


def _run_parallel(todo: list, out_dir: Path, run_trial: RunTrial, workers: int, begin, stopped, crashed, finish) -> None:
    """The trials of todo in a pool of worker processes, each outcome recorded as it comes (see run_study)."""
    # spawn: a fresh interpreter, no threads or open ports inherited; the workers end with this process
    with worker_pool(min(workers, len(todo)), "spawn") as pool:
        futures = {}
        for spec in todo:
            begin(spec, "queued")
            futures[pool.submit(_timed_trial, run_trial, spec, out_dir / spec.trial_id)] = spec
        done: set = set()
        try:
            for future in cf.as_completed(futures):
                spec = futures[future]
                done.add(spec.trial_id)
                try:
                    outcome, elapsed = future.result()
                    outcome = _checked(outcome, spec)
                except LandfishError as exc:
                    stopped(spec, str(exc))
                    raise
                except Exception as exc:
                    outcome, elapsed = crashed(spec, exc, "".join(traceback.format_exception(exc))), math.nan
                finish(spec, outcome, elapsed)
        except BaseException as exc:
            end_workers(pool)
            for spec in todo:
                if spec.trial_id not in done:
                    stopped(spec, str(exc) if isinstance(exc, LandfishError) else "interrupted")
            raise


def _timed_trial(run_trial: RunTrial, spec, folder: Path) -> tuple[dict, float]:
    """A trial and its wall time (run in a worker process when the study runs trials in parallel)."""
    start = time.monotonic()
    outcome = run_trial(spec, folder)
    return outcome, time.monotonic() - start


def run_study(
    specs: Sequence,
    out_dir: str | Path,
    run_trial: RunTrial,
    progress: bool | None = None,
    retry_failed: bool = True,
    *,
    rig: dict | None = None,
    params=None,
    log: Callable[[str], None] | None = None,
    workers: int = 1,
    retry_doubtful: bool = False,
    scheduler: str | None = None,
) -> StudyResult:
    """Run every trial of a study into out_dir, one folder per trial, resuming what an earlier session left.

    A trial whose folder already holds an ok or doubtful trial.json for the same spec is kept (a doubtful
    one runs again with retry_doubtful); a failed one runs again unless retry_failed is False. A kept
    trial.json judged by other status checks than today's (host/trial_status.py) is judged again first.
    A trial whose runner returns status "failed", or raises anything but a LandfishError, is recorded as
    failed (with its reasons, and the traceback for an exception) and the study goes on; a LandfishError
    (a user mistake) or an interrupt stops it, with every finished trial kept. rig (a description) and
    params (hil_sim.params.Params) are recorded in study.json. progress: a bar over the trials on stderr
    (None: only when stderr is a terminal); log(line) is told what happens to each trial. workers > 1
    runs that many trials at once, each in its own process (run_trial must then be picklable: a
    module-level function or an object, not a closure). scheduler, a dask.distributed address, runs them
    as tasks on that cluster instead (host/study_cluster.py: run_trial is sent to the workers, each trial
    runs in a worker's temporary folder and its files come back). Raises StudyMismatchError when out_dir
    holds a study of other trials.
    """
    out_dir = Path(out_dir)
    specs = _with_ids(specs)
    say = (lambda line: None) if log is None else log
    with contextlib.ExitStack() as stack:
        client = None
        if scheduler:  # before the folder is touched: an unreachable scheduler leaves nothing behind
            client = stack.enter_context(connect(scheduler))
        return _run_study(specs, out_dir, run_trial, progress, retry_failed, retry_doubtful, rig, params, say, workers, client)


def _run_study(
    specs, out_dir: Path, run_trial, progress, retry_failed, retry_doubtful, rig, params, say, workers, client
) -> StudyResult:
    """run_study's work, with the cluster's client when there is one."""
    with _locked(out_dir):
        record = check_resume(out_dir, specs) or {
            "format": STUDY_FORMAT,
            "version": STUDY_VERSION,
            "created_at": _now(),
            "specs": [spec_dict(s) for s in specs],
            "trials": {},
            "sessions": [],
        }
        session = {"started_at": _now(), "finished_at": None, "rig": rig, "ran": 0, "kept": 0}
        record["sessions"].append(session)
        if rig is not None:
            record["rig"] = rig
        if params is not None:
            record["params"] = params.as_dict()
        trials = record.setdefault("trials", {})
        kept: set[str] = set()

        def save() -> None:
            record["updated_at"] = _now()
            write_json(out_dir / STUDY_FILE, record)

        save()
        with tqdm(total=len(specs), unit="trial", desc="study", disable=None if progress is None else not progress) as bar:

            def tell(line: str) -> None:
                with tqdm.external_write_mode():
                    say(line)

            todo = []
            for spec in specs:
                folder = out_dir / spec.trial_id
                entry = trials.setdefault(spec.trial_id, {"status": "pending", "attempts": 0})
                previous = _previous(folder, spec)
                if previous is not None and previous.get("status_checks") != trial_status.CHECKS_VERSION:
                    previous = _judged_again(folder, previous, spec, params)
                    write_json(folder / TRIAL_FILE, previous)
                    tell(f"{spec.trial_id}: judged again by today's status checks: {previous['status']}")
                again = {OK: False, DOUBTFUL: retry_doubtful, FAILED: retry_failed}
                if previous is not None and not again[previous["status"]]:
                    kept.add(spec.trial_id)
                    entry["status"], entry["reason"] = previous["status"], previous.get("reason")
                    session["kept"] += 1
                    tell(f"{spec.trial_id}: kept from an earlier session ({_describe(previous)})")
                    bar.update(1)
                    continue
                if previous is not None:
                    tell(f"{spec.trial_id}: running again ({previous['status']} before: {previous.get('reason')})")
                todo.append(spec)

            def begin(spec, status: str = "running") -> None:
                (out_dir / spec.trial_id).mkdir(parents=True, exist_ok=True)
                entry = trials[spec.trial_id]
                entry.update(status=status, reason=None, started_at=_now(), attempts=entry.get("attempts", 0) + 1)
                save()

            def stopped(spec, reason: str, elapsed: float | None = None) -> None:
                trials[spec.trial_id].update(status="interrupted", reason=reason, elapsed_s=elapsed)
                save()

            def crashed(spec, exc: BaseException, trace: str) -> dict:
                return dict(
                    spec_dict(spec), traceback=trace, **status_fields([failure("runner_crashed", f"{type(exc).__name__}: {exc}")])
                )

            def finish(spec, outcome: dict, elapsed: float) -> None:
                write_json(out_dir / spec.trial_id / TRIAL_FILE, outcome)
                trials[spec.trial_id].update(
                    status=outcome["status"], reason=outcome.get("reason"), elapsed_s=elapsed, finished_at=_now()
                )
                session["ran"] += 1
                save()
                tell(f"{spec.trial_id}: {_describe(outcome)}" + (f" in {elapsed:.1f} s" if math.isfinite(elapsed) else ""))
                if outcome.get("status") != FAILED:
                    for reason in outcome.get("reasons") or []:
                        tell(f"{spec.trial_id}: {reason.get('severity')}: {reason.get('detail')} [{reason.get('code')}]")
                bar.update(1)
                _write_table(_result(out_dir, specs, record, kept))

            if client is not None and todo:
                run_on_cluster(todo, out_dir, run_trial, client, begin, stopped, crashed, finish, _checked)
            elif workers <= 1 or len(todo) <= 1:
                for spec in todo:
                    bar.set_postfix_str(spec.trial_id)
                    begin(spec)
                    start = time.monotonic()
                    try:
                        outcome = _checked(run_trial(spec, out_dir / spec.trial_id), spec)
                    except Exception as exc:
                        if isinstance(exc, LandfishError):
                            stopped(spec, str(exc), time.monotonic() - start)
                            raise
                        outcome = crashed(spec, exc, traceback.format_exc())
                    except BaseException:
                        stopped(spec, "interrupted", time.monotonic() - start)
                        raise
                    finish(spec, outcome, time.monotonic() - start)
            else:
                _run_parallel(todo, out_dir, run_trial, workers, begin, stopped, crashed, finish)
        session["finished_at"] = _now()
        save()
        result = _result(out_dir, specs, record, kept)
        _write_table(result)
    return result
