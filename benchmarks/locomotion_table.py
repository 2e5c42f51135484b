"""Reproduce the paper's locomotion rows (Table 1: halfcheetah / hopper / walker2d, random and
medium, 30% of the trajectories) under a CPU protocol, in resumable parts.

    python benchmarks/locomotion_table.py --seeds 0 1 2 --dry-run      # list the runs
    python benchmarks/locomotion_table.py --seeds 0 1 2 --time-budget-min 120
    activerl report benchmarks/runs/locomotion                        # tables + learning curves

Methods (the paper's columns): BC (`bc` learner, offline), Offline (TD3+BC), Offline+FT
(`finetune`), Offline+RND (`rnd`) and Offline+AC (`active`), each for every seed.

Protocol (`cpu` of `activerl.experiment.protocols`, with the overrides below, stated in every
run's config.json): the paper's interaction budget is kept, 10 epochs of X = 5,000 environment
steps per run (50k online steps), and compute is cut: 100k offline TD3+BC / BC steps instead of
1M, Y = 5,000 learner steps per epoch instead of 25,000, 10k / 2k uncertainty-model fit / refit
steps, and 10 evaluation episodes per epoch (`LOCOMOTION_OVERRIDES`; the paper does not say how
many it used). Scores are normalised with D4RL's reference returns (these tasks have no others).
On this 2-core machine an offline phase takes roughly 10-20 min and an epoch 2-4 min, so one
task x method x seed is 30-60 min and the whole table (6 x 5 x 3) is days of CPU: run it in parts
with `--tasks` / `--methods` / `--time-budget-min`; finished runs are skipped, unfinished ones
resume from their last epoch checkpoint, and the offline phase is shared by every method of a
task and seed.

The datasets are generated on first use (1M transitions each; random: a few minutes, medium: needs
the shipped behaviour policy `activerl/datasets/behavior_policies/<env>-medium.json`; tasks whose
policy is missing are skipped with a message).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from activerl.experiment.config import make_config  # noqa: E402
from activerl.experiment.loop import run_experiment  # noqa: E402
from activerl.experiment.progress import progress_for  # noqa: E402
from activerl.experiment.run_dir import RunDir, run_path  # noqa: E402

TASKS = tuple(f"{env}-{level}-30" for level in ("random", "medium")
              for env in ("halfcheetah", "hopper", "walker2d"))
METHODS = (("bc", "offline"), ("td3bc", "offline"), ("td3bc", "finetune"), ("td3bc", "rnd"),
           ("td3bc", "active"))
# Changes to the `cpu` protocol for these tasks (see the module docstring).
LOCOMOTION_OVERRIDES = {"eval_episodes": 10}


def is_complete(runs_dir: str, cfg) -> bool:
    run = RunDir(run_path(runs_dir, cfg.task, cfg.learner, cfg.method, cfg.seed))
    metrics = run.read_metrics() if run.metrics_path.exists() else []
    expected = cfg.epochs if cfg.total_budget else 0
    return bool(metrics) and metrics[-1]["epoch"] == expected


def missing_behavior_policy(task: str) -> str | None:
    """The shipped policy a medium task needs, if it is missing."""
    from activerl.datasets.behavior_policy import shipped_policy_path

    env, level = task.split("-")[:2]
    if level == "medium" and not shipped_policy_path(f"{env}-medium").is_file():
        return str(shipped_policy_path(f"{env}-medium"))
    return None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--tasks", nargs="*", default=None,
                   help=f"restrict to these tasks (of {', '.join(TASKS)})")
    p.add_argument("--methods", nargs="*", default=None,
                   help="restrict to these methods (bc, offline, finetune, rnd, active)")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--runs-dir", default="benchmarks/runs/locomotion")
    p.add_argument("--time-budget-min", type=float, default=None,
                   help="start no new run after this many minutes (a started run finishes)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and whether they are done")
    p.add_argument("--progress", action="store_true", help="show progress bars")
    args = p.parse_args()
    if args.seeds and len(args.seeds) < 3 and not args.dry_run:
        print(f"note: {len(args.seeds)} seed(s); the table is meant for at least 3", file=sys.stderr)

    def label_of(learner: str, method: str) -> str:
        return "bc" if learner == "bc" else method

    jobs = [(t, learner, m, s) for t in TASKS for learner, m in METHODS for s in args.seeds
            if (args.tasks is None or t in args.tasks)
            and (args.methods is None or label_of(learner, m) in args.methods)]
    # Task-major, then seed: a seed's shared offline phase is trained once, early.
    jobs.sort(key=lambda j: (TASKS.index(j[0]), j[3]))
    t0 = time.time()
    for task, learner, method, seed in jobs:
        label = f"{task} {learner}-{method} seed {seed}"
        missing = missing_behavior_policy(task)
        if missing is not None:
            print(f"skip  {label}: no behaviour policy at {missing} (activerl behavior train / export)")
            continue
        cfg = make_config(task, method, learner, seed, args.protocol, **LOCOMOTION_OVERRIDES)
        done = is_complete(args.runs_dir, cfg)
        if args.dry_run:
            print(f"{'done' if done else 'todo'}  {label}")
            continue
        if done:
            continue
        if args.time_budget_min is not None and time.time() - t0 > 60 * args.time_budget_min:
            print(f"time budget of {args.time_budget_min} min spent; stopping before {label}")
            return 0
        start = time.time()
        with progress_for(label, args.progress) as progress:
            metrics = run_experiment(cfg, args.runs_dir, resume=True, progress=progress)
        last = metrics[-1]
        print(f"{label}: epoch {last['epoch']}, env steps {last['env_steps']}, "
              f"D4RL score {last['score_d4rl_mean']:.1f}, {time.time() - start:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
