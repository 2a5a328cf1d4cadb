"""A study's report: report.md and a self-contained report.html with the trial table, the Fig. 7 heatmaps
(model and trials side by side) and each trial's figures, referenced by relative path."""

from __future__ import annotations

import dataclasses
import datetime
import html
import math
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError
from hil_sim.model.steady_state import DEFAULT_WINDOW_S
from hil_sim.model.sweep import SweepSpec, run_trial, validate_grid
from hil_sim.params import Params, load_params
from host.analysis.trial import DEFAULT_RAMP_S
from host.study import StudyResult, TrialOutcome, load_study, number
from host.tables import atomic_output
from host.trial_status import MARKS

REPORT_MD = "report.md"
REPORT_HTML = "report.html"
HEATMAPS_PNG = "heatmaps.png"
IMAGE_SUFFIXES = (".png", ".svg", ".jpg", ".jpeg", ".gif", ".webp")
LOSS_NAMES = ("mu_k", "c1", "c2", "Cd1", "Cd2", "k1")
PENDING_MARK = "…"
# trial.json fields the table shows when some trial has them, first found wins (other rigs and versions name them so)
DECODE_FIELDS = ("wheels.decode_mode", "wheel_decoder", "decode_mode", "wheel_decode")
STOP_MARGIN_FIELDS = ("stop_margin_deg", "phi.stop_margin_deg", "motor_limit.stop_margin_deg", "truth.stop_margin_deg")


@dataclasses.dataclass(frozen=True)
class ModelGrid:
    """The model's steady-state velocity on the study's grid, shaped (n_amps, n_freqs); NaN where it could not run."""

    freqs_hz: np.ndarray
    amps_deg: np.ndarray
    v_ss_m_s: np.ndarray
    steady: np.ndarray
    window_s: tuple[float, float]
    ramp_s: float
    problem: str | None  # why some cells are empty


@dataclasses.dataclass(frozen=True)
class Report:
    """The files write_report wrote."""

    markdown: Path
    html: Path
    heatmaps: Path | None


def _grid_axes(study: StudyResult) -> tuple[np.ndarray, np.ndarray]:
    freqs = np.unique([float(t.spec.freq_hz) for t in study.trials])
    amps = np.unique([float(t.spec.amp_deg) for t in study.trials])
    return freqs, amps


def _cell(freqs: np.ndarray, amps: np.ndarray, trial: TrialOutcome) -> tuple[int, int]:
    return int(np.searchsorted(amps, float(trial.spec.amp_deg))), int(np.searchsorted(freqs, float(trial.spec.freq_hz)))


def trial_window_s(study: StudyResult) -> tuple[float, float]:
    """The steady-state window the trials were analysed with (their trial.json's window_s), else the default."""
    for trial in study.ok:
        window = trial.record.get("window_s")
        if isinstance(window, list) and len(window) == 2:
            return float(window[0]), float(window[1])
    return DEFAULT_WINDOW_S


def model_grid(
    study: StudyResult, params: Params, window_s: tuple[float, float] | None = None, ramp_s: float | None = None
) -> ModelGrid:
    """The model run like every trial of the study (its frequency, amplitude, phase and duration, the drive's
    amplitude ramp, the trials' window), over the study's whole frequency x amplitude grid."""
    window = trial_window_s(study) if window_s is None else window_s
    ramp = DEFAULT_RAMP_S if ramp_s is None else ramp_s
    freqs, amps = _grid_axes(study)
    v, steady = np.full((len(amps), len(freqs)), np.nan), np.zeros((len(amps), len(freqs)), bool)
    first = study.trials[0].spec
    specs = {(float(t.spec.freq_hz), float(t.spec.amp_deg)): t.spec for t in study.trials}
    problem = None
    for j, a in enumerate(amps):
        for i, f in enumerate(freqs):
            spec = specs.get((float(f), float(a)), first)
            sweep = SweepSpec(params, float(spec.duration_s), window, float(spec.beta_rad), ramp)
            try:
                validate_grid(sweep, [float(f)], [float(a)])
                row = run_trial(sweep, float(f), float(a))
            except InputError as exc:
                problem = problem or str(exc)
                continue
            v[j, i], steady[j, i] = row.v_ss_m_s, row.steady
    return ModelGrid(freqs, amps, v, steady, (float(window[0]), float(window[1])), float(ramp), problem)


