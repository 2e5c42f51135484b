"""The paper's roundabout figure, on highway-env: the road, the offline trajectories, the 8
candidate starts on the ring coloured by their uncertainty after the offline phase, and one panel
per method with where its collected trajectories went.

The road is drawn from the env's own road network (every lane, sampled along its length), the
positions from a run's compact summary (`RunDir.load_positions`, `RunDir.load_candidate_uncertainty`).
Coordinates are highway-env's, x east and y south: the y axis is flipped so that north is up.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402

from activerl.experiment.run_dir import Positions  # noqa: E402
from activerl.report.maze_plot import draw_positions, save_figure  # noqa: E402
from activerl.report.trajectories import draw_collected, epoch_colorbar, subsample  # noqa: E402
from activerl.tasks.roundabout import CANDIDATE_DRAWS  # noqa: E402
from activerl.tasks.roundabout_env import EXITS, RING_POINTS, ring_waypoint  # noqa: E402

LANE_SPACING = 1.0  # [m] between the samples of a lane's outline
EXIT_LABEL_AT = 12.0  # [m] along an exit's first lane: where its name and reward are written
MARGIN = 10.0  # [m] around everything drawn
EPOCH_CMAP = "viridis"  # as `trajectories.draw_collected`
PANEL_WIDTH = 4.6  # [inches]


def lane_outlines(network, spacing: float = LANE_SPACING) -> list[np.ndarray]:
    """Every lane of the road network as a closed outline [K, 2]: its left edge sampled every
    `spacing` metres along its length, then its right edge back."""
    outlines = []
    for lane in network.lanes_list():
        s = np.linspace(0.0, lane.length, max(2, int(np.ceil(lane.length / spacing)) + 1))
        half = np.array([lane.width_at(x) / 2 for x in s])
        left = np.array([lane.position(x, -h) for x, h in zip(s, half, strict=True)])
        right = np.array([lane.position(x, h) for x, h in zip(s, half, strict=True)])
        outlines.append(np.concatenate([left, right[::-1]]))
    return outlines


def ring_points_xy(network) -> np.ndarray:
    """The 8 candidate starts [RING_POINTS, 2] (`ring_waypoint`, point k at polar angle 90 - 45k)."""
    points = []
    for k in range(RING_POINTS):
        w = ring_waypoint(k)
        points.append(network.get_lane(w["lane"]).position(w["longitudinal"], w["lateral"]))
    return np.array(points)


def ring_point_means(uncertainty: np.ndarray, source: str) -> np.ndarray:
    """Each ring point's mean over its CANDIDATE_DRAWS traffic draws: rho-hat's row i belongs to
    point i // CANDIDATE_DRAWS (`RoundaboutTask.candidate_pool`). -> [RING_POINTS]"""
    u = np.asarray(uncertainty, np.float64)
    expected = RING_POINTS * CANDIDATE_DRAWS
    if u.shape != (expected,):
        raise ValueError(f"{source}: expect {expected} candidate uncertainties ({RING_POINTS} ring points x "
                         f"{CANDIDATE_DRAWS} traffic draws, rho-hat's rows), actually: shape {u.shape}")
    return u.reshape(RING_POINTS, CANDIDATE_DRAWS).mean(axis=1)


def exit_labels(network) -> dict[str, np.ndarray]:
    """Where each exit's name goes: EXIT_LABEL_AT metres along its first lane (centre line)."""
    out = {}
    for name, (lanes, _) in EXITS.items():
        first = next(edge for edge in sorted(lanes) if edge[0] not in {b for _, b in lanes})
        out[name] = network.get_lane((*first, 0)).position(EXIT_LABEL_AT, 0.0)
    return out


def draw_road(ax, network) -> None:
    """The lanes as grey surfaces, and each exit's name and reward beside the ring."""
    ax.add_collection(PolyCollection(lane_outlines(network), facecolors="0.88", edgecolors="0.7",
                                     linewidths=0.3, zorder=0))
    for name, (x, y) in exit_labels(network).items():
        reward = EXITS[name][1]
        ax.text(x, y, f"{name}\n{reward:+g}" if reward else f"{name}\n0", ha="center", va="center",
                fontsize=7, color="0.2", zorder=8, clip_on=True,
                fontweight="bold" if name == "west" else "normal")


