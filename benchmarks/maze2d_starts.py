"""Where a maze2d run's collected trajectories started, and which starts found the reward.

Reads only a run directory's `config.json` and the trajectory columns of its `summary.npz`
(committed with every benchmark run), so it works on a clean clone. For each run it prints how
far the starts lay from the goal (in maze cells along the corridors), how fast the ball moved at
the start, how many starts fell in the pruned region and the reward those found, and the reward
the trajectories collected by start distance: the check of whether a start rule spends its budget
where the reward is. For `restricted` runs (rho starts, then travel) also where the travels
were sent and how many arrived (exploration begins at the target where a travel arrives).

    python benchmarks/maze2d_starts.py benchmarks/runs/maze2d/maze2d-large-hard/td3bc-finetune+y25k/seed2 \
        benchmarks/runs/maze2d/maze2d-large-hard/td3bc-active+y25k-noterm/seed2
    python benchmarks/maze2d_starts.py RUN_DIR ... --json starts.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from activerl.experiment.run_dir import RunDir
from activerl.files import atomic_write_json, read_json
from activerl.tasks.maze_expert import plan_cells
from activerl.tasks.registry import get_task

# Start distance bins (maze cells to the goal cell): at the goal, near it, far from it.
DISTANCE_BINS = ((0, 2), (3, 5), (6, 10**6))
# Travel distance bins (maze cells from the reset to the travel target), restricted runs only.
TRAVEL_BINS = ((0, 3), (4, 7), (8, 11), (12, 10**6))


def corridor_cells(layout, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
    """Moves along the free cells from each row of `from_xy`'s cell to the same row of `to_xy`'s
    (0 within one cell)."""
    cache: dict[tuple, int] = {}
    out = np.empty(len(from_xy), np.int64)
    for k, (a, b) in enumerate(zip(layout.xy_to_cell(from_xy), layout.xy_to_cell(to_xy), strict=True)):
        pair = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
        if pair not in cache:
            cache[pair] = 0 if pair[0] == pair[1] else len(plan_cells(layout, *pair))
        out[k] = cache[pair]
    return out


def goal_distance_cells(layout, xy: np.ndarray) -> np.ndarray:
    """Moves along the free cells from each (x, y)'s cell to the goal cell (0 in the goal cell)."""
    goal_xy = layout.cell_to_xy(np.array(layout.goal_cell))
    return corridor_cells(layout, xy, np.broadcast_to(goal_xy, np.shape(xy)))


def start_summary(run_root: Path) -> dict:
    run = RunDir(run_root)
    run = RunDir(run.same_as() or run.root)  # an alias reads the run it names, as the report does
    cfg = read_json(run.root / "config.json")
    if not str(cfg["task"]).startswith("maze2d"):
        raise ValueError(f"{run.root / 'config.json'}: task {cfg['task']!r} is not a maze2d task")
    trajectories = run.load_trajectories()  # FileNotFoundError for a run without collection
    if "start_observation" not in trajectories:
        raise FileNotFoundError(f"{run.summary_path}: no trajectory start observations (no positions kept)")
    task = get_task(cfg["task"])
    obs = trajectories["start_observation"].astype(np.float64)
    returns = trajectories["episode_return"]
    dist = goal_distance_cells(task.layout, obs[:, :2])
    speed = np.hypot(obs[:, 2], obs[:, 3])
    pruned = np.asarray(task.inside_region(obs.astype(np.float32)), bool)
    bins = []
    for lo, hi in DISTANCE_BINS:
        m = (dist >= lo) & (dist <= hi)
        bins.append({"cells": [lo, hi], "starts": int(m.sum()), "share": float(m.mean()),
                     "rewarded": int((returns[m] > 0).sum()), "reward": float(returns[m].sum())})
    return {"run": str(run.root), "task": cfg["task"], "run_name": run.root.parent.name,
            "seed": int(cfg["seed"]), "trajectories": len(returns),
            "median_goal_cells": float(np.median(dist)), "median_start_speed": float(np.median(speed)),
            "pruned_share": float(pruned.mean()), "pruned_reward": float(returns[pruned].sum()),
            "known_reward": float(returns[~pruned].sum()), "rewarded": int((returns > 0).sum()),
            "reward": float(returns.sum()), "bins": bins, "travel": travel_summary(task, trajectories)}