def trial_grid(study: StudyResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trials' odometry v_ss, steady flags and cell notes ('failed', 'not run', 'phi short', ...), shaped like the
    model grid."""
    freqs, amps = _grid_axes(study)
    v, steady = np.full((len(amps), len(freqs)), np.nan), np.zeros((len(amps), len(freqs)), bool)
    notes = np.full(v.shape, "", dtype=object)
    for trial in study.trials:
        j, i = _cell(freqs, amps, trial)
        if trial.status in ("ok", "doubtful"):
            v[j, i], steady[j, i] = number(trial.record.get("v_ss_m_s")), bool(trial.record.get("steady", False))
            phi = trial.record.get("phi") or {}
            marks = [
                "phi short" if phi.get("amplitude_short") else "phi over" if phi.get("amplitude_over") else "",
                "doubtful" if trial.status == "doubtful" else "",
            ]
            notes[j, i] = "\n".join(m for m in marks if m)
        else:
            notes[j, i] = "failed" if trial.status == "failed" else "not run"
    return v, steady, notes


# --- the table ----------------------------------------------------------------------------------------------


def _fmt(value: float, spec: str = ".4f", suffix: str = "") -> str:
    return f"{value:{spec}}{suffix}" if math.isfinite(value) else "–"


def _model_v(record: dict, name: str | None) -> float:
    model = record.get("model") or {}
    if name is None:
        return number(model.get("v_ss_m_s"))
    return number((model.get(name) or {}).get("v_ss_m_s"))


def velocity_error(record: dict) -> float:
    """The trial's v_ss over the model's (commanded sine) minus 1; NaN without both."""
    run = (record.get("model") or {}).get("commanded") or {}
    if "velocity_error" in run:
        return number(run["velocity_error"])
    v, model = number(record.get("v_ss_m_s")), _model_v(record, None)
    return v / model - 1 if math.isfinite(v) and math.isfinite(model) and model else math.nan


def field(record: dict, path: str):
    """A trial.json value by a dotted path ('wheels.decode_mode'); None when any step is missing."""
    value = record
    for key in path.split("."):
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def first_field(record: dict, paths) -> object:
    """The first of paths that the record has (not None)."""
    for path in paths:
        value = field(record, path)
        if value is not None:
            return value
    return None


def status_text(status: str) -> str:
    """The status column's cell: a word and a mark ('ok ✓', 'doubtful ?', 'failed ✗', 'not run …')."""
    if status in MARKS:
        return f"{status} {MARKS[status]}"
    return f"not run {PENDING_MARK}"


def _motor_limit_text(record: dict) -> str:
    limit = record.get("motor_limit")
    if not isinstance(limit, dict):
        return "–"
    if not limit.get("limited"):
        return "no"
    reach = number(limit.get("reach_amp_deg"))
    return f"limited, reaches {reach:.1f}" if math.isfinite(reach) else "limited"


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the trial table, as text cells, and the trial's status details (listed under the table)."""

    trial_id: str
    cells: list[str]
    status: str
    reason: str
    reasons: list[dict] = dataclasses.field(default_factory=list)


def table(study: StudyResult) -> tuple[list[str], list[Row]]:
    """The trial table's header and rows; truth columns only when some trial has a truth (a virtual rig), decode
    mode, nearest approach to a stop and motor limit only when some trial.json has them. The last cell is the
    short status (status_text); the reasons go under the table."""
    records = [t.record for t in study.trials]
    with_truth = any("truth" in r for r in records)
    with_decode = any(first_field(r, DECODE_FIELDS) is not None for r in records)
    with_stop = any(math.isfinite(number(first_field(r, STOP_MARGIN_FIELDS))) for r in records)
    with_limit = any(isinstance(r.get("motor_limit"), dict) for r in records)
    header = ["trial", "f (Hz)", "A (deg)", "v_ss odometry (m/s)", "model, commanded (m/s)", "model, measured φ (m/s)"]
    if with_truth:
        header += ["truth (m/s)", "odometry vs truth"]
    header += ["odometry vs model", "φ realized / commanded (deg)", "φ offset (deg)"]
    if with_stop:
        header.append("nearest stop (deg)")
    if with_limit:
        header.append("motor limit")
    if with_decode:
        header.append("wheel decode")
    header += ["steady", "status"]
    rows = []
    for trial in study.trials:
        r = trial.record
        v = number(r.get("v_ss_m_s"))
        phi = r.get("phi") or {}
        realized = phi.get("realized") or {}
        commanded = number(phi.get("commanded_amp_deg", trial.spec.amp_deg))
        amp = number(realized.get("amplitude_deg"))
        phi_text = f"{_fmt(amp, '.1f')} / {_fmt(commanded, 'g')}" if math.isfinite(amp) else "–"
        if phi.get("amplitude_short"):
            phi_text += " (short)"
        elif phi.get("amplitude_over"):
            phi_text += " (over)"
        cells = [
            trial.spec.trial_id,
            f"{trial.spec.freq_hz:g}",
            f"{trial.spec.amp_deg:g}",
            _fmt(v),
            _fmt(_model_v(r, "commanded") if "commanded" in (r.get("model") or {}) else _model_v(r, None)),
            _fmt(_model_v(r, "measured_phi")),
        ]
        if with_truth:
            truth = number((r.get("truth") or {}).get("v_ss_m_s"))
            cells += [_fmt(truth), _fmt(100 * (v / truth - 1), "+.2f", " %") if truth else "–"]
        cells += [_fmt(100 * velocity_error(r), "+.1f", " %"), phi_text, _fmt(number(realized.get("offset_deg")), "+.1f")]
        if with_stop:
            cells.append(_fmt(number(first_field(r, STOP_MARGIN_FIELDS)), ".1f"))
        if with_limit:
            cells.append(_motor_limit_text(r))
        if with_decode:
            decode = first_field(r, DECODE_FIELDS)
            cells.append("–" if decode is None else str(decode))
        steady = "–" if trial.status not in ("ok", "doubtful") else ("yes" if r.get("steady") else "no")
        cells += [steady, status_text(trial.status)]
        reasons = trial.reasons or ([{"code": "", "severity": trial.status, "detail": trial.reason}] if trial.reason else [])
        rows.append(Row(trial.spec.trial_id, cells, trial.status, trial.reason or "", reasons))
    return header, rows


DIGEST_NOTE = "sha256 of each trial's log and truth: on the virtual rig, the same inputs give the same digest"


def run_digests(study) -> list[tuple[str, str]]:
    """(trial id, digest) of every trial whose trial.json carries a run digest, in the study's order."""
    return [(t.spec.trial_id, str(t.record["digest"])) for t in study.trials if t.record and t.record.get("digest")]


def status_details(rows: list[Row]) -> list[tuple[Row, dict]]:
    """The reasons to list under the table: (row, reason) for every doubtful or failed trial's reasons."""
    return [(row, reason) for row in rows for reason in row.reasons]


def _reason_text(reason: dict) -> str:
    code = reason.get("code")
    return f"{reason.get('severity')}: {reason.get('detail')}" + (f" [{code}]" if code else "")


# --- the page -----------------------------------------------------------------------------------------------


def _figures(study: StudyResult, trial: TrialOutcome) -> list[str]:
    """The trial's figures that exist, as paths relative to the study folder."""
    names = trial.record.get("figures") or []
    found = []
    for name in names:
        path = trial.folder / Path(str(name)).name
        if path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
            found.append(path.relative_to(study.out_dir).as_posix())
    return found


def _rig_text(rig) -> str:
    """'virtual (the emulated landfish)', or the real robot's ports, from study.json's rig."""
    if not isinstance(rig, dict) or not rig:
        return str(rig) if rig else "not recorded"
    if rig.get("rig"):
        sets = rig.get("rig_sets") or []
        return f"{rig['rig']} (the emulated landfish" + (f"; {', '.join(map(str, sets))})" if sets else ")")
    ports = [f"{name.split('_')[0]} on {rig[name]}" for name in ("drive_port", "logger_port") if rig.get(name)]
    return "the robot: " + ", ".join(ports) if ports else "not recorded"


def _when(iso) -> str:
    """An ISO time from study.json as 'YYYY-MM-DD HH:MM'."""
    try:
        return datetime.datetime.fromisoformat(str(iso)).strftime("%Y-%m-%d %H:%M")
    except ValueError:
        return str(iso)


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def _span(values: list[float], unit: str) -> str:
    values = sorted(set(values))
    return ", ".join(f"{v:g}" for v in values) + f" {unit}"


def _header(study: StudyResult, params: Params, grid: ModelGrid) -> list[tuple[str, str]]:
    """The report's header as (label, text) pairs."""
    rec, trials = study.record, study.trials
    sessions = rec.get("sessions") or []
    n_fail, n_doubt = len(study.failed), len(study.doubtful)
    n_pending = len(trials) - len(study.ok) - n_fail - n_doubt
    counts = f"{len(trials)}: {len(study.ok)} ok, {n_doubt} doubtful, {n_fail} failed" + (
        f", {n_pending} not run" if n_pending else ""
    )
    run_s = sum(number(t.elapsed_s) for t in trials if math.isfinite(number(t.elapsed_s)))
    errors = [abs(velocity_error(t.record)) for t in study.ok if math.isfinite(velocity_error(t.record))]
    losses = ", ".join(f"{n} {getattr(params, n):g}" for n in LOSS_NAMES)
    out = [
        ("Study", str(study.out_dir)),
        (
            "When",
            f"started {_when(rec.get('created_at'))}, last updated {_when(rec.get('updated_at'))} "
            f"({len(sessions)} session{'s' if len(sessions) != 1 else ''}, {_duration(run_s)} of trials)",
        ),
        ("Rig", _rig_text(rec.get("rig"))),
        ("Trials", counts),
        (
            "Grid",
            f"{_span([float(t.spec.freq_hz) for t in trials], 'Hz')} x {_span([float(t.spec.amp_deg) for t in trials], 'deg')}",
        ),
        (
            "Each trial",
            f"{_span([float(t.spec.duration_s) for t in trials], 's')}, phase beta "
            f"{_span([float(t.spec.beta_rad) for t in trials], 'rad')}, steady-state window "
            f"{grid.window_s[0]:g} to {grid.window_s[1]:g} s",
        ),
        ("Model losses", losses),
        (
            "Agreement",
            (
                f"mean |trial / model - 1| {100 * sum(errors) / len(errors):.1f} % over {len(errors)} ok trials"
                if errors
                else "no ok trial with a model run"
            )
            + (f" (the {n_doubt + n_fail} doubtful or failed left out)" if n_doubt + n_fail else ""),
        ),
    ]
    return out


def _caption(grid: ModelGrid) -> str:
    text = (
        "Steady-state forward velocity against the commanded tail frequency and amplitude, on one colour "
        f"scale. a) the model at the rig's parameters (form (a), phi imposed, {grid.ramp_s:g} s amplitude ramp, "
        f"window {grid.window_s[0]:g} to {grid.window_s[1]:g} s); b) the trials' odometry. "
        "Hatched cells marked * were not steady; 'phi short' and 'phi over' mark a tail that swung more than "
        "1 deg short of or beyond its commanded amplitude; 'doubtful' a trial whose data are in doubt (its reasons "
        "are listed under the trial table)."
    )
    return text + (f" Some model cells are empty: {grid.problem}." if grid.problem else "")


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(study: StudyResult, params: Params, grid: ModelGrid, heatmaps: str | None) -> str:
    """report.md's text."""
    header, rows = table(study)
    lines = ["# Landfish parameter study", ""]
    lines += [f"- **{label}:** {_md_escape(text)}" for label, text in _header(study, params, grid)]
    lines += ["", "## Steady-state velocity, model and trials (Fig. 7)", ""]
    if heatmaps:
        lines += [f"![model and trial heatmaps]({heatmaps})", ""]
    lines += [_caption(grid), "", "## Trials", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 3) + [":---:", "---"]) + "|"]
    for row in rows:
        cells = list(row.cells)
        cells[0] = f"[{row.trial_id}](#{row.trial_id.replace('.', '')})"
        lines.append("| " + " | ".join(_md_escape(c) for c in cells) + " |")
    details = status_details(rows)
    if details:
        lines += ["", "Status details:", ""]
        lines += [f"- **{row.trial_id}** {_md_escape(_reason_text(reason))}" for row, reason in details]
    digests = run_digests(study)
    if digests:
        lines += ["", f"Run digests ({DIGEST_NOTE}):", ""]
        lines += [f"- **{trial_id}** `{digest}`" for trial_id, digest in digests]
    lines += [
        "",
        "v_ss is the head's mean velocity along the detrended path over whole tail periods in the window; "
        "'odometry vs model' is the trial's v_ss over the model's (commanded sine) minus 1.",
        "",
        "## Each trial",
        "",
    ]
    for trial in study.trials:
        lines += [
            f"### {trial.spec.trial_id}",
            "",
            f"{trial.spec.freq_hz:g} Hz, {trial.spec.amp_deg:g} deg: {_trial_line(trial)}",
            "",
        ]
        lines += [f"![{Path(f).stem}]({f})" for f in _figures(study, trial)]
        lines.append("")
    lines += ["## Rig parameters", "", "| name | value |", "|---|---:|"]
    lines += [f"| {name} | {value:g} |" for name, value in params.as_dict().items()]
    return "\n".join(lines) + "\n"


