"""Tests for host.plots: saved PNGs are real images, grids land in the right cells, geometry is right."""

import math

import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np
import pytest

from host import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _assert_png(path, min_bytes=5_000):
    assert path.exists()
    assert path.stat().st_size > min_bytes
    assert path.read_bytes()[:8] == PNG_MAGIC
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100 and img.shape[2] in (3, 4)


def _straight_run(v_m_s=0.1, duration_s=5.0, n=501):
    t = np.linspace(0.0, duration_s, n)
    return t, v_m_s * t, np.zeros(n), np.zeros(n), np.zeros(n)


def test_trajectory_figure_writes_valid_png_in_new_folder(tmp_path):
    t = np.linspace(0, 10, 1001)
    phi = np.radians(30) * np.sin(2 * np.pi * 0.5 * t)
    theta = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    out = plots.trajectory_figure(
        tmp_path / "a" / "b" / "traj.png", t, 0.05 * t, 0.01 * np.sin(t), theta, phi, 0.1, 0.12, title="test run", every_s=2.0
    )
    assert out == tmp_path / "a" / "b" / "traj.png"
    _assert_png(out)
    assert plt.get_fignums() == []  # figure closed


def test_tail_path_is_l1_plus_l2_behind_head_on_straight_run():
    l1, l2 = 0.1, 0.15
    t, x, y, theta, phi = _straight_run()
    fig, ax = plt.subplots()
    plots.draw_trajectory(ax, t, x, y, theta, phi, l1, l2)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    head, tail = lines["head COM path"], lines["tail COM path"]
    np.testing.assert_allclose(head.get_xdata(), x)
    np.testing.assert_allclose(tail.get_xdata(), x - l1 - l2)
    np.testing.assert_allclose(tail.get_ydata(), 0.0, atol=1e-12)
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    assert ax.get_aspect() == 1.0
    plt.close(fig)


def test_bodies_drawn_every_s_with_correct_endpoints():
    l1, l2 = 0.1, 0.15
    t, x, y, theta, phi = _straight_run(duration_s=5.0)
    fig, ax = plt.subplots()
    plots.draw_trajectory(ax, t, x, y, theta, phi, l1, l2, every_s=1.0)
    thick = [ln for ln in ax.get_lines() if ln.get_linewidth() >= 2]
    head_segs = [ln for ln in thick if ln.get_color() == plots.HEAD_COLOUR]
    tail_segs = [ln for ln in thick if ln.get_color() == plots.TAIL_COLOUR]
    assert len(head_segs) == len(tail_segs) == 6  # t = 0, 1, ..., 5 s
    assert plots.HEAD_COLOUR != plots.TAIL_COLOUR
    # At t = 1 s the head COM is at x = 0.1: nose at 0.2, joint at 0.0, tail end at -0.3.
    np.testing.assert_allclose(head_segs[1].get_xdata(), [0.1 + l1, 0.1 - l1])
    np.testing.assert_allclose(tail_segs[1].get_xdata(), [0.1 - l1, 0.1 - l1 - 2 * l2])
    legend_texts = [tx.get_text() for tx in ax.get_legend().get_texts()]
    assert "head body" in legend_texts and "tail body" in legend_texts
    plt.close(fig)


def test_tail_path_with_bent_joint():
    # theta = 0, phi = 90 deg: tail points along +y, so its COM sits l2 along -y from the joint.
    l1, l2 = 0.1, 0.2
    t = np.array([0.0, 1.0])
    fig, ax = plt.subplots()
    plots.draw_trajectory(ax, t, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [math.pi / 2] * 2, l1, l2)
    tail = {ln.get_label(): ln for ln in ax.get_lines()}["tail COM path"]
    np.testing.assert_allclose(tail.get_xdata(), [-l1, -l1], atol=1e-12)
    np.testing.assert_allclose(tail.get_ydata(), [-l2, -l2], atol=1e-12)
    plt.close(fig)


def test_draw_phi_in_degrees_with_measured_curve():
    t = np.linspace(0, 1, 11)
    phi = np.full_like(t, math.radians(20))
    fig, ax = plt.subplots()
    plots.draw_phi(ax, t, phi, measured_t_s=t, measured_phi_rad=phi * 0.5)
    lines = ax.get_lines()
    assert len(lines) == 2
    np.testing.assert_allclose(lines[0].get_ydata(), 20.0)
    np.testing.assert_allclose(lines[1].get_ydata(), 10.0)
    assert ax.get_xlabel() == "t (s)" and ax.get_ylabel() == "phi (deg)"
    plt.close(fig)


