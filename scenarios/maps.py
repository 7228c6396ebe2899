"""Top-down maps of worlds and the figure of ``graspe scenario show``."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.collections import PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle

from harness.plots import save_figure_atomic
from harness.worlds.objects import CANOPY_RGBA, DEFAULT_RGBA, Tag, WorldObject
from harness.worlds.world import World

if TYPE_CHECKING:
    from scenarios.registry import Scenario

Panel = Callable[[Any], None]
"""An extra figure panel: a callable that draws into the matplotlib axes it is given."""

# Drawing order from the ground up, and legend labels.
_LAYERS: tuple[tuple[Tag, str], ...] = (
    (Tag.GRASS, "tall grass (pliable)"),
    (Tag.PLANT, "pliable plant"),
    (Tag.BUSH, "bush (non-pliable)"),
    (Tag.ROCK, "rock"),
    (Tag.TREE, "tree trunk"),
    (Tag.LEAVES, "hanging leaves (pliable)"),
)


def _is_canopy(obj: WorldObject) -> bool:
    return obj.tag is Tag.TREE and obj.shape == "sphere"


def _outline_patch(obj: WorldObject) -> Circle | Polygon:
    x, y = obj.position[0], obj.position[1]
    if obj.shape == "box":
        hx, hy = obj.size[0], obj.size[1]
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        local = ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        corners = [(x + c * u - s * v, y + s * u + c * v) for u, v in local]
        return Polygon(corners, closed=True)
    return Circle((x, y), obj.size[0])


def plot_world_map(ax: Any, world: World, start: Sequence[float] | None = None,
                   goal: Sequence[float] | None = None, canopies: bool = True, legend: bool = True) -> Any:
    """Draw a top-down map of ``world``: semantic classes, bounds, start, goal and the straight line.

    Args:
        ax: Matplotlib axes.
        world: The world.
        start: Start (x, y[, yaw]) [m, rad]; the yaw is drawn as an arrow.
        goal: Goal (x, y) [m].
        canopies: Draw tree canopies as faint outlines.
        legend: Add the legend of classes and markers.

    Returns:
        ``ax``.
    """
    x0, x1, y0, y1 = world.bounds
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=DEFAULT_RGBA[Tag.GROUND][:3], alpha=0.18,
                           edgecolor="0.3", lw=1.0, zorder=0))
    handles: list[Any] = []
    for z, (tag, label) in enumerate(_LAYERS, start=1):
        objs = [o for o in world.objects if o.tag is tag and not _is_canopy(o)]
        if not objs:
            continue
        alpha = 0.55 if tag in (Tag.GRASS, Tag.LEAVES) else 0.95
        coll = PatchCollection([_outline_patch(o) for o in objs], facecolors=[o.rgba[:3] for o in objs],
                               edgecolors="none" if tag is not Tag.LEAVES else "darkgreen", linewidths=0.4,
                               alpha=alpha, zorder=z)
        ax.add_collection(coll)
        handles.append(Patch(facecolor=DEFAULT_RGBA[tag][:3], alpha=alpha, label=label))
    if canopies:
        crowns = [o for o in world.objects if _is_canopy(o)]
        if crowns:
            ax.add_collection(PatchCollection([_outline_patch(o) for o in crowns], facecolors="none",
                                              edgecolors=[CANOPY_RGBA[:3]], linewidths=0.6, linestyles="--",
                                              alpha=0.5, zorder=len(_LAYERS) + 1))
            handles.append(Line2D([], [], color=CANOPY_RGBA[:3], ls="--", lw=0.8, alpha=0.6,
                                  label="tree canopy (> 2.5 m)"))
    top = len(_LAYERS) + 2
    if start is not None and goal is not None:
        ax.plot([start[0], goal[0]], [start[1], goal[1]], ls=":", color="k", lw=1.2, zorder=top)
        handles.append(Line2D([], [], ls=":", color="k", label="straight line"))
    if start is not None:
        ax.plot(start[0], start[1], "o", color="tab:blue", ms=8, zorder=top + 1)
        if len(start) >= 3:
            ax.annotate("", xy=(start[0] + 1.2 * math.cos(start[2]), start[1] + 1.2 * math.sin(start[2])),
                        xytext=(start[0], start[1]), zorder=top + 1,
                        arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.5})
        handles.append(Line2D([], [], marker="o", color="tab:blue", ls="none", label="start"))
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="tab:red", ms=14, zorder=top + 1)
        handles.append(Line2D([], [], marker="*", color="tab:red", ls="none", ms=10, label="goal"))
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.2)
    if legend:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize=8,
                  frameon=False)
    return ax


def save_scenario_figure(scenario: Scenario, out_path: str | os.PathLike[str],
                         extra_panels: Sequence[Panel] = (), world: World | None = None,
                         dpi: int = 120) -> Path:
    """Write the figure of a scenario: its top-down map, then one panel per ``extra_panels`` entry.

    Args:
        scenario: The scenario.
        out_path: PNG to write (atomically).
        extra_panels: Callables ``panel(ax)`` drawing further panels (camera frame, bird's-eye LiDAR),
            laid out to the right of the map.
        world: The scenario's world if already built (default: built here).
        dpi: Resolution.

    Returns:
        The path written.
    """
    world = world if world is not None else scenario.build_world()
    x0, x1, y0, y1 = world.bounds
    map_w = min(max(5.5 * (x1 - x0) / max(y1 - y0, 1e-6), 5.0), 12.0)
    widths = [map_w] + [5.0] * len(extra_panels)
    fig, axes = plt.subplots(1, len(widths), figsize=(sum(widths), 6.4), squeeze=False,
                             gridspec_kw={"width_ratios": widths})
    plot_world_map(axes[0, 0], world, scenario.start, scenario.goal)
    axes[0, 0].set_title(f"{scenario.id}: top-down map")
    for ax, panel in zip(axes[0, 1:], extra_panels, strict=True):
        panel(ax)
    light = world.lighting.level
    fig.suptitle(f"{scenario.title} (goal {scenario.goal_distance_m:.1f} m, light {light:g})")
    return save_figure_atomic(fig, out_path, dpi=dpi)
