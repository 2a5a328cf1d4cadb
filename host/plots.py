"""Plots for landfish runs: overhead trajectory, phi(t), sweep velocity heatmaps (a study's model and trials
side by side), and a trial's analysis figures (the only matplotlib importer)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HEAD_COLOUR = "tab:blue"
TAIL_COLOUR = "tab:orange"


def _unit(a_rad: np.ndarray) -> np.ndarray:
    """e(a) = (cos a, sin a), stacked as shape (2, n)."""
    return np.array([np.cos(a_rad), np.sin(a_rad)])


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges from midpoints between centres; a lone centre gets a unit-wide cell."""
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[:-1] + c[1:]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def draw_trajectory(ax, t_s, x_m, y_m, theta_rad, phi_rad, l1_m, l2_m, every_s=1.0, label_prefix=""):
    """Head and tail COM paths plus both bodies drawn as thick segments every `every_s` seconds."""
    t_s, theta_rad, phi_rad = (np.asarray(a, dtype=float) for a in (t_s, theta_rad, phi_rad))
    r1 = np.array([np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)])
    e_head, e_tail = _unit(theta_rad), _unit(theta_rad + phi_rad)
    joint = r1 - l1_m * e_head
    r2 = joint - l2_m * e_tail
    ax.plot(r1[0], r1[1], color=HEAD_COLOUR, lw=1, label=f"{label_prefix}head COM path")
    ax.plot(r2[0], r2[1], color=TAIL_COLOUR, lw=1, ls="--", label=f"{label_prefix}tail COM path")
    # Indices of the samples nearest each multiple of every_s (always includes the first sample).
    if len(t_s) and every_s > 0:
        marks = np.arange(t_s[0], t_s[-1] + 1e-9, every_s)
        idx = np.unique(np.clip(np.searchsorted(t_s, marks), 0, len(t_s) - 1))
    else:
        idx = np.array([], dtype=int)
    nose, tail_end = r1 + l1_m * e_head, r2 - l2_m * e_tail
    for n, i in enumerate(idx):
        ax.plot(
            [nose[0, i], joint[0, i]],
            [nose[1, i], joint[1, i]],
            color=HEAD_COLOUR,
            lw=2.5,
            alpha=0.85,
            solid_capstyle="round",
            label=f"{label_prefix}head body" if n == 0 else None,
        )
        ax.plot(
            [joint[0, i], tail_end[0, i]],
            [joint[1, i], tail_end[1, i]],
            color=TAIL_COLOUR,
            lw=2.5,
            alpha=0.85,
            solid_capstyle="round",
            label=f"{label_prefix}tail body" if n == 0 else None,
        )
        ax.plot(joint[0, i], joint[1, i], "k.", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize="small")
    return ax