def _rows():
    # Non-uniform frequencies (0.5, 1, 2.5 Hz) and amplitudes (10, 30 deg), one missing cell, values as CSV strings.
    return [
        {"freq_hz": "0.5", "amp_deg": "10", "v_ss_m_s": "0.011", "steady": "True"},
        {"freq_hz": "2.5", "amp_deg": "10", "v_ss_m_s": "0.031", "steady": "False"},
        {"freq_hz": "1.0", "amp_deg": "10", "v_ss_m_s": "0.021", "steady": "True"},
        {"freq_hz": "0.5", "amp_deg": "30", "v_ss_m_s": "0.012", "steady": "1"},
        {"freq_hz": "2.5", "amp_deg": "30", "v_ss_m_s": "0.032", "steady": "0"},
    ]


def test_grid_from_rows_places_values_in_right_cells():
    freqs, amps, v, steady = plots.grid_from_rows(_rows())
    np.testing.assert_array_equal(freqs, [0.5, 1.0, 2.5])
    np.testing.assert_array_equal(amps, [10.0, 30.0])
    assert v.shape == steady.shape == (2, 3)
    assert steady.dtype == bool
    np.testing.assert_allclose(v[0], [0.011, 0.021, 0.031])
    assert v[1, 0] == pytest.approx(0.012) and v[1, 2] == pytest.approx(0.032)
    assert math.isnan(v[1, 1])  # (30 deg, 1 Hz) never ran
    np.testing.assert_array_equal(steady, [[True, True, False], [True, False, False]])


def test_grid_from_rows_accepts_native_types():
    rows = [{"freq_hz": 1.0, "amp_deg": 20.0, "v_ss_m_s": 0.05, "steady": False}]
    freqs, amps, v, steady = plots.grid_from_rows(rows)
    assert freqs.tolist() == [1.0] and amps.tolist() == [20.0]
    assert v.tolist() == [[0.05]] and steady.tolist() == [[False]]


def test_heatmap_annotations_mark_non_steady_cells():
    freqs, amps, v, steady = plots.grid_from_rows(_rows())
    fig, ax = plt.subplots()
    plots.draw_heatmap(ax, freqs, amps, v, steady, title="sweep")
    texts = {(round(tx.get_position()[0]), round(tx.get_position()[1])): tx.get_text() for tx in ax.texts}
    assert texts[(0, 0)] == "0.011"
    assert texts[(2, 0)] == "0.031 *"
    assert texts[(2, 1)] == "0.032 *"
    assert texts[(0, 1)] == "0.012"
    assert "*" not in texts[(1, 0)]
    assert "* not steady" in ax.get_title()
    assert "sweep" in ax.get_title()
    assert [tk.get_text() for tk in ax.get_xticklabels()] == ["0.5", "1", "2.5"]
    assert [tk.get_text() for tk in ax.get_yticklabels()] == ["10", "30"]
    assert ax.get_xlabel() == "tail frequency (Hz)" and ax.get_ylabel() == "tail amplitude (deg)"
    assert texts[(1, 1)] == "no data"  # missing cell: no velocity, no steadiness claim
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == 2  # the two measured non-steady cells, not the missing one
    colourbar_labels = [a.get_ylabel() for a in fig.axes if a is not ax]
    assert "steady-state velocity (m/s)" in colourbar_labels
    plt.close(fig)


def test_heatmap_figure_non_uniform_grid_writes_png(tmp_path):
    freqs, amps, v, steady = plots.grid_from_rows(_rows())
    out = plots.heatmap_figure(tmp_path / "sweep" / "heat.png", freqs, amps, v, steady, title="non-uniform")
    _assert_png(out)
    assert plt.get_fignums() == []


def test_heatmap_1x1_grid(tmp_path):
    fig, ax = plt.subplots()
    plots.draw_heatmap(ax, [1.0], [20.0], np.array([[0.0456]]), np.array([[True]]))
    assert [tx.get_text() for tx in ax.texts] == ["0.046"]
    assert "not steady" not in ax.get_title()
    plt.close(fig)
    out = plots.heatmap_figure(tmp_path / "one.png", [1.0], [20.0], [[0.0456]], [[False]])
    _assert_png(out, min_bytes=2_000)
