"""Figures: what they draw (in degrees), the paper's Fig. 8/9 arithmetic, atomic saving."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

_MPL = tempfile.TemporaryDirectory(prefix="olmpl")  # matplotlib reads MPLCONFIGDIR on import
os.environ.setdefault("MPLCONFIGDIR", _MPL.name)

from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from olearm import OlearmError, UnknownNameError  # noqa: E402
from olearm.viz import Motion  # noqa: E402
from olearm.viz.plots import (  # noqa: E402
    PAPER_JOINTS,
    plot_estimate_vs_truth,
    plot_joint_angles,
    plot_range_sd,
    plot_rom,
    plot_trial_averages,
    save_figure,
    trial_means,
)

JOINTS = ("shoulder_elevation", "elbow_flexion", "wrist_flexion", "forearm_pronation")


def _motion(seed: int, n: int = 200, label: str = "ekf", sd: float | None = 0.02) -> Motion:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, n)
    base = np.deg2rad([[90.0, 60.0, -20.0, 10.0]])
    q = base * np.sin(np.pi * t / 2.0)[:, None] + rng.normal(0, 0.01, (n, 4))
    q_sd = None if sd is None else np.full_like(q, sd)
    return Motion(t, q, JOINTS, q_sd, label)


def _bars(ax) -> list:
    return list(ax.patches)


def test_joint_angles_are_drawn_in_degrees_trials_back_to_back() -> None:
    a, b = _motion(0), _motion(1)
    fig = plot_joint_angles([a, b], title="block")
    assert isinstance(fig, Figure)
    axes = fig.axes
    assert len(axes) == 4 and all("[deg]" in ax.get_ylabel() for ax in axes)
    assert axes[-1].get_xlabel() == "time [s]"
    lines = axes[1].get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), np.rad2deg(a.q[:, 1]))
    second = next(ln for ln in lines if ln.get_xdata()[0] > 0)
    assert second.get_xdata()[0] == pytest.approx(2.0 + 2.0 / 199)  # after trial 1
    fig1 = plot_joint_angles(a, joints=["elbow_flexion"])
    assert len(fig1.axes) == 1 and "elbow flexion" in fig1.axes[0].get_ylabel()
    with pytest.raises(UnknownNameError, match="unknown joint 'knee'"):
        plot_joint_angles(a, joints=["knee"])
    with pytest.raises(OlearmError, match="no trials"):
        plot_joint_angles([])


def test_estimate_vs_truth_band_is_two_sigma_in_degrees() -> None:
    truth = _motion(5, sd=None, label="truth")
    est = _motion(6, sd=0.03)
    paper = _motion(7, label="paper", sd=None)
    fig = plot_estimate_vs_truth(est, truth, others=[paper])
    ax = fig.axes[0]
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1  # only the primary estimate has a band
    ys = bands[0].get_paths()[0].vertices[:, 1]
    half = (ys.max() - ys.min() - np.ptp(np.rad2deg(est.q[:, 0]))) / 2
    assert half == pytest.approx(2 * np.rad2deg(0.03), rel=1e-6)
    rmse = np.sqrt(np.mean(np.rad2deg(est.q[:, 0] - truth.q[:, 0]) ** 2))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"ekf {rmse:.1f}°" in labels and "±2σ" in labels and labels[0] == "truth"
    assert all("[deg]" in a.get_ylabel() for a in fig.axes)
    no_sd = plot_estimate_vs_truth(paper, truth)
    assert not any(isinstance(c, PolyCollection) for c in no_sd.axes[0].collections)
    with pytest.raises(UnknownNameError, match="wrist_deviation"):
        plot_estimate_vs_truth(est, truth.select(["elbow_flexion"]), joints=["wrist_deviation"])


def _study(n_subjects: int = 3, n_trials: int = 4) -> list[list[Motion]]:
    return [[_motion(10 * s + k) for k in range(n_trials)] for s in range(n_subjects)]


def test_trial_means_match_olearm_stats() -> None:
    blocks = _study()
    means, names = trial_means(blocks)
    assert means.shape == (3, 4, 4) and names == JOINTS
    import olearm.stats as stats

    stacked = [stats.stack_trials([m.q for m in b], times=[m.t for m in b]) for b in blocks]
    rep = stats.repeatability(stacked)
    np.testing.assert_allclose(means, rep.trial_means, atol=1e-12)
    fig = plot_range_sd(rep, joint_names=names)  # a Repeatability works as input too
    bars = _bars(fig.axes[0])
    np.testing.assert_allclose([b.get_height() for b in bars[:3]], np.rad2deg(rep.subject_range))
    np.testing.assert_allclose([b.get_height() for b in bars[3:]], np.rad2deg(rep.subject_sd))
    assert f"{np.rad2deg(rep.average_range):.3f}°" in fig.texts[0].get_text()


def test_range_sd_and_trial_averages_arithmetic() -> None:
    means = np.deg2rad(np.array([[[1.0, 10.0], [3.0, 14.0], [2.0, 12.0]]]))  # 1 subject
    fig9 = plot_range_sd(means, joint_names=["a", "b"], subjects=["P1"])
    heights = [b.get_height() for b in _bars(fig9.axes[0])]
    np.testing.assert_allclose(heights, [(2.0 + 4.0) / 2, (1.0 + 2.0) / 2])
    assert fig9.axes[0].get_ylabel() == "angle [deg]"
    fig8 = plot_trial_averages(means, joint_names=["a", "b"])
    np.testing.assert_allclose([b.get_height() for b in _bars(fig8.axes[0])], [2.0, 12.0])
    assert "[deg]" in fig8.axes[0].get_ylabel()
    assert [t.get_text() for t in fig8.axes[0].get_xticklabels()] == ["S1"]
    with pytest.raises(OlearmError, match="at least 2 trials"):
        plot_range_sd(means[:, :1], joint_names=["a", "b"])
    with pytest.raises(OlearmError, match="need 2 joint names"):
        plot_trial_averages(means)
    with pytest.raises(OlearmError, match="unequal trial counts"):
        plot_trial_averages([[_motion(0), _motion(1)], [_motion(2)]])
    fig = plot_trial_averages(_study(2, 2), joint_names=list(PAPER_JOINTS))
    assert len(_bars(fig.axes[0])) == 2 * 4


def test_rom_bars_float_from_min_to_max() -> None:
    truth = _motion(1, label="truth")
    est = _motion(2)
    fig = plot_rom({"truth": truth, "ekf": est}, joints=["elbow_flexion"])
    bars = _bars(fig.axes[0])
    assert len(bars) == 2
    q = np.rad2deg(truth.q[:, 1])
    assert bars[0].get_y() == pytest.approx(q.min()) and bars[0].get_height() == pytest.approx(
        np.ptp(q)
    )
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["truth", "ekf"]
    assert len(plot_rom([truth, est, est]).axes[0].patches) == 3 * 4


def test_save_is_atomic_and_checks_the_format(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "fig.png"
    plot_rom(_motion(0), save=out)
    first = out.read_bytes()
    assert first[:8] == b"\x89PNG\r\n\x1a\n"
    save_figure(plot_rom(_motion(0), title="again"), out)
    assert out.read_bytes() != first
    save_figure(plot_rom(_motion(0)), tmp_path / "fig.svg")
    assert (tmp_path / "fig.svg").read_text().lstrip().startswith("<?xml")
    with pytest.raises(OlearmError, match="figure format"):
        save_figure(plot_rom(_motion(0)), tmp_path / "fig.jpeg")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["fig.png", "fig.svg", "sub"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
