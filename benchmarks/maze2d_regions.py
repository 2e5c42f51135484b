"""How a pruned maze2d run fares in the offline data's own region and in the pruned one.

On the pruned tasks the offline data covers only the maze outside the pruned region (here "the
data's region"), and the goal lies inside the pruned one. An evaluation episode that starts in the
data's region must leave it to score, and the offline data holds no transition that does (every
episode is cut at its first entry into the pruned region). Two readings per run:

- evaluation: the mean score over the last `--last` epochs of the episodes that started in the
  data's region, and of those that started in the pruned region. The starts are rebuilt from the
  evaluation seeds (the env's reset only; no policy is run), so this reads `metrics.jsonl` alone;
- collection (from `collected/epoch_*.npz`, the full transitions a run keeps locally; they are
  not committed, so committed runs show only the evaluation): the share of
  collected steps in the data's region, the steps that cross out of it, and the trajectories
  that are in it at some step and earn reward later ("out to the goal": whole demonstrations
  of leaving the data's region for the goal; the learner can also stitch them from pieces);
  and how evenly the collected steps in the pruned region spread over its cells (the effective
  number of cells: exp of the entropy of the steps' cell distribution; as many as the region's
  free cells when every cell holds as many steps) and the share of steps slower than 0.5 (a ball
  held against a wall or at rest): an exploration that stays near the policy's actions can spend
  its budget in a few cells.

    python benchmarks/maze2d_regions.py benchmarks/runs/maze2d/maze2d-large-hard/td3bc-I+U+y25k-noterm/seed*
    python benchmarks/maze2d_regions.py RUN_DIR ... --last 4 --json regions.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from activerl.experiment.evaluation import reset_seed
from activerl.experiment.loop import eval_seed
from activerl.experiment.run_dir import RunDir
from activerl.files import atomic_write_json, read_json, read_jsonl
from activerl.tasks.registry import get_task

# A collected step slower than this (maze units per second; the velocity limit is 5) counts as slow.
SLOW_SPEED = 0.5


def evaluation_starts(task, seed: int, epoch: int, n_episodes: int) -> np.ndarray:
    """The first observations [n_episodes, obs_dim] of epoch `epoch`'s evaluation of a run seeded
    `seed` (the seeds `evaluate_episodes` resets its episodes with)."""
    env = task.make_env()
    try:
        return np.stack([env.reset(seed=reset_seed(eval_seed(seed, epoch), i))[0] for i in range(n_episodes)])
    finally:
        env.close()


def out_to_reward(in_data_region: np.ndarray, rewards: np.ndarray, episode_ids: np.ndarray) -> int:
    """Trajectories (by episode id) with a step in the data's region followed by a rewarded step."""
    count = 0
    for episode in np.unique(episode_ids):
        mine = episode_ids == episode
        inside, rewarded = np.flatnonzero(in_data_region[mine]), np.flatnonzero(rewards[mine] > 0)
        count += bool(len(inside) and len(rewarded) and rewarded[-1] > inside[0])
    return count


def effective_cells(cells: np.ndarray) -> float | None:
    """exp(entropy) of the distribution of rows of `cells` [n, 2]: the number of equally visited
    cells that spread as evenly (None for no rows)."""
    if not len(cells):
        return None
    _, counts = np.unique(cells, axis=0, return_counts=True)
    p = counts / counts.sum()
    return float(np.exp(-(p * np.log(p)).sum()))


def pruned_free_cells(task, grid: int = 20) -> int:
    """The free maze cells that the (task's, not None) pruned region reaches: any point of the
    cell's unit square inside it, tested on a grid x grid lattice of points in the square. A
    region edge can cut a cell (large-easy's y > 7 halves the cells of column 7), and a collected
    step in the region counts in its own cell, so counting only the cells whose centre is inside
    would undercount the cells the steps can spread over."""
    offsets = (np.arange(grid) + 0.5) / grid - 0.5
    dx, dy = np.meshgrid(offsets, offsets)
    centres = task.layout.cell_to_xy(np.array(task.layout.free_cells))  # [cells, 2]
    points = centres[:, None, :] + np.stack([dx.ravel(), dy.ravel()], axis=-1)[None]
    return int(task.region.contains(task.layout, points).any(axis=1).sum())


