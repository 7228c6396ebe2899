"""Figures of a sweep: top-down trajectories per scenario and method (as the paper's Fig. 5)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from harness.plots import save_figure_atomic
from scenarios.sweep import record_label

METHOD_COLOURS = {"dwa": "tab:orange", "graspe-no-agnn": "tab:purple",
                  "graspe-no-reliability": "tab:cyan", "graspe": "tab:red",
                  "graspe-prior-no-agnn": "tab:olive", "graspe-prior-no-reliability": "tab:brown",
                  "graspe-prior": "tab:green", "graspe-prior-wide": "tab:pink",
                  "graspe-prior-tagged": "tab:blue", "graspe-prior-tagged-no-agnn": "tab:gray",
                  "graspe-prior-tagged-no-reliability": "darkgoldenrod", "graspe-prior-camera": "navy",
                  "graspe-prior-camera-no-agnn": "dimgray", "graspe-prior-camera-no-reliability": "goldenrod"}


def plot_trajectories(scenario_id: str, records: Sequence[dict[str, Any]], out: str | Path) -> Path:
    """The scenario's map with every episode's true trajectory, coloured by method; failures end in x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scenarios.maps import plot_world_map
    from scenarios.registry import get_scenario

    scenario = get_scenario(scenario_id)
    fig, ax = plt.subplots(figsize=(10, 6.5))
    plot_world_map(ax, scenario.build_world(), scenario.start, scenario.goal, legend=False)
    seen: set[str] = set()
    for r in records:
        traj = r.get("trajectory") or []
        if len(traj) < 2:
            continue
        xs, ys = zip(*traj, strict=True)
        colour = METHOD_COLOURS.get(r["method"], "black")
        name = record_label(r)  # another planner: the method's colour, dashed
        style = "-" if name == r["method"] else "--"
        label = None if name in seen else name
        seen.add(name)
        ax.plot(xs, ys, color=colour, ls=style, lw=1.4, alpha=0.8, label=label)
        if not r["success"]:
            ax.plot(xs[-1], ys[-1], "x", color=colour, ms=8, mew=2)
    ax.set_title(f"{scenario.id}: {scenario.title} (x: failed episode end)")
    if seen:
        ax.legend(loc="upper left", fontsize=8)
    return save_figure_atomic(fig, Path(out))


def plot_prediction_overlays(scenario_ids: Sequence[str], method: str, out: str | Path,
                             models_dir: str | None = None, seed: int = 0) -> Path:
    """Camera frames at each scenario's start with candidate arcs coloured by the method's min(E_hat)
    (green: predicted traversable at e_th, red: not), as the paper's Fig. 4."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from graspe.fusion.trajectory_image import TrajectoryRasteriser
    from graspe.params import GraphParams, PlannerParams
    from harness.sim_base import SimConfig
    from harness.sim_world import SimWorld
    from scenarios.registry import get_scenario
    from scenarios.runner import load_predictor

    predictor = load_predictor(method, models_dir)
    if predictor is None:
        from harness.errors import HarnessError

        raise HarnessError(f"method {method!r} has no predictor to overlay")
    graph, e_th = GraphParams(), PlannerParams().e_th
    cand = np.stack([np.full(9, 0.8), np.linspace(-0.8, 0.8, 9)], axis=1)
    fig, axes = plt.subplots(1, len(scenario_ids), figsize=(4.2 * len(scenario_ids), 3.6), squeeze=False)
    for ax, sid in zip(axes[0], scenario_ids, strict=True):
        scenario = get_scenario(sid)
        sim = SimConfig(robot="spot", mode="ideal", start_xy_yaw=scenario.start, seed=seed)
        with SimWorld(scenario.build_world(), sim, seed=seed) as env:
            # walk straight for a while so the frame shows the scenario's feature ahead
            from graspe.interfaces import VelocityCommand

            for _ in range(40):
                env.send(VelocityCommand(0.8, 0.0, 0.0, env.now() + 0.6))
                env.run_for(0.1)
            obs = env.observe()
        if obs.camera is None:
            continue
        pred = predictor.predict(obs, cand)
        e_min = pred.e_hat.min(axis=1)
        cam = obs.camera
        rast = TrajectoryRasteriser(cam.intrinsics, cam.mount, cam.intrinsics.width, cam.intrinsics.height,
                                    graph.horizon, graph.step_dt_s)
        masks = rast.render(cand) > 0
        img = cam.image.astype(np.float32) / 255.0
        for k in np.argsort(e_min):
            colour = np.array([0.1, 0.9, 0.1]) if e_min[k] >= e_th else np.array([0.95, 0.1, 0.1])
            img[masks[k]] = 0.6 * img[masks[k]] + 0.4 * colour
        ax.imshow(img)
        ax.set_title(f"{sid}\nr_img {pred.r_img:.2f}, r_point {pred.r_point:.2f}", fontsize=9)
        ax.axis("off")
    fig.suptitle(f"{method}: candidate arcs, green = min(E_hat) >= {e_th}", fontsize=10)
    return save_figure_atomic(fig, Path(out))