def _trial_line(trial: TrialOutcome) -> str:
    if trial.status in ("ok", "doubtful"):
        text = f"v_ss {number(trial.record.get('v_ss_m_s')):.4f} m/s"
        err = velocity_error(trial.record)
        if math.isfinite(err):
            text += f", {100 * err:+.1f} % against the model"
        text += "" if trial.record.get("steady") else " (not steady)"
        return text + (f"; doubtful: {trial.reason}" if trial.status == "doubtful" else "")
    if trial.status == "failed":
        return f"failed: {trial.reason}"
    return "not run yet"


_CSS = """
:root { --fg: #1d232a; --muted: #5b6573; --line: #d8dde3; --bad: #a3261b; --bad-bg: #fbeceb; --doubt-bg: #fdf6e3;
  --head: #f3f5f7; }
* { box-sizing: border-box; }
body { margin: 0; color: var(--fg); font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; }
main { max-width: 1200px; margin: 0 auto; padding: 24px 28px 60px; }
h1 { margin: 0 0 4px; font-size: 26px; } h2 { margin: 36px 0 10px; font-size: 20px; border-bottom: 1px solid var(--line); }
h3 { margin: 24px 0 6px; font-size: 16px; }
dl.meta { display: grid; grid-template-columns: max-content 1fr; gap: 2px 16px; margin: 12px 0; }
dl.meta dt { color: var(--muted); } dl.meta dd { margin: 0; }
figure { margin: 0; } figure img { max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13px; margin-top: 6px; max-width: 900px; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; font-size: 14px; }
th, td { padding: 4px 10px; border-bottom: 1px solid var(--line); white-space: nowrap; }
th { background: var(--head); text-align: left; font-weight: 600; position: sticky; top: 0; }
td.num { text-align: right; }
tr.failed td { background: var(--bad-bg); } tr.doubtful td { background: var(--doubt-bg); }
tr.pending td { color: var(--muted); }
ul.status-details { font-size: 13px; padding-left: 20px; } ul.status-details li.failed { color: var(--bad); }
.note { color: var(--muted); font-size: 13px; }
.figs { display: grid; grid-template-columns: repeat(auto-fill, minmax(360px, 1fr)); gap: 12px; }
.figs img { width: 100%; height: auto; border: 1px solid var(--line); }
.bad { color: var(--bad); }
details { margin-top: 12px; } summary { cursor: pointer; color: var(--muted); }
"""


