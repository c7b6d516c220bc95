"""The files of ``olearm demo --out``: the animated HTML of each tracked simulation, the
paper-style figures, and an index page."""

from __future__ import annotations

import html as html_lib
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from olearm._files import atomic_write_text
from olearm.arm.model import ArmModel
from olearm.errors import OlearmError
from olearm.viz.motion import as_motion
from olearm.viz.plots import (
    PAPER_JOINTS,
    plot_estimate_vs_truth,
    plot_joint_angles,
    plot_range_sd,
    plot_rom,
    plot_trial_averages,
)
from olearm.viz.viewer import ArmViewer

__all__ = ["PRIMARY_METHODS", "DemoItem", "write_demo_outputs"]

PRIMARY_METHODS = ("smoother", "ekf", "paper")
"""Preference order of the method animated and banded in the demo outputs."""

DemoItem = tuple[str, Any, Mapping[str, Any]]
"""(name, Simulation, {method: Estimate}) — one tracked simulation of the demo."""


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")
    if not s:
        raise OlearmError(f"demo item name {name!r} gives an empty file name")
    return s


def _primary(estimates: Mapping[str, Any]) -> str:
    for m in PRIMARY_METHODS:
        if m in estimates:
            return m
    return next(iter(estimates))


def _check_items(items: Sequence[DemoItem]) -> list[tuple[str, Any, dict[str, Any]]]:
    out = []
    seen: dict[str, str] = {}
    for k, item in enumerate(items):
        if not isinstance(item, tuple) or len(item) != 3:
            raise OlearmError(f"demo item {k}: expected (name, Simulation, {{method: Estimate}})")
        name, sim, ests = item
        if not hasattr(sim, "truth") or not hasattr(sim, "recording"):
            raise OlearmError(f"demo item {k} ({name}): not a Simulation")
        if not isinstance(ests, Mapping) or not ests:
            raise OlearmError(f"demo item {k} ({name}): no estimates")
        slug = _slug(str(name))
        if slug in seen:
            raise OlearmError(f"demo items '{seen[slug]}' and '{name}' give the same file names")
        seen[slug] = str(name)
        out.append((slug, sim, dict(ests)))
    return out


def _study_figures(out: Path, items: list[tuple[str, Any, dict[str, Any]]]) -> list[Path]:
    """Fig. 8 and 9 of the primary method when items repeat trials of the same subjects."""
    blocks: dict[str, list[Any]] = {}
    for _, sim, ests in items:
        subject = str(sim.truth.subject)
        if subject:
            blocks.setdefault(subject, []).append(ests[_primary(ests)])
    counts = {len(b) for b in blocks.values()}
    if not blocks or len(counts) != 1 or counts.pop() < 2:
        return []
    first = as_motion(next(iter(blocks.values()))[0])
    joints = [j for j in PAPER_JOINTS if j in first.joint_names] or list(first.joint_names)
    data = list(blocks.values())
    kw: dict[str, Any] = {"joint_names": joints, "subjects": list(blocks)}
    paths = [out / "repeatability_trial_averages.png", out / "repeatability_range_sd.png"]
    plot_trial_averages(data, save=paths[0], **kw)
    plot_range_sd(data, save=paths[1], **kw)
    return paths


def _index(out: Path, paths: list[Path]) -> Path:
    rows = []
    for p in paths:
        name = html_lib.escape(p.name)
        if p.suffix == ".html":
            rows.append(f'<li><a href="{name}">{name}</a> (animated 3-D view)</li>')
        else:
            rows.append(f'<li>{name}<br><img src="{name}" style="max-width: 100%"></li>')
    body = "\n".join(rows)
    page = (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>olearm demo</title></head>'
        f"<body><h1>olearm demo</h1><ul>\n{body}\n</ul></body></html>\n"
    )
    p = out / "index.html"
    atomic_write_text(p, page)
    return p


def write_demo_outputs(
    out_dir: str | Path,
    items: Sequence[DemoItem],
    *,
    fps: float = 30.0,
    max_animations: int | None = None,
) -> list[Path]:
    """Write the demo's viewer page and figures into a folder.

    For each item ``(name, simulation, {method: estimate})``, with ``primary`` the first
    of :data:`PRIMARY_METHODS` among its estimates (else its first method):

    * ``<name>.html``: the primary estimate animated, the truth as the ghost arm, the
      measured specific force (the recording through the simulation's true calibration)
      and gravity as arrows at the modules; self-contained, opens from the file;
    * ``<name>_angles.png``: the primary estimate's joint angles over time (Fig. 7);
    * ``<name>_vs_truth.png``: the primary estimate with its ±2σ band against the truth,
      the other methods as thin lines, RMSE in the legends;
    * ``<name>_rom.png``: range of motion per joint, truth and every method.

    When the items hold the same number (at least 2) of trials of each subject
    (``simulation.truth.subject``), also ``repeatability_trial_averages.png`` (Fig. 8) and
    ``repeatability_range_sd.png`` (Fig. 9) of the primary method on the paper's four
    joints. Finally ``index.html`` links everything.

    Args:
        out_dir: the folder (created if needed).
        items: the tracked simulations; names must give distinct file names.
        fps: animation frame rate [Hz].
        max_animations: write HTML for at most this many items (each is ~2-3 MB for
            10 s); None for all.

    Returns:
        The files written, index.html last.

    Raises:
        OlearmError: malformed items, estimates whose joints are not the arm's.
    """
    out = Path(out_dir)
    checked = _check_items(items)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for k, (slug, sim, ests) in enumerate(checked):
        primary = _primary(ests)
        cal = sim.truth.calibration
        truth = as_motion(sim, "truth")
        if max_animations is None or k < max_animations:
            arm = ArmModel.default(cal.side, lengths=cal.lengths)
            with ArmViewer(arm) as viewer:
                meas = cal.apply(sim.recording)
                viewer.animate(ests[primary], truth, specific_force=meas, gravity=True, fps=fps)
                paths.append(viewer.save_html(out / f"{slug}.html", f"olearm: {slug}"))
        est = as_motion(ests[primary], primary)
        others = [as_motion(e, m) for m, e in ests.items() if m != primary]
        title = f"{slug}: {primary}"
        paths.append(out / f"{slug}_angles.png")
        plot_joint_angles(est, title=f"{title}, joint angles", save=paths[-1])
        paths.append(out / f"{slug}_vs_truth.png")
        plot_estimate_vs_truth(est, truth, others=others, title=f"{title} vs truth", save=paths[-1])
        paths.append(out / f"{slug}_rom.png")
        rom = {"truth": truth, **{m: as_motion(e, m) for m, e in ests.items()}}
        plot_rom(rom, title=f"{slug}: range of motion", save=paths[-1])
    paths += _study_figures(out, checked)
    paths.append(_index(out, paths))
    return paths