def travel_summary(task, trajectories: dict[str, np.ndarray]) -> dict | None:
    """Under the "reach" start rule (method `restricted`) the trajectory starts at rho's reset and
    exploration begins where the travel to `travel_target` ended: how far those targets lay from
    the goal, how many lay in the pruned region (the targets are offline states), how many were
    reached (overall and by the corridor distance from the reset to the target), the share of the
    steps spent travelling, the steps explored after it, and why the trajectories ended; and the
    trajectories that did not travel (`travel_only_from_known`: the reset was unknown), their
    reward and how many of them began in the pruned region. None for the other start rules.
    `trajectories`: the summary's columns (`RunDir.load_trajectories`)."""
    if "travel_target" not in trajectories:
        return None
    travelled = ~np.isnan(trajectories["travel_target"]).all(axis=1)  # NaN rows: no travel
    if not travelled.any():
        return None
    stayed = ~travelled
    stayed_starts = trajectories["start_observation"][stayed].astype(np.float32)
    start = trajectories["start_observation"][travelled].astype(np.float64)
    target = trajectories["travel_target"][travelled].astype(np.float64)
    reached = trajectories["travel_reached"][travelled] == 1
    returns = trajectories["episode_return"][travelled]
    steps = trajectories["travel_steps"][travelled].astype(np.int64)
    lengths = trajectories["length"][travelled].astype(np.int64)
    far = corridor_cells(task.layout, start[:, :2], target[:, :2])
    bins = []
    for lo, hi in TRAVEL_BINS:
        m = (far >= lo) & (far <= hi)
        arrived = m & reached
        bins.append({"cells": [lo, hi], "travels": int(m.sum()),
                     "reached_share": float(reached[m].mean()) if m.any() else None,
                     "median_reached_steps": float(np.median(steps[arrived])) if arrived.any() else None})
    reasons = list(trajectories["stop_reason"][travelled])
    return {"trajectories": int(travelled.sum()),
            "median_goal_cells": float(np.median(goal_distance_cells(task.layout, target[:, :2]))),
            "pruned_share": float(np.mean(task.inside_region(target.astype(np.float32)))),
            "reached_share": float(reached.mean()), "reached_reward": float(returns[reached].sum()),
            "median_travel_steps": float(np.median(steps)),
            "budget_share": float(steps.sum() / lengths.sum()),
            "median_explore_steps": float(np.median(lengths - steps)),
            "stop_reasons": {r: reasons.count(r) for r in sorted(set(reasons), key=str)}, "bins": bins,
            "untravelled": int(stayed.sum()),
            "untravelled_reward": float(sum(trajectories["episode_return"][stayed].tolist())),
            "untravelled_pruned_share": (float(np.mean(task.inside_region(stayed_starts))) if stayed.any()
                                         else None)}


def format_row(s: dict) -> str:
    cells = " | ".join(f"{b['starts']} ({100 * b['share']:.0f}%), {b['reward']:.0f}" for b in s["bins"])
    return (f"| {s['run_name']} s{s['seed']} | {s['trajectories']} | {s['median_goal_cells']:.0f} | "
            f"{s['median_start_speed']:.2f} | {100 * s['pruned_share']:.0f}%, {s['pruned_reward']:.0f} | "
            f"{s['known_reward']:.0f} | {cells} | {s['rewarded']} | {s['reward']:.0f} |")


def format_travel_row(s: dict) -> str:
    def num(v, scale=1.0):
        return "-" if v is None else f"{scale * v:.0f}"

    t = s["travel"]
    reasons = ", ".join(f"{r} {n}" for r, n in t["stop_reasons"].items())
    bins = " | ".join(f"{b['travels']}, {num(b['reached_share'], 100)}%, {num(b['median_reached_steps'])}"
                      for b in t["bins"])
    return (f"| {s['run_name']} s{s['seed']} | {t['trajectories']} | {t['median_goal_cells']:.0f} | "
            f"{100 * t['pruned_share']:.0f}% | {100 * t['reached_share']:.0f}% | {t['reached_reward']:.0f} | "
            f"{t['median_travel_steps']:.0f} | {100 * t['budget_share']:.0f}% | "
            f"{t['median_explore_steps']:.0f} | {reasons} | {bins} | {t['untravelled']}, "
            f"{num(t['untravelled_pruned_share'], 100)}%, {t['untravelled_reward']:.0f} |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dirs", type=Path, nargs="+", help="maze2d run directories with a summary.npz")
    p.add_argument("--json", type=Path, help="also write the summaries here")
    args = p.parse_args()
    try:
        rows = [start_summary(d) for d in args.run_dirs]
    except (FileNotFoundError, ValueError) as e:
        sys.exit(str(e))
    bins = " | ".join(f"starts {lo}-{hi if hi < 10**6 else ''} cells, reward" for lo, hi in DISTANCE_BINS)
    print(f"| run | trajectories | median cells to goal | median start speed | in pruned region, reward "
          f"| outside it, reward | {bins} "
          f"| rewarded trajectories | reward |")
    print("|---" * (8 + len(DISTANCE_BINS)) + "|")
    for s in rows:
        print(format_row(s))
    travelled = [s for s in rows if s["travel"]]
    if travelled:  # restricted runs: where their exploration was sent
        bins = " | ".join(f"{lo}-{hi if hi < 10**6 else ''} cells: travels, reached, median steps"
                          for lo, hi in TRAVEL_BINS)
        print("\n| run | travels | median cells to goal of the targets | targets in pruned region "
              "| reached | reward of reached | median travel steps | budget on travel | median steps after "
              f"| stop reasons | {bins} | no travel: trajectories, in pruned region, reward |\n"
              + "|---" * (11 + len(TRAVEL_BINS)) + "|")
        for s in travelled:
            print(format_travel_row(s))
    if args.json:
        atomic_write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
