"""Reproduce the paper's locomotion rows (Table 1: halfcheetah / hopper / walker2d, random and
medium, 30% of the trajectories) under a CPU protocol, in resumable parts.

    python benchmarks/locomotion_table.py --seeds 0 1 2 --dry-run      # list the runs
    python benchmarks/locomotion_table.py --seeds 0 1 2 --time-budget-min 120
    python benchmarks/locomotion_table.py --seeds 1 --variants alpha1 --methods finetune
    python benchmarks/locomotion_table.py --tasks walker2d-medium-30 --seeds 0 --variants ln
    python benchmarks/locomotion_table.py --seeds 0 --variants ln-noterm --methods active
    activerl report benchmarks/runs/locomotion                        # tables + learning curves

The table is run with `--variants ln` (TD3+BC with LayerNorm in its critics, for every TD3+BC
column; BC keeps the protocol's run): plain TD3+BC's Q values diverge on our walker2d-medium data
(benchmarks/RESULTS.md), and one learner serves the whole table. `--variants "" ln` runs both.

The grid is benchmarks/grids/locomotion.toml: the tasks, the columns, and the variants with what
each changes and why. It lists each run once, under the variants that change it; `--variants V`
runs each column under V where the grid makes it, else under the variant V's name extends
(`ln-noterm`: `ln`), else the protocol's (`run_variant`).
`activerl sweep benchmarks/grids/locomotion.toml --blocks bc ln` runs the `ln` table on Ray.

Methods (the paper's columns): BC (`bc` learner, offline), Offline (TD3+BC), Offline+FT
(`finetune`), Offline+RND (`rnd`) and Offline+AC (`active`), each for every seed.

Protocol (`cpu` of `activerl.experiment.protocols`, with the grid's overrides, stated in every
run's config.json): the paper's interaction budget is kept, 10 epochs of X = 5,000 environment
steps per run (50k online steps), and compute is cut: 100k offline TD3+BC / BC steps instead of
1M, Y = 5,000 learner steps per epoch instead of 25,000, 10k / 2k uncertainty-model fit / refit
steps, and 10 evaluation episodes per epoch (the grid's `[variants.""]`; the paper does not say how
many it used). Scores are normalised with D4RL's reference returns (these tasks have no others).
Measured on this 2-core machine (hopper-medium-30, single-threaded XLA, one run per core,
benchmarks/RESULTS.md): the BC and TD3+BC offline phases ~10 min each, the uncertainty-model fit
1.5 min, a finetune / rnd / active run of 10 epochs 8-12 min, so ~55 min per task and seed for
all five methods and ~15 core-hours for the whole table (6 tasks x 3 seeds): run it in parts
with `--tasks` / `--methods` / `--time-budget-min` (`activerl.experiment.sweep`: finished runs
are skipped, unfinished ones resume from their last epoch checkpoint), and the offline phase is
shared by every method of a task and seed. `--methods` takes bc, offline, finetune, rnd, active.

The datasets are generated on first use (1M transitions each; random: a few minutes, medium: needs
the shipped behaviour policy `activerl/tasks/behavior_policies/<env>-medium.json`; tasks whose
policy is missing are skipped with a message).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from activerl.experiment.grid import Grid, parse_grid  # noqa: E402
from activerl.experiment.sweep import add_sweep_arguments, run_sweep  # noqa: E402

GRID_PATH = Path(__file__).parent / "grids" / "locomotion.toml"


def read_grid_doc() -> dict:
    return tomllib.loads(GRID_PATH.read_text())


def table_grid(doc: dict, seeds, protocol: str) -> Grid:
    """The grid file's trials under the command line's seeds and protocol."""
    return parse_grid({**doc, "seeds": list(seeds), "protocol": protocol}, str(GRID_PATH))


@functools.cache
def _made_columns() -> frozenset:
    """(learner, method, variant) of every run the grid makes."""
    grid = table_grid(read_grid_doc(), [0], "cpu")
    return frozenset((t.config.learner, t.config.method, t.config.variant) for t in grid.trials)


def column(learner: str, method: str) -> str:
    """The paper's column of a run (`--methods`): BC is the `bc` learner's offline policy."""
    return "bc" if learner == "bc" else method


def run_variant(variant: str, learner: str, method: str) -> str:
    """The variant a column runs under when `variant` is asked for: `variant` where the grid makes
    the column under it, else the variant its name extends ("ln-noterm": "ln"), else the protocol's
    (""), so `--variants ln` alone runs a whole row of the table."""
    made = _made_columns()
    while variant and (learner, method, variant) not in made:
        base = variant.rpartition("-")[0]
        variant = base if any(v == base for _, _, v in made) else ""
    return variant


def missing_behavior_policy(task: str) -> str | None:
    """The shipped policy a medium task needs, if it is missing."""
    from activerl.tasks.behavior_policy import shipped_policy_path

    env, level = task.split("-")[:2]
    path = shipped_policy_path(f"{env}-medium")
    return str(path) if level == "medium" and not path.is_file() else None


def main() -> int:
    doc = read_grid_doc()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", nargs="*", default=[""], choices=[*doc["variants"]],
                   help="rows of the table: each column under this variant where the grid makes it, "
                        "else under the variant its name extends, else the protocol's ('' = the protocol)")
    add_sweep_arguments(p, runs_dir=doc["runs_dir"])
    args = p.parse_args()
    if len(args.seeds) < 3:
        print(f"note: {len(args.seeds)} seed(s); the table is meant for at least 3", file=sys.stderr)

    grid = table_grid(doc, args.seeds, args.protocol)
    made = {(t.config.task, t.config.learner, t.config.method, t.config.variant, t.config.seed): t.config
            for t in grid.trials}
    tasks = [t for t in dict.fromkeys(task for task, *_ in made) if args.tasks is None or t in args.tasks]
    for task in tasks:
        missing = missing_behavior_policy(task)
        if missing is not None:
            print(f"skipping {task}: no behaviour policy at {missing} (activerl behavior train / export)")
    tasks = [t for t in tasks if missing_behavior_policy(t) is None]
    columns = dict.fromkeys((learner, method) for _, learner, method, _, _ in made)
    # Task-major, then seed: a seed's shared offline phase is trained once, early.
    runs = dict.fromkeys((task, learner, method, run_variant(variant, learner, method), seed)
                         for task in tasks for seed in args.seeds for learner, method in columns
                         for variant in args.variants
                         if args.methods is None or column(learner, method) in args.methods)
    run_sweep([made[run] for run in runs], args.runs_dir, args.time_budget_min, args.dry_run, args.progress,
              log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
