"""Figures of harness runs (matplotlib, Agg backend; written atomically)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from graspe.atomic import write_atomic
from harness.locomotion import WalkLog, integrate_twist, trailing_mean


def save_figure_atomic(fig: plt.Figure, path: str | os.PathLike[str], dpi: int = 120) -> Path:
    """Save ``fig`` to ``path`` through a temporary file in the same folder, then close it."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or None
    try:
        return write_atomic(path, lambda f: fig.savefig(f, format=fmt, dpi=dpi, bbox_inches="tight"),
                            suffix=path.suffix)
    finally:
        plt.close(fig)


def plot_walk(log: WalkLog, path: str | os.PathLike[str], title: str = "") -> Path:
    """Top-down path (commanded, dead-reckoned, vs achieved) and the twist traces of a walk."""
    fig = plt.figure(figsize=(13, 6.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1.4))
    ax_map = fig.add_subplot(grid[:, 0])
    commanded_path = integrate_twist(log.t, log.commanded, log.xy_yaw[0])
    ax_map.plot(
        commanded_path[:, 0], commanded_path[:, 1], "--", color="tab:blue", label="commanded (integrated)"
    )
    ax_map.plot(log.xy_yaw[:, 0], log.xy_yaw[:, 1], color="tab:orange", label="achieved (base)")
    ax_map.plot(*log.xy_yaw[0, :2], "go", label="start")
    ax_map.plot(*log.xy_yaw[-1, :2], "rs", label="end")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    ax_map.grid(True, alpha=0.3)
    ax_map.legend(loc="best", fontsize=8)
    ax_map.set_title("top-down")
    dt = float(np.median(np.diff(log.t)))
    smooth = trailing_mean(log.measured, max(1, round(0.5 / dt)))
    labels = ("v_x [m/s]", "v_y [m/s]", "w_z [rad/s]")
    for k in range(3):
        ax = fig.add_subplot(grid[k, 1])
        ax.plot(log.t, log.commanded[:, k], color="tab:blue", lw=1.2, label="commanded (shaped)")
        ax.plot(log.t, log.measured[:, k], color="tab:orange", lw=0.4, alpha=0.5, label="measured")
        ax.plot(log.t, smooth[:, k], color="tab:red", lw=1.0, label="measured, 0.5 s mean")
        for start in log.segment_starts:
            ax.axvline(start, color="0.8", lw=0.6)
        ax.set_ylabel(labels[k])
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(loc="upper left", fontsize=7, ncol=3)
        if k == 2:
            ax.set_xlabel("t [s]")
    fig.suptitle(title or "walk")
    return save_figure_atomic(fig, path)