def draw_phi(ax, t_s, phi_rad, label="phi commanded", measured_t_s=None, measured_phi_rad=None):
    """Joint angle phi in degrees against time, optionally with a measured curve."""
    ax.plot(t_s, np.degrees(np.asarray(phi_rad, dtype=float)), label=label)
    if measured_t_s is not None and measured_phi_rad is not None:
        ax.plot(measured_t_s, np.degrees(np.asarray(measured_phi_rad, dtype=float)), ls="--", label="phi measured")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("phi (deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def draw_heatmap(ax, freqs_hz, amps_deg, v_ss_m_s, steady, title="", vmin=None, vmax=None, notes=None, colorbar=True):
    """Steady-state velocity per (amplitude, frequency) cell; non-steady cells hatched and marked '*', NaN 'no data'.

    vmin, vmax fix the colour scale (to share it between panels); notes, shaped like v_ss_m_s, adds a
    line of text to a cell ('' for none) and replaces 'no data' in an empty one (e.g. 'failed').
    With colorbar False the caller draws one from ax.collections[0], the cells' QuadMesh.
    """
    freqs_hz, amps_deg = np.asarray(freqs_hz, dtype=float), np.asarray(amps_deg, dtype=float)
    v = np.ma.masked_invalid(np.asarray(v_ss_m_s, dtype=float).reshape(len(amps_deg), len(freqs_hz)))
    steady = np.asarray(steady, dtype=bool).reshape(v.shape)
    notes = np.full(v.shape, "", dtype=object) if notes is None else np.asarray(notes, dtype=object).reshape(v.shape)
    # Index coordinates keep non-uniform grids readable (every cell the same size).
    xe, ye = _edges(np.arange(len(freqs_hz))), _edges(np.arange(len(amps_deg)))
    mesh = ax.pcolormesh(xe, ye, v, cmap="viridis", shading="flat", vmin=vmin, vmax=vmax)
    if colorbar:
        ax.figure.colorbar(mesh, ax=ax, label="steady-state velocity (m/s)")
    any_unsteady = False
    for j in range(len(amps_deg)):
        for i in range(len(freqs_hz)):
            note = str(notes[j, i] or "")
            if np.ma.is_masked(v[j, i]):  # never ran: left blank, not a steadiness verdict
                text, note = note or "no data", ""
            elif steady[j, i]:
                text = f"{float(v[j, i]):.3f}"
            else:
                any_unsteady = True
                text = f"{float(v[j, i]):.3f} *"
                ax.add_patch(plt.Rectangle((xe[i], ye[j]), 1, 1, fill=False, hatch="//", ec="0.85", lw=0))
            ax.text(
                i,
                j,
                f"{text}\n{note}" if note else text,
                ha="center",
                va="center",
                fontsize="small",
                color="k",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.6, "lw": 0},
            )
    ax.set_xticks(np.arange(len(freqs_hz)), [f"{f:g}" for f in freqs_hz])
    ax.set_yticks(np.arange(len(amps_deg)), [f"{a:g}" for a in amps_deg])
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xlabel("tail frequency (Hz)")
    ax.set_ylabel("tail amplitude (deg)")
    note = "* not steady" if any_unsteady else ""
    ax.set_title("\n".join(s for s in (title, note) if s))
    return ax


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def trajectory_figure(
    path, t_s, x_m, y_m, theta_rad, phi_rad, l1_m, l2_m, title="", every_s=1.0, detail_s=None, detail_every_s=None
) -> Path:
    """Overhead path (y stretched), a to-scale detail with the bodies drawn, and phi(t); saved as PNG.

    detail_s = (start, end) picks the detail's time span (default: the first fifth of the run);
    detail_every_s spaces the drawn bodies in it (default: a tenth of the span).
    """
    t_s = np.asarray(t_s, dtype=float)
    arrays = [np.asarray(a, dtype=float) for a in (x_m, y_m, theta_rad, phi_rad)]
    if detail_s is None:
        detail_s = (t_s[0], t_s[0] + (t_s[-1] - t_s[0]) / 5)
    span = (t_s >= detail_s[0] - 1e-9) & (t_s <= detail_s[1] + 1e-9)
    detail_every_s = detail_every_s or (detail_s[1] - detail_s[0]) / 10
    fig, (ax_all, ax_detail, ax_phi) = plt.subplots(3, 1, figsize=(8, 10), gridspec_kw={"height_ratios": [2, 2, 1.2]})
    draw_trajectory(ax_all, t_s, *arrays, l1_m, l2_m, every_s=every_s)
    ax_all.set_aspect("auto")
    bodies = f", bodies every {every_s:g} s" if every_s > 0 else ""
    ax_all.set_title(f"whole run{bodies} (y stretched)", fontsize="medium")
    draw_trajectory(ax_detail, t_s[span], *(a[span] for a in arrays), l1_m, l2_m, every_s=detail_every_s)
    ax_detail.set_title(
        f"{detail_s[0]:.4g} to {detail_s[1]:.4g} s to scale, bodies every {detail_every_s:.3g} s", fontsize="medium"
    )
    draw_phi(ax_phi, t_s[span], arrays[3][span])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def heatmap_figure(path, freqs_hz, amps_deg, v_ss_m_s, steady, title="") -> Path:
    """Sweep heatmap saved as PNG to `path`."""
    fig, ax = plt.subplots(figsize=(1.6 * len(freqs_hz) + 3, 1.0 * len(amps_deg) + 2.5))
    draw_heatmap(ax, freqs_hz, amps_deg, v_ss_m_s, steady, title=title)
    fig.tight_layout()
    return _save(fig, path)


