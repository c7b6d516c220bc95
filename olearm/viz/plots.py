"""Figures like the paper's, with matplotlib (no pyplot state; safe with the Agg backend).

* :func:`plot_joint_angles`: joint angles over time, one panel per joint (Fig. 7; a
  sequence of trials is drawn back to back, like the paper's data block);
* :func:`plot_estimate_vs_truth`: an estimate against ground truth with a ±2σ band;
* :func:`plot_trial_averages`: per-subject trial averages per joint (Fig. 8);
* :func:`plot_range_sd`: range and SD of the trial averages per subject (Fig. 9);
* :func:`plot_rom`: range of motion per joint, one floating bar per motion.

Every function takes angles in radians (anything :func:`~olearm.viz.motion.as_motion`
accepts), draws degrees, returns the :class:`~matplotlib.figure.Figure` and, given
``save``, writes it atomically (format from the suffix: .png, .svg, .pdf).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from olearm._files import atomic_write
from olearm.errors import MissingDependencyError, OlearmError, ShapeError
from olearm.viz.motion import Motion, as_motion

try:
    from matplotlib.figure import Figure
except ImportError as exc:  # pragma: no cover (depends on the install)
    raise MissingDependencyError("matplotlib", "viz", "the figures (olearm.viz.plots)") from exc

__all__ = [
    "JOINT_LABELS",
    "PAPER_JOINTS",
    "plot_estimate_vs_truth",
    "plot_joint_angles",
    "plot_range_sd",
    "plot_rom",
    "plot_trial_averages",
    "save_figure",
    "trial_means",
]

JOINT_LABELS = {
    "shoulder_plane": "shoulder plane",
    "shoulder_elevation": "shoulder elevation",
    "shoulder_rotation": "shoulder rotation",
    "elbow_flexion": "elbow flexion",
    "forearm_pronation": "pronation",
    "wrist_flexion": "wrist flexion",
    "wrist_deviation": "wrist deviation",
}
"""Axis labels of the arm's joints."""

PAPER_JOINTS = ("shoulder_elevation", "elbow_flexion", "wrist_flexion", "forearm_pronation")
"""The joints of the paper's four channels: shoulder, elbow, wrist (bend), wrist (roll)."""

_N_POINTS = 1000
_FORMATS = {".png", ".svg", ".pdf"}


