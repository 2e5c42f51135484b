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

Methods (the paper's columns): BC (`bc` learner, offline), Offline (TD3+BC), Offline+FT
(`finetune`), Offline+RND (`rnd`) and Offline+AC (`active`), each for every seed.

Protocol (`cpu` of `activerl.experiment.protocols`, with the overrides below, stated in every
run's config.json): the paper's interaction budget is kept, 10 epochs of X = 5,000 environment
steps per run (50k online steps), and compute is cut: 100k offline TD3+BC / BC steps instead of
1M, Y = 5,000 learner steps per epoch instead of 25,000, 10k / 2k uncertainty-model fit / refit
steps, and 10 evaluation episodes per epoch (`LOCOMOTION_OVERRIDES`; the paper does not say how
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
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from activerl.collect.config import NO_EARLY_STOP  # noqa: E402
from activerl.experiment.config import make_config  # noqa: E402
from activerl.experiment.methods import get_method  # noqa: E402
from activerl.experiment.sweep import add_sweep_arguments, run_sweep  # noqa: E402

TASKS = tuple(f"{env}-{level}-30" for level in ("random", "medium")
              for env in ("halfcheetah", "hopper", "walker2d"))
# (column, learner, method): the paper's BC column is the `bc` learner's offline policy.
METHODS = (("bc", "bc", "offline"), ("offline", "td3bc", "offline"), ("finetune", "td3bc", "finetune"),
           ("rnd", "td3bc", "rnd"), ("active", "td3bc", "active"))
# Changes to the `cpu` protocol for these tasks (see the module docstring).
LOCOMOTION_OVERRIDES = {"eval_episodes": 10}
# Departures from the protocol (`--variants`): name -> overrides. A variant runs the fine-tuning
# methods, and also the Offline (TD3+BC) column if it is in OFFLINE_VARIANTS.
VARIANTS = {
    # TD3+BC's alpha kept at 2.5 while fine-tuning (no 5x decay of the BC weight): is the decay
    # what makes the fine-tuned hopper fall below its offline policy? Its offline phase is its own
    # (the cached offline state carries the learner config).
    "alpha1": {"learner_overrides": {"finetune_alpha_factor": 1.0}},
    "y25k": {"learner_steps_per_epoch": 25_000},  # the paper's Y instead of the cpu protocol's 5000
    # TD3+BC's critics with LayerNorm: plain TD3+BC's Q diverges on our walker2d-medium data
    # (benchmarks/RESULTS.md). It changes the offline phase, so it applies to the Offline
    # (TD3+BC) column too; BC has no critic and keeps the protocol's run.
    "ln": {"learner_overrides": {"critic_layer_norm": True}},
}
# `ln` and the active agent without early termination (trajectories run to a terminal or the
# time limit): under `ln` its trajectories stop after ~40 steps once states are known, and
# halfcheetah, which never terminates, then gains nothing (benchmarks/RESULTS.md). Built from
# `ln` so that the two keep one learner config and share its cached offline phase.
VARIANTS["ln-noterm"] = {**VARIANTS["ln"], "agent_overrides": NO_EARLY_STOP}
# `ln` and the uncertainty model refit on uniform batches of all the agent's data (the presets draw
# half of each refit batch from the newest epoch): under `ln` the active agent's halfcheetah
# collection alternates epoch by epoch between long low-reward and short high-reward trajectories
# (benchmarks/RESULTS.md), as maze2d-large-hard's did.
VARIANTS["ln-recent0"] = {**VARIANTS["ln"], "refit_recent_fraction": 0.0}
# Variants that change the offline TD3+BC phase as well as fine-tuning.
OFFLINE_VARIANTS = {"ln"}
# Variants that change only some columns: name -> (the variant the row's other columns run
# under, the columns it changes).
PARTIAL_VARIANTS = {"ln-noterm": ("ln", ("active",)), "ln-recent0": ("ln", ("active",))}


def run_variant(variant: str, learner: str, method: str) -> str:
    """The variant a column runs under when `variant` is asked for: the fine-tuning methods take
    every variant, Offline (TD3+BC) those in OFFLINE_VARIANTS; the rest (BC, which no variant
    changes) keep the protocol's run, so `--variants ln` alone runs a whole row of the table."""
    if variant in PARTIAL_VARIANTS:
        base, methods = PARTIAL_VARIANTS[variant]
        return variant if method in methods else run_variant(base, learner, method)
    if variant == "" or get_method(method).collects or (variant in OFFLINE_VARIANTS and learner == "td3bc"):
        return variant
    return ""


def missing_behavior_policy(task: str) -> str | None:
    """The shipped policy a medium task needs, if it is missing."""
    from activerl.tasks.behavior_policy import shipped_policy_path

    env, level = task.split("-")[:2]
    path = shipped_policy_path(f"{env}-medium")
    return str(path) if level == "medium" and not path.is_file() else None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", nargs="*", default=[""], choices=["", *VARIANTS],
                   help="protocol variants of the fine-tuning methods, and of the offline TD3+BC column "
                        "for those in OFFLINE_VARIANTS ('' = the protocol)")
    add_sweep_arguments(p, runs_dir="benchmarks/runs/locomotion")
    args = p.parse_args()
    if len(args.seeds) < 3:
        print(f"note: {len(args.seeds)} seed(s); the table is meant for at least 3", file=sys.stderr)

    tasks = [t for t in TASKS if args.tasks is None or t in args.tasks]
    for task in tasks:
        missing = missing_behavior_policy(task)
        if missing is not None:
            print(f"skipping {task}: no behaviour policy at {missing} (activerl behavior train / export)")
    tasks = [t for t in tasks if missing_behavior_policy(t) is None]
    # Task-major, then seed: a seed's shared offline phase is trained once, early.
    runs = dict.fromkeys((task, seed, column, learner, method, run_variant(variant, learner, method))
                         for task in tasks for seed in args.seeds for column, learner, method in METHODS
                         for variant in args.variants if args.methods is None or column in args.methods)
    configs = [make_config(task, method, learner, seed, args.protocol, variant=variant,
                           **LOCOMOTION_OVERRIDES, **VARIANTS.get(variant, {}))
               for task, seed, column, learner, method, variant in runs]
    run_sweep(configs, args.runs_dir, args.time_budget_min, args.dry_run, args.progress,
              log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
