"""Learning curves (score vs online environment steps, seed mean and spread), bar plots and
performance profiles."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from activerl.report.maze_plot import save_figure  # noqa: E402
from activerl.report.stats import Curve, final_score, last_two_score  # noqa: E402


def learning_curves_figure(curves_by_task: dict[str, dict[str, Curve]], path, ylabel: str) -> None:
    """One panel per task; per method the seed mean with a band of one standard deviation."""
    tasks = sorted(curves_by_task)
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.8), squeeze=False)
    offline_styles = ("--", ":", "-.")  # one per offline-only method (BC, TD3+BC, ...)
    for ax, task in zip(axes[0], tasks, strict=True):
        n_offline = 0
        for label, c in curves_by_task[task].items():
            if len(c.env_steps) < 2:
                style = offline_styles[n_offline % len(offline_styles)]
                ax.axhline(c.mean[0], linestyle=style, linewidth=1.2, label=f"{label}", color="0.35")
                n_offline += 1
                continue
            mean, std = c.scores.mean(0), c.scores.std(0)
            (line,) = ax.plot(c.env_steps, mean, marker="o", markersize=3,
                              label=f"{label} (n={len(c.scores)})")
            ax.fill_between(c.env_steps, mean - std, mean + std, alpha=0.2, color=line.get_color())
        ax.set_title(task, fontsize=10)
        ax.set_xlabel("online environment steps")
        # 5k, 10k, ...: full numbers every 5,000 steps run into each other
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v else "0"))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        # below the panel, so that many rows do not cover the curves
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    save_figure(fig, path)


def bar_figure(curves_by_task: dict[str, dict[str, Curve]], path, ylabel: str) -> None:
    """Per task, bars of the final and last-two-epoch scores (seed mean, std as error bars)."""
    tasks = sorted(curves_by_task)
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        labels = list(curves_by_task[task])
        x = np.arange(len(labels))
        kinds = (("final", final_score), ("last-2 mean", last_two_score))
        for offset, (name, pick) in zip((-0.2, 0.2), kinds, strict=True):
            vals = [pick(curves_by_task[task][lb]) for lb in labels]
            ax.bar(x + offset, [v.mean() for v in vals], width=0.4, yerr=[v.std() for v in vals], capsize=3,
                   label=name)
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.set_title(task, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    save_figure(fig, path)


def performance_profile_figure(profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                               taus: np.ndarray, path, xlabel: str, title: str) -> None:
    """Performance profiles: per method the fraction of runs (all seeds of all tasks) scoring above
    each threshold, with its 95% interval as a band (`profiles`: label -> (profile, low, high))."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for label, (profile, low, high) in profiles.items():
        (line,) = ax.plot(taus, profile, linewidth=1.8, label=label)
        ax.fill_between(taus, low, high, alpha=0.15, color=line.get_color())
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of runs with score > threshold")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    save_figure(fig, path)