def _label(joint: str) -> str:
    return JOINT_LABELS.get(joint, joint)


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write a figure atomically (temporary file in the same folder, then rename).

    Args:
        fig: the figure.
        path: target file; .png, .svg or .pdf.
        dpi: resolution of raster output [dots per inch].

    Returns:
        The path written.

    Raises:
        OlearmError: an unsupported suffix.
    """
    p = Path(path)
    fmt = p.suffix.lower()
    if fmt not in _FORMATS:
        raise OlearmError(f"{p}: figure format must be one of {sorted(_FORMATS)}")
    return atomic_write(p, lambda tmp: fig.savefig(tmp, format=fmt[1:], dpi=dpi))


def _finish(fig: Figure, title: str | None, save: str | Path | None) -> Figure:
    if title:
        fig.suptitle(title)
    if save is not None:
        save_figure(fig, save)
    return fig


def _panels(n: int, row_height_in: float = 1.35, width_in: float = 8.0) -> tuple[Figure, Any]:
    fig = Figure(figsize=(width_in, 0.8 + row_height_in * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _joints(m: Motion, joints: Sequence[str] | None) -> Motion:
    return m if joints is None else m.select(joints)


def plot_joint_angles(
    motion: object,
    *,
    joints: Sequence[str] | None = None,
    title: str | None = None,
    save: str | Path | None = None,
) -> Figure:
    """Joint angles over time, one panel per joint (the paper's Fig. 7).

    Args:
        motion: one motion, or a sequence of trials drawn back to back on one time axis
            (the paper's data block), with dotted lines between trials.
        joints: joints to draw, in order; all of the motion's by default.
        title: figure title.
        save: also write the figure here.

    Returns:
        The figure; y axes in degrees, x in seconds.

    Raises:
        OlearmError: no trials, trials with different joints, unknown joints.
    """
    trials = list(motion) if isinstance(motion, Sequence) else [motion]
    if not trials:
        raise OlearmError("plot_joint_angles: no trials")
    ms = [_joints(as_motion(m), joints) for m in trials]
    names = ms[0].joint_names
    for k, m in enumerate(ms):
        if m.joint_names != names:
            raise OlearmError(f"trial {k} has joints {m.joint_names}, trial 0 has {names}")
    fig, axes = _panels(len(names))
    offset = 0.0
    for k, m in enumerate(ms):
        t = m.t - m.t[0] + offset
        for j, ax in enumerate(axes):
            ax.plot(t, np.rad2deg(m.q[:, j]), color="C0", lw=1.0)
            if k > 0:
                ax.axvline(offset, color="0.6", lw=0.6, ls=":")
        offset = t[-1] + (m.t[-1] - m.t[0]) / max(m.t.size - 1, 1)
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"{_label(names[j])}\n[deg]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return _finish(fig, title, save)


def plot_estimate_vs_truth(
    estimate: object,
    truth: object,
    *,
    joints: Sequence[str] | None = None,
    others: Sequence[object] = (),
    n_sigma: float = 2.0,
    title: str | None = None,
    save: str | Path | None = None,
) -> Figure:
    """An estimate against ground truth, with its ±n_sigma band, one panel per joint.

    Args:
        estimate: the estimate; its ``q_sd`` gives the band (none where NaN).
        truth: the true motion, interpolated onto the estimate's times for the RMSE.
        joints: joints to draw; the estimate's by default.
        others: further estimates drawn as thin lines (no band).
        n_sigma: half-width of the band in standard deviations.
        title: figure title.
        save: also write the figure here.

    Returns:
        The figure; RMSE [deg] of each estimate in the legend of each panel.

    Raises:
        OlearmError: joints missing from the truth or another estimate.
    """
    est = as_motion(estimate)
    names = tuple(joints) if joints is not None else est.joint_names
    est = est.select(names)
    tr = as_motion(truth, "truth").select(names)
    rest = [as_motion(o).select(names) for o in others]
    fig, axes = _panels(len(names), width_in=9.5)
    for j, ax in enumerate(axes):
        ax.plot(tr.t, np.rad2deg(tr.q[:, j]), color="k", lw=1.4, label="truth")
        for c, m in enumerate([est, *rest]):
            err = np.rad2deg(m.q[:, j] - tr.at(m.t)[:, j])
            rmse = float(np.sqrt(np.mean(err**2)))
            color, lw = (f"C{c}", 1.1 if c == 0 else 0.8)
            ax.plot(m.t, np.rad2deg(m.q[:, j]), color=color, lw=lw, label=f"{m.label} {rmse:.1f}°")
            if c == 0 and m.q_sd is not None and np.isfinite(m.q_sd[:, j]).any():
                lo = np.rad2deg(m.q[:, j] - n_sigma * m.q_sd[:, j])
                hi = np.rad2deg(m.q[:, j] + n_sigma * m.q_sd[:, j])
                ax.fill_between(m.t, lo, hi, color=color, alpha=0.25, lw=0, label=f"±{n_sigma:g}σ")
        ax.set_ylabel(f"{_label(names[j])}\n[deg]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="x-small")
    axes[-1].set_xlabel("time [s]")
    return _finish(fig, title, save)


def trial_means(
    blocks: Sequence[Sequence[object]], joints: Sequence[str] | None = None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """The paper's trial averages X̄_jk (eq. 13) of every subject's trials.

    Each trial is time-normalised to 1000 points (linear interpolation, as
    :func:`olearm.stats.stack_trials`) and averaged over them.

    Args:
        blocks: blocks[subject][trial], each anything ``as_motion`` accepts.
        joints: joints to keep; the first trial's by default.

    Returns:
        (means [rad] of shape (n_subjects, n_trials, n_joints), joint names).

    Raises:
        OlearmError: no subjects, unequal trial counts, missing joints.
    """
    if len(blocks) == 0 or any(len(b) == 0 for b in blocks):
        raise OlearmError("trial_means: every subject needs at least one trial")
    counts = [len(b) for b in blocks]
    if len(set(counts)) > 1:
        raise OlearmError(f"trial_means: unequal trial counts per subject {counts}")
    first = as_motion(blocks[0][0])
    names = tuple(joints) if joints is not None else first.joint_names
    out = np.empty((len(blocks), counts[0], len(names)))
    for s, block in enumerate(blocks):
        for k, trial in enumerate(block):
            m = as_motion(trial).select(names)
            out[s, k] = m.at(np.linspace(m.t[0], m.t[-1], _N_POINTS)).mean(axis=0)
    return out, names


def _means(data: object, joint_names: Sequence[str] | None) -> tuple[np.ndarray, tuple[str, ...]]:
    """(S, T, J) trial means [rad] and joint names from any accepted form."""
    if hasattr(data, "trial_means"):
        data = data.trial_means
    if isinstance(data, np.ndarray) or (
        isinstance(data, Sequence) and len(data) and isinstance(data[0], np.ndarray)
    ):
        arr = np.asarray(data, dtype=float)
        if arr.ndim != 3:
            raise ShapeError("trial means", "(n_subjects, n_trials, n_joints)", arr.shape)
        names = tuple(joint_names) if joint_names is not None else ()
        if len(names) != arr.shape[2]:
            raise OlearmError(f"need {arr.shape[2]} joint names for the trial means, got {names}")
        return arr, names
    return trial_means(data, joint_names)  # type: ignore[arg-type]


def _subject_labels(n: int, subjects: Sequence[str] | None) -> list[str]:
    labels = list(subjects) if subjects is not None else [f"S{s + 1}" for s in range(n)]
    if len(labels) != n:
        raise OlearmError(f"{len(labels)} subject labels for {n} subjects")
    return labels


def plot_trial_averages(
    data: object,
    *,
    joint_names: Sequence[str] | None = None,
    subjects: Sequence[str] | None = None,
    title: str | None = None,
    save: str | Path | None = None,
) -> Figure:
    """Per-subject averages of the trial averages, per joint (the paper's Fig. 8).

    Args:
        data: blocks[subject][trial] of motions, an (S, T, J) array of trial means
            [rad], or an :class:`olearm.stats.Repeatability` (its ``trial_means``, rad).
        joint_names: joints (required with an array; selects joints of motions).
        subjects: subject labels; S1, S2, ... by default.
        title: figure title.
        save: also write the figure here.

    Returns:
        The figure: grouped bars [deg], error bars ±1 SD over trials.
    """
    means, names = _means(data, joint_names)
    deg = np.rad2deg(means)
    avg = deg.mean(axis=1)
    sd = deg.std(axis=1, ddof=1) if deg.shape[1] > 1 else np.zeros_like(avg)
    labels = _subject_labels(deg.shape[0], subjects)
    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(labels))
    w = 0.8 / len(names)
    for j, name in enumerate(names):
        pos = x + (j - (len(names) - 1) / 2) * w
        ax.bar(pos, avg[:, j], w, yerr=sd[:, j], capsize=2, color=f"C{j}", label=_label(name))
    ax.set_xticks(x, labels)
    ax.set_xlabel("subject")
    ax.set_ylabel("average of trial means [deg]")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    return _finish(fig, title or f"Trial averages ({deg.shape[1]} trials per subject)", save)


def plot_range_sd(
    data: object,
    *,
    joint_names: Sequence[str] | None = None,
    subjects: Sequence[str] | None = None,
    title: str | None = None,
    save: str | Path | None = None,
) -> Figure:
    """Range and SD of the trial averages per subject (the paper's Fig. 9, eq. 12).

    Per subject and joint, range = max - min of the trial means and SD their standard
    deviation (ddof 1); each subject's bar is the mean over joints, as
    :func:`olearm.stats.repeatability` defines ``subject_range`` and ``subject_sd``.

    Args:
        data: as for :func:`plot_trial_averages`; at least 2 trials per subject.
        joint_names: joints (required with an array).
        subjects: subject labels.
        title: figure title; by default the average range and SD.
        save: also write the figure here.

    Returns:
        The figure [deg].

    Raises:
        OlearmError: fewer than 2 trials per subject.
    """
    means, _ = _means(data, joint_names)
    if means.shape[1] < 2:
        raise OlearmError(f"range and SD need at least 2 trials per subject, got {means.shape[1]}")
    deg = np.rad2deg(means)
    rng = (deg.max(axis=1) - deg.min(axis=1)).mean(axis=1)
    sd = deg.std(axis=1, ddof=1).mean(axis=1)
    labels = _subject_labels(deg.shape[0], subjects)
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(labels))
    ax.bar(x - 0.2, rng, 0.4, color="C0", label="range")
    ax.bar(x + 0.2, sd, 0.4, color="C1", label="SD")
    ax.axhline(float(rng.mean()), color="C0", ls="--", lw=0.8)
    ax.axhline(float(sd.mean()), color="C1", ls="--", lw=0.8)
    ax.set_xticks(x, labels)
    ax.set_xlabel("subject")
    ax.set_ylabel("angle [deg]")
    ax.grid(axis="y", alpha=0.3)
    ax.legend()
    default = f"Average range {rng.mean():.3f}°, average SD {sd.mean():.3f}°"
    return _finish(fig, title or default, save)


def plot_rom(
    motions: Mapping[str, object] | Sequence[object] | object,
    *,
    joints: Sequence[str] | None = None,
    title: str | None = None,
    save: str | Path | None = None,
) -> Figure:
    """Range of motion per joint: a bar from the minimum to the maximum angle.

    Args:
        motions: {label: motion}, a sequence of motions (labelled by their ``label``)
            or one motion; bars of the same joint sit side by side.
        joints: joints to draw; the first motion's by default.
        title: figure title.
        save: also write the figure here.

    Returns:
        The figure; angles [deg], each bar annotated with its span.
    """
    if isinstance(motions, Mapping):
        ms = [as_motion(m, str(k)) for k, m in motions.items()]
    elif isinstance(motions, Sequence):
        ms = [as_motion(m) for m in motions]
    else:
        ms = [as_motion(motions)]
    if not ms:
        raise OlearmError("plot_rom: no motions")
    names = tuple(joints) if joints is not None else ms[0].joint_names
    ms = [m.select(names) for m in ms]
    fig = Figure(figsize=(max(6.0, 1.1 * len(names) + 2), 4.5), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(names))
    w = 0.8 / len(ms)
    for c, m in enumerate(ms):
        lo, hi = np.rad2deg(m.q.min(axis=0)), np.rad2deg(m.q.max(axis=0))
        pos = x + (c - (len(ms) - 1) / 2) * w
        ax.bar(pos, hi - lo, w, bottom=lo, color=f"C{c}", label=m.label or f"motion {c + 1}")
        for xp, top, span in zip(pos, hi, hi - lo, strict=True):
            ax.annotate(f"{span:.0f}", (xp, top), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [_label(n) for n in names], rotation=20, ha="right")
    ax.set_ylabel("joint angle [deg]")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    return _finish(fig, title or "Range of motion", save)