def _anchor(trial_id: str) -> str:
    return "t-" + trial_id.replace(".", "_")


def render_html(study: StudyResult, params: Params, grid: ModelGrid, heatmaps: str | None) -> str:
    """report.html's text: one page, inline style, figures by relative path."""
    e = html.escape
    header, rows = table(study)
    numeric = {k for k, name in enumerate(header) if k and name not in ("motor limit", "wheel decode", "steady", "status")}
    out = [
        "<!doctype html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>Landfish study: {e(study.out_dir.name)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
        "<main>",
        "<h1>Landfish parameter study</h1>",
        '<dl class="meta">',
    ]
    out += [f"<dt>{e(label)}</dt><dd>{e(text)}</dd>" for label, text in _header(study, params, grid)]
    out += ["</dl>", "<h2>Steady-state velocity, model and trials (Fig. 7)</h2>", "<figure>"]
    if heatmaps:
        out.append(f'<a href="{e(heatmaps)}"><img src="{e(heatmaps)}" alt="model and trial heatmaps"></a>')
    out += [
        f"<figcaption>{e(_caption(grid))}</figcaption>",
        "</figure>",
        "<h2>Trials</h2>",
        '<div class="scroll"><table>',
        "<thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr></thead>",
        "<tbody>",
    ]
    for row in rows:
        cells = []
        for k, text in enumerate(row.cells):
            if k == 0:
                cells.append(f'<td><a href="#{_anchor(row.trial_id)}">{e(text)}</a></td>')
            elif k == len(row.cells) - 1:
                cells.append(f"<td>{e(text)}</td>")
            else:
                cells.append(f'<td class="num">{e(text)}</td>' if k in numeric else f"<td>{e(text)}</td>")
        out.append(f'<tr class="{e(row.status)}">' + "".join(cells) + "</tr>")
    out += ["</tbody></table></div>"]
    details = status_details(rows)
    if details:
        out += ['<ul class="status-details">']
        out += [
            f'<li class="{e(str(reason.get("severity")))}"><a href="#{_anchor(row.trial_id)}">{e(row.trial_id)}</a> '
            f"{e(_reason_text(reason))}</li>"
            for row, reason in details
        ]
        out += ["</ul>"]
    digests = run_digests(study)
    if digests:
        out += [f'<p class="note">Run digests ({e(DIGEST_NOTE)}):</p>', '<ul class="digests">']
        out += [f"<li>{e(trial_id)} <code>{e(digest)}</code></li>" for trial_id, digest in digests]
        out += ["</ul>"]
    out += [
        '<p class="note">v_ss is the head\'s mean velocity along the detrended path over whole tail periods in the '
        "window; &ldquo;odometry vs model&rdquo; is the trial's v_ss over the model's (commanded sine) minus 1.</p>",
        "<h2>Each trial</h2>",
    ]
    for trial in study.trials:
        line = _trial_line(trial)
        cls = ' class="bad"' if trial.status == "failed" else ""
        out += [
            f'<section id="{_anchor(trial.spec.trial_id)}">',
            f"<h3>{e(trial.spec.trial_id)}: {trial.spec.freq_hz:g} Hz, {trial.spec.amp_deg:g} deg</h3>",
            f"<p{cls}>{e(line)}</p>",
        ]
        figures = _figures(study, trial)
        if figures:
            out.append(
                '<div class="figs">'
                + "".join(f'<a href="{e(f)}"><img src="{e(f)}" alt="{e(Path(f).stem)}" loading="lazy"></a>' for f in figures)
                + "</div>"
            )
        out.append("</section>")
    out += ["<details><summary>Rig parameters</summary><table>", "<thead><tr><th>name</th><th>value</th></tr></thead><tbody>"]
    out += [f'<tr><td>{e(name)}</td><td class="num">{value:g}</td></tr>' for name, value in params.as_dict().items()]
    out += ["</tbody></table></details>", "</main>", "</body>", "</html>"]
    return "\n".join(out) + "\n"


