"""Seeing it: the meshcat arm viewer, HTML export, live view and figures like the paper's.

* :func:`show`, :func:`play`, :class:`ArmViewer`: the arm in meshcat (a thin layer over
  :class:`pinocchio.visualize.MeshcatVisualizer`), the truth as a ghost arm, force
  arrows at the modules, self-contained animated HTML (:meth:`ArmViewer.save_html`);
* :class:`LiveViewer`: rate-limited live display fed by the tracker's ``on_step``;
* :mod:`olearm.viz.plots`: joint angles (Fig. 7), estimate vs truth with ±2σ, trial
  averages (Fig. 8), range and SD (Fig. 9), range of motion;
* :mod:`olearm.cli.view`: ``olearm view`` and the files of ``olearm demo --out``.

Names are imported on first use, so ``import olearm.viz`` loads neither meshcat nor
matplotlib. See ``docs/viewer.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from olearm._package import lazy_exports

if TYPE_CHECKING:
    from olearm.viz.demo import PRIMARY_METHODS, DemoItem, write_demo_outputs
    from olearm.viz.live import LiveViewer
    from olearm.viz.motion import Motion, as_motion, read_motion_csv
    from olearm.viz.plots import (
        plot_estimate_vs_truth,
        plot_joint_angles,
        plot_range_sd,
        plot_rom,
        plot_trial_averages,
        save_figure,
        trial_means,
    )
    from olearm.viz.quick import play, show
    from olearm.viz.scene import CameraView
    from olearm.viz.viewer import ArmViewer

__all__ = [
    "PRIMARY_METHODS",
    "ArmViewer",
    "CameraView",
    "DemoItem",
    "LiveViewer",
    "Motion",
    "as_motion",
    "play",
    "plot_estimate_vs_truth",
    "plot_joint_angles",
    "plot_range_sd",
    "plot_rom",
    "plot_trial_averages",
    "read_motion_csv",
    "save_figure",
    "show",
    "trial_means",
    "write_demo_outputs",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ArmViewer": ".viewer",
        "show": ".quick",
        "play": ".quick",
        "CameraView": ".scene",
        "LiveViewer": ".live",
        "Motion": ".motion",
        "as_motion": ".motion",
        "read_motion_csv": ".motion",
        "PRIMARY_METHODS": ".demo",
        "DemoItem": ".demo",
        "write_demo_outputs": ".demo",
        "plot_estimate_vs_truth": ".plots",
        "plot_joint_angles": ".plots",
        "plot_range_sd": ".plots",
        "plot_rom": ".plots",
        "plot_trial_averages": ".plots",
        "save_figure": ".plots",
        "trial_means": ".plots",
    },
    {"main_view": "olearm.cli.view"},
)