def study_heatmaps_figure(
    path,
    freqs_hz,
    amps_deg,
    model_v_m_s,
    model_steady,
    trial_v_m_s,
    trial_steady,
    trial_notes=None,
    model_title="a) model",
    trial_title="b) trials",
    title="",
) -> Path:
    """The paper's Fig. 7: the model's and the trials' steady-state velocity grids side by side on one
    colour scale, saved as PNG. Grids are shaped (n_amps, n_freqs); trial_notes labels trial cells."""
    values = np.concatenate([np.ravel(np.asarray(model_v_m_s, float)), np.ravel(np.asarray(trial_v_m_s, float))])
    finite = values[np.isfinite(values)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (None, None)
    if vmin is not None and vmin == vmax:
        vmin, vmax = vmin - 0.5 * abs(vmin or 1.0), vmax + 0.5 * abs(vmax or 1.0)
    width = 2 * (1.4 * len(freqs_hz) + 1.5) + 1.5
    fig, (ax_model, ax_trials) = plt.subplots(1, 2, figsize=(width, 1.0 * len(amps_deg) + 2.5), layout="constrained")
    draw_heatmap(ax_model, freqs_hz, amps_deg, model_v_m_s, model_steady, title=model_title, vmin=vmin, vmax=vmax, colorbar=False)
    draw_heatmap(
        ax_trials,
        freqs_hz,
        amps_deg,
        trial_v_m_s,
        trial_steady,
        title=trial_title,
        vmin=vmin,
        vmax=vmax,
        notes=trial_notes,
        colorbar=False,
    )
    fig.colorbar(ax_model.collections[0], ax=[ax_model, ax_trials], label="steady-state velocity (m/s)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def grid_from_rows(rows):
    """Sweep CSV rows -> (freqs_hz, amps_deg, v grid NaN where missing, steady grid), grids shaped (n_amps, n_freqs)."""
    freqs = np.unique(np.array([float(r["freq_hz"]) for r in rows], dtype=float))
    amps = np.unique(np.array([float(r["amp_deg"]) for r in rows], dtype=float))
    v = np.full((len(amps), len(freqs)), np.nan)
    ok = np.zeros(v.shape, dtype=bool)
    for r in rows:
        j, i = np.searchsorted(amps, float(r["amp_deg"])), np.searchsorted(freqs, float(r["freq_hz"]))
        val = r["v_ss_m_s"]
        v[j, i] = np.nan if val in (None, "") else float(val)
        ok[j, i] = _truthy(r["steady"])
    return freqs, amps, v, ok


def _truthy(value) -> bool:
    # CSV readers give strings; "False"/"0" must not count as steady.
    if isinstance(value, str):
        return value.strip().lower() in ("1", "true", "yes", "y", "t")
    return bool(value)


def trial_figures(out_dir, analysis, params, title="") -> list[Path]:
    """The paper's figures for one analysed trial (host.analysis.trial.TrialAnalysis), saved as PNGs in out_dir:
    the path with both bodies drawn (Fig. 3), the raw overhead paths against the model's (Fig. 4), the
    windowed and detrended paths (Fig. 5) and phi realized against commanded (Fig. 6)."""
    out_dir = Path(out_dir)
    odo, det = analysis.odometry, analysis.detrended
    model = analysis.models.get("commanded") or analysis.models.get("measured_phi")
    paths = [
        trajectory_figure(
            out_dir / "trajectory.png",
            odo.t_s,
            odo.x_m,
            odo.y_m,
            odo.theta_rad,
            odo.phi_rad,
            params.l1,
            params.l2,
            title=title or "trial, from odometry",
            every_s=0,
        )
    ]

    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(odo.x_m, odo.y_m, color=HEAD_COLOUR, label="head, measured")
    ax.plot(odo.x2_m, odo.y2_m, color=TAIL_COLOUR, label="tail, measured")
    if model is not None:
        tr = model.trajectory
        ax.plot(tr.x_m, tr.y_m, color=HEAD_COLOUR, ls=":", label=f"head, model ({model.label})")
        ax.plot(tr.x2_m, tr.y2_m, color=TAIL_COLOUR, ls=":", label=f"tail, model ({model.label})")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("overhead paths, whole run (raw)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    paths.append(_save(fig, out_dir / "paths_raw.png"))

    fig, ax = plt.subplots(figsize=(9, 4))
    x0 = det.x_m[0]
    ax.plot(det.x_m - x0, 1000 * det.y_m, color=HEAD_COLOUR, label="head, measured")
    ax.plot(det.x2_m - x0, 1000 * det.y2_m, color=TAIL_COLOUR, label="tail, measured")
    if model is not None:
        md = model.detrended
        ax.plot(md.x_m - md.x_m[0], 1000 * md.y_m, color=HEAD_COLOUR, ls=":", label=f"head, model ({model.label})")
        ax.plot(md.x2_m - md.x_m[0], 1000 * md.y2_m, color=TAIL_COLOUR, ls=":", label=f"tail, model ({model.label})")
    w = analysis.window_s
    ax.set_xlabel("distance along the fitted line (m)")
    ax.set_ylabel("lateral offset (mm)")
    ax.set_title(
        f"windowed {w[0]:g} to {w[1]:g} s and detrended: v_ss = {analysis.steady.v_ss_m_s:.3f} m/s"
        + ("" if analysis.steady.steady else " (not steady)")
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    paths.append(_save(fig, out_dir / "paths_detrended.png"))

    fig, ax = plt.subplots(figsize=(9, 3.5))
    span = (odo.t_s >= w[0]) & (odo.t_s <= min(w[1], w[0] + 20.0))
    ax.plot(odo.t_s[span], np.degrees(odo.phi_rad[span]), color="tab:red", label="phi realized (joint encoder)")
    if "commanded" in analysis.models:
        tr = analysis.models["commanded"].trajectory
        keep = (tr.t_s >= w[0]) & (tr.t_s <= min(w[1], w[0] + 20.0))
        ax.plot(tr.t_s[keep], np.degrees(tr.phi_rad[keep]), color="tab:blue", ls="--", label="phi commanded")
    fit = analysis.phi
    ax.set_xlabel("t (s)")
    ax.set_ylabel("phi (deg)")
    ax.set_title(
        f"realized: amplitude {np.degrees(fit.amplitude_rad):.1f} deg, offset {np.degrees(fit.offset_rad):+.1f} deg,"
        f" trough flattening {fit.trough_flattening:+.2f}"
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    paths.append(_save(fig, out_dir / "phi.png"))
    return paths