def _write_text(path: Path, text: str) -> Path:
    with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
    return path


def _params_for(study: StudyResult, params: Params | None) -> Params:
    """params, else the ones recorded in study.json, else the reference rig's."""
    if params is not None:
        return params
    recorded = study.record.get("params")
    base = load_params()
    return base.replace(**recorded) if isinstance(recorded, dict) else base


def write_report(study: StudyResult | str | Path, params: Params | None = None) -> Report:
    """Write report.md, report.html and heatmaps.png into the study folder. params: the model's (default:
    those recorded in study.json, else the reference rig's)."""
    from host import plots  # matplotlib: loaded by the commands that draw, not by every landfish command

    study = study if isinstance(study, StudyResult) else load_study(study)
    params = _params_for(study, params)
    grid = model_grid(study, params)
    v, steady, notes = trial_grid(study)
    rig = study.record.get("rig") or {}
    label = f"{rig['rig']} rig" if isinstance(rig, dict) and rig.get("rig") else "rig"
    heatmaps = plots.study_heatmaps_figure(
        study.out_dir / HEATMAPS_PNG,
        grid.freqs_hz,
        grid.amps_deg,
        grid.v_ss_m_s,
        grid.steady,
        v,
        steady,
        trial_notes=notes,
        model_title="a) model",
        trial_title=f"b) trials ({label}, odometry)",
    )
    rel = heatmaps.relative_to(study.out_dir).as_posix()
    md = _write_text(study.out_dir / REPORT_MD, render_markdown(study, params, grid, rel))
    page = _write_text(study.out_dir / REPORT_HTML, render_html(study, params, grid, rel))
    return Report(md, page, heatmaps)
