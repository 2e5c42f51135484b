"""The paper's epsilon / beta choice as a heat map: the active method's final score over a grid of
exploration settings (epsilon: how often the most uncertain candidate action replaces pi(s); beta:
the candidates' noise scale), one panel per task.

A task gets a map where its `active` runs (any variant) span at least two epsilons and two betas;
each cell is the seed mean of the runs with that (epsilon, beta), read from the runs' own
`config.json` (`agent.epsilon`, `agent.noise_scale`), and says how many seeds it holds. Cells of the
grid that were not run stay blank.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from activerl.report.maze_plot import save_figure  # noqa: E402
from activerl.report.runs import RunRecord  # noqa: E402
from activerl.report.stats import curve_from_runs, final_score  # noqa: E402

METHOD = "active"
PANEL = 3.6  # [inches]


def exploration_cells(by_label: dict[str, list[RunRecord]], key: str = "score_mean",
                      method: str = METHOD) -> dict[tuple[float, float], list[float]]:
    """(epsilon, beta) -> the final `key` of each of `method`'s runs made with them: per method
    label, the task tables' final score (`stats.final_score`, at the last epoch all its seeds
    reached), runs without the score left out."""
    cells: dict[tuple[float, float], list[float]] = {}
    for runs in by_label.values():
        by_setting: dict[tuple[float, float], list[RunRecord]] = {}
        for run in runs:
            agent = run.config.get("agent", {})
            eps, beta = agent.get("epsilon"), agent.get("noise_scale")
            if run.method == method and eps is not None and beta is not None and run.metrics:
                by_setting.setdefault((float(eps), float(beta)), []).append(run)
        for setting, same in by_setting.items():
            finals = final_score(curve_from_runs(same, key))
            finals = [float(x) for x in finals if np.isfinite(x)]
            if finals:
                cells.setdefault(setting, []).extend(finals)
    return cells


def spans_a_grid(cells: dict) -> bool:
    """At least two epsilons and two betas: a map, not a line."""
    return len({e for e, _ in cells}) >= 2 and len({b for _, b in cells}) >= 2


def exploration_table(cells: dict) -> str:
    """Markdown: rows epsilon, columns beta, each cell mean +- std (seeds)."""
    eps = sorted({e for e, _ in cells})
    betas = sorted({b for _, b in cells})
    lines = ["| epsilon \\ beta | " + " | ".join(f"{b:g}" for b in betas) + " |",
             "|---|" + "---|" * len(betas)]
    for e in eps:
        row = []
        for b in betas:
            v = np.asarray(cells.get((e, b), []))
            row.append("" if v.size == 0 else f"{v.mean():.1f} ± {v.std():.1f} ({v.size})")
        lines.append(f"| {e:g} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def exploration_heatmap_figure(cells_by_task: dict[str, dict], path, ylabel: str) -> None:
    """One heat map per task: rows epsilon (ascending downwards), columns beta; each cell the seed
    mean of the final score, written with its seed count."""
    if not cells_by_task:
        raise ValueError(f"{path}: no task has active runs over two epsilons and two betas")
    tasks = sorted(cells_by_task)
    fig, axes = plt.subplots(1, len(tasks), figsize=(PANEL * len(tasks) + 0.6, PANEL), squeeze=False,
                             layout="constrained")
    for ax, task in zip(axes[0], tasks, strict=True):
        cells = cells_by_task[task]
        eps = sorted({e for e, _ in cells})
        betas = sorted({b for _, b in cells})
        grid = np.full((len(eps), len(betas)), np.nan)
        counts = np.zeros_like(grid, dtype=int)
        for (e, b), values in cells.items():
            grid[eps.index(e), betas.index(b)] = np.mean(values)
            counts[eps.index(e), betas.index(b)] = len(values)
        image = ax.imshow(grid, cmap="viridis", aspect="auto")
        finite = grid[np.isfinite(grid)]
        mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
        for i in range(len(eps)):
            for j in range(len(betas)):
                if counts[i, j]:
                    ax.text(j, i, f"{grid[i, j]:.1f}\n({counts[i, j]})", ha="center", va="center", fontsize=8,
                            color="black" if grid[i, j] > mid else "white")
        ax.set_xticks(range(len(betas)), [f"{b:g}" for b in betas])
        ax.set_yticks(range(len(eps)), [f"{e:g}" for e in eps])
        ax.set_xlabel("beta (candidate-action noise)")
        ax.set_ylabel("epsilon")
        ax.set_title(task, fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.8, label=ylabel)
    fig.suptitle("active: final score over the exploration settings (seed mean, seeds)", fontsize=10)
    save_figure(fig, path)