def region_summary(run_root: Path, last: int = 8) -> dict:
    if last < 1:
        raise ValueError(f"Expect `last` >= 1 epochs, actually: {last}")
    run = RunDir(run_root)
    run = RunDir(run.same_as() or run.root)  # an alias reads the run it names, as the report does
    cfg = read_json(run.root / "config.json")
    task = get_task(cfg["task"])
    if getattr(task, "region", None) is None:
        raise ValueError(f"{run.root / 'config.json'}: task {cfg['task']!r} has no pruned region")
    if not run.metrics_path.is_file():
        raise FileNotFoundError(f"{run.metrics_path}: no metrics (an unfinished run?)")
    lines = read_jsonl(run.metrics_path)
    data_scores, pruned_scores = [], []
    for line in lines[1:][-last:]:  # line 0: the offline policy
        scores = np.asarray(line["scores"], np.float64)
        starts = evaluation_starts(task, int(cfg["seed"]), int(line["epoch"]), len(scores))
        pruned = np.asarray(task.inside_region(starts.astype(np.float32)), bool)
        data_scores += list(scores[~pruned])
        pruned_scores += list(scores[pruned])
    out = {"run": str(run.root), "run_name": run.root.parent.name, "seed": int(cfg["seed"]),
           "epochs": min(last, len(lines) - 1), "final": float(lines[-1]["score_mean"]),
           "eval_data_region": _mean(data_scores), "eval_pruned_region": _mean(pruned_scores),
           "eval_data_region_episodes": len(data_scores), "collected_steps": 0}
    files = sorted((run.root / "collected").glob("epoch_[0-9][0-9][0-9].npz"))
    if files:
        steps = crossings = out_trajectories = in_data = slow = 0
        pruned_cells = []
        for f in files:
            z = np.load(f)
            obs = z["observations"].astype(np.float32)
            here = ~np.asarray(task.inside_region(obs), bool)
            there = ~np.asarray(task.inside_region(z["next_observations"].astype(np.float32)), bool)
            steps += len(here)
            in_data += int(here.sum())
            crossings += int((here & ~there).sum())
            out_trajectories += out_to_reward(here, z["rewards"], z["episode_ids"])
            slow += int((np.linalg.norm(obs[:, 2:4], axis=1) < SLOW_SPEED).sum())
            pruned_cells.append(np.asarray(task.layout.xy_to_cell(obs[~here, :2])).reshape(-1, 2))
        out.update(collected_steps=steps, data_region_share=in_data / steps, crossings_out=crossings,
                   out_to_reward=out_trajectories, slow_share=slow / steps,
                   pruned_cells_effective=effective_cells(np.concatenate(pruned_cells)),
                   pruned_cells_free=pruned_free_cells(task))
    return out


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def format_row(s: dict) -> str:
    def num(v):
        return "-" if v is None else f"{v:.1f}"

    collected = (f"{100 * s['data_region_share']:.0f}% | {s['crossings_out']} | {s['out_to_reward']} | "
                 f"{num(s['pruned_cells_effective'])} of {s['pruned_cells_free']} | "
                 f"{100 * s['slow_share']:.0f}%"
                 if s["collected_steps"] else "- | - | - | - | -")
    return (f"| {s['run_name']} s{s['seed']} | {s['final']:.1f} | {num(s['eval_data_region'])} "
            f"({s['eval_data_region_episodes']}) | {num(s['eval_pruned_region'])} | {collected} |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+", help="pruned maze2d run directories")
    p.add_argument("--last", type=int, default=8, help="evaluation epochs read, counted from the end")
    p.add_argument("--json", type=Path, help="also write the summaries here")
    args = p.parse_args()
    try:
        rows = [region_summary(d, args.last) for d in args.run_dirs]
    except (FileNotFoundError, ValueError) as e:
        sys.exit(str(e))
    columns = ["run", "final", f"eval from the data's region, last {args.last} epochs (episodes)",
               "eval from the pruned region", "collected steps in the data's region", "crossings out of it",
               "trajectories out to the goal", "pruned region's cells, effective",
               f"steps slower than {SLOW_SPEED}"]
    print("\n".join(["| " + " | ".join(columns) + " |", "|---" * len(columns) + "|", *map(format_row, rows)]))
    if args.json:
        atomic_write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
