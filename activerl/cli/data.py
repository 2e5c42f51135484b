"""`activerl data list | make TASK | show TASK`: the tasks and their generated datasets.

Datasets are cached under `$ACTIVERL_DATA_DIR/minari` (default `~/.cache/activerl/minari`), as
Minari datasets any Minari client can load with `MINARI_DATASETS_PATH` set to that directory.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated

import tyro


@dataclasses.dataclass(frozen=True)
class List:
    """Print every task, one line each."""


@dataclasses.dataclass(frozen=True)
class Make:
    """Generate a task's full dataset (and its pruned one) into the cache, if missing."""

    task: tyro.conf.Positional[str]  # task name, e.g. maze2d-large-hard
    num_samples: int | None = None  # size of the generated full dataset (default: D4RL's)
    seed: int = 0  # generator seed
    force: bool = False  # regenerate even if the cached dataset exists
    # processes generating the data, each single-threaded (the roundabout's and the antmaze's
    # generators; a stopped generation resumes from its finished shards when run again)
    workers: int = 1


@dataclasses.dataclass(frozen=True)
class Show:
    """Write a PNG of the maze with the dataset's coverage, the pruned region and the goal."""

    task: tyro.conf.Positional[str]  # task name, e.g. maze2d-large-hard
    num_samples: int | None = None  # size of the generated full dataset (default: D4RL's)
    seed: int = 0  # generator seed
    out: Path | None = None  # PNG path (default: <task>.png in the current directory)
    max_points: int = 200_000  # positions drawn (a seeded subsample beyond this)


Command = (Annotated[List, tyro.conf.subcommand("list")]
           | Annotated[Make, tyro.conf.subcommand("make")]
           | Annotated[Show, tyro.conf.subcommand("show")])


def _list() -> int:
    from activerl.tasks import get_task, task_names

    for name in task_names():
        print(get_task(name).describe())
    return 0


def _make(cmd: Make) -> int:
    import shutil

    from activerl.datasets import minari_io
    from activerl.tasks import get_task

    if cmd.workers < 1:
        raise ValueError(f"Expect `--workers` to be at least 1, actually: {cmd.workers}")
    task = get_task(cmd.task, num_samples=cmd.num_samples, seed=cmd.seed)
    if cmd.workers > 1 and not task.parallel_generation:
        raise ValueError(f"`--workers {cmd.workers}`: {task.name}'s generator ({task.family}) runs in one "
                         f"process; the roundabout's, the antmaze's and the Go1's run in several")
    if cmd.force:
        for dataset_id in {task.dataset_id, task.full_dataset_id}:
            shutil.rmtree(minari_io.dataset_path(dataset_id, task.data_root), ignore_errors=True)
    full = task.full_dataset(workers=cmd.workers) if task.parallel_generation else task.full_dataset()
    data = task.offline_dataset()
    print(f"{task.full_dataset_id}: {len(full):,} transitions")
    if task.dataset_id != task.full_dataset_id:
        print(f"{task.dataset_id}: {len(data):,} transitions after pruning")
    print(f"stored under {task.data_root} (MINARI_DATASETS_PATH for other Minari clients)")
    return 0


def _show(cmd: Show) -> int:
    import matplotlib.pyplot as plt
    import numpy as np

    from activerl.report.maze_plot import draw_goal, draw_maze, draw_positions, draw_region, save_figure
    from activerl.tasks import get_task

    task = get_task(cmd.task, num_samples=cmd.num_samples, seed=cmd.seed)
    view = task.maze_view()
    if view is None and task.family != "go1":
        raise ValueError(f"`data show` draws maze tasks (maze2d, antmaze) and the go1 terrains; "
                         f"{task.name} is {task.family}")
    data = task.offline_dataset()
    xy = task.trajectory_positions(data)
    out = Path(cmd.out) if cmd.out is not None else Path(f"{task.name}.png")
    if view is None:  # go1: the three terrains, the flat-ground data on the one it was recorded on
        from activerl.report.terrain_plot import terrain_figure
        from activerl.tasks.go1 import DATA_TERRAIN

        terrain_figure(task.collection_terrain, xy, [], out, title=f"{task.name}: {len(data):,} transitions",
                       max_offline_points=cmd.max_points, data_terrain=DATA_TERRAIN)
        print(f"wrote {out}")
        return 0
    if len(xy) > cmd.max_points:
        xy = xy[np.sort(np.random.default_rng(0).choice(len(xy), cmd.max_points, replace=False))]
    layout = view.layout
    fig, ax = plt.subplots(figsize=(0.6 * layout.shape[1] + 1, 0.6 * layout.shape[0] + 1))
    draw_maze(ax, layout)
    draw_positions(ax, view.layout_xy(xy), s=0.5, alpha=0.15)
    draw_region(ax, layout, view.region)
    draw_goal(ax, view.goal_xy)
    ax.set_title(f"{task.name}: {len(data):,} transitions", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.02), fontsize=7, frameon=False)
    save_figure(fig, out)
    print(f"wrote {out}")
    return 0


def main(argv: list[str]) -> int:
    cmd = tyro.cli(Command, args=argv, prog="activerl data")
    try:
        if isinstance(cmd, List):
            return _list()
        if isinstance(cmd, Make):
            return _make(cmd)
        return _show(cmd)
    except (ValueError, FileNotFoundError) as e:
        print(f"activerl data: {e}", file=sys.stderr)
        return 2