def _uncertainty_norm(values: np.ndarray) -> Normalize:
    """A log scale where the points' means span more than a decade (as the maze maps), else linear."""
    lo, hi = float(values.min()), float(values.max())
    return LogNorm(lo, hi) if lo > 0 and hi > 10 * lo else Normalize(lo, hi)


def _extent(points: list[np.ndarray]) -> tuple[float, float, float, float]:
    xy = np.concatenate([p for p in points if len(p)])
    (x0, y0), (x1, y1) = xy.min(axis=0) - MARGIN, xy.max(axis=0) + MARGIN
    return float(x0), float(x1), float(y0), float(y1)


def roundabout_figure(task, offline_xy: np.ndarray, ring_uncertainty: np.ndarray | None,
                      uncertainty_label: str, panels: list[tuple[str, list[Positions]]], path, title: str,
                      max_offline_points: int = 20_000) -> None:
    """Left: the road, the offline positions (grey) and the ring points coloured by
    `ring_uncertainty` ([RING_POINTS * CANDIDATE_DRAWS] candidate uncertainties, None: drawn
    uncoloured), with a colour bar saying whose model (`uncertainty_label`). Then one panel per
    (title, epochs' positions): the collected paths coloured by epoch, their starts in red."""
    if not panels:
        raise ValueError(f"{path}: no method's collected positions to draw")
    env = task.make_env()
    network = env.road.network
    env.close()
    offline = subsample(np.asarray(offline_xy, np.float32), max_offline_points)
    ring = ring_points_xy(network)
    labels = np.array(list(exit_labels(network).values()))
    x0, x1, y0, y1 = _extent([offline, ring, labels, *(p.xy for _, epochs in panels for p in epochs)])
    height = float(np.clip(PANEL_WIDTH * (y1 - y0) / (x1 - x0), 3.0, 2.5 * PANEL_WIDTH)) + 1.2  # + bars
    fig, axes = plt.subplots(1, 1 + len(panels), figsize=(PANEL_WIDTH * (1 + len(panels)), height),
                             squeeze=False, sharex=True, sharey=True, layout="constrained")
    axes = axes[0]
    for ax in axes:
        draw_road(ax, network)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y1, y0)  # y points south: north up
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])

    ax = axes[0]
    draw_positions(ax, offline, c="0.35", s=0.8, alpha=0.3)
    ax.set_title(f"offline data ({len(offline_xy):,} steps)\nand the {RING_POINTS} candidate starts",
                 fontsize=9)
    if ring_uncertainty is None:
        ax.scatter(ring[:, 0], ring[:, 1], s=90, facecolors="white", edgecolors="black", zorder=9)
        ax.set_xlabel("no candidate uncertainty recorded", fontsize=8)
    else:
        means = ring_point_means(ring_uncertainty, source=uncertainty_label)
        dots = ax.scatter(ring[:, 0], ring[:, 1], c=means, cmap="plasma", norm=_uncertainty_norm(means),
                          s=90, edgecolors="black", linewidths=0.8, zorder=9)
        fig.colorbar(dots, ax=ax, location="bottom", shrink=0.9, pad=0.02,
                     label=f"mean state uncertainty of a point's {CANDIDATE_DRAWS} candidates\n"
                           f"after the offline phase ({uncertainty_label})")

    most_epochs = max(len(epochs) for _, epochs in panels)
    for ax, (name, epochs) in zip(axes[1:], panels, strict=True):
        draw_positions(ax, offline, c="0.75", s=0.4, alpha=0.2)
        ax.scatter(ring[:, 0], ring[:, 1], s=40, facecolors="none", edgecolors="black", linewidths=0.8,
                   zorder=8)
        draw_collected(ax, epochs, cmap=EPOCH_CMAP, num_colours=most_epochs)  # one scale for every panel
        steps = sum(p.steps for p in epochs)
        ax.set_title(f"{name}\n{steps:,} collected steps over {len(epochs)} epochs", fontsize=9)
    axes[1].legend(loc="lower left", fontsize=7)
    epoch_colorbar(fig, axes[1:], most_epochs, EPOCH_CMAP, location="bottom", shrink=0.5, pad=0.02)
    fig.suptitle(title, fontsize=11, y=1.04)  # above the panel titles (constrained layout overlaps them)
    save_figure(fig, path)
