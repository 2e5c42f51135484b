"""Reproduce the paper's maze2d tables (main, I/A x R/P/U ablations, uncertainty metrics) under the
`cpu` protocol, in resumable parts.

    python benchmarks/maze2d_table.py --part main --seeds 0 1 2
    python benchmarks/maze2d_table.py --part ablations --seeds 0 1 2 --time-budget-min 60
    python benchmarks/maze2d_table.py --part metrics --seeds 0 1 2
    activerl report benchmarks/runs/maze2d

Each run lives in benchmarks/runs/maze2d/<task>/<learner>-<method>/seed<k>; finished runs are
skipped and unfinished ones resumed from their last epoch checkpoint, so the script can be
stopped (or run out of time) and started again. The offline phase is shared by every method
of a task and seed. Runs that would duplicate another run exactly are not repeated: A+U is
`active`, and `active-max` is `active` too (max is the paper's metric).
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

MAIN_TASKS = ("maze2d-medium-easy", "maze2d-large-easy", "maze2d-large-hard")
ABLATION_TASKS = ("maze2d-large-easy", "maze2d-large-hard")
PARTS = {
    # (task, learner, method)
    "main": [(t, learner, m) for t in MAIN_TASKS
             for learner, m in (("td3bc", "offline"), ("bc", "offline"), ("td3bc", "finetune"),
                                ("td3bc", "active"), ("td3bc", "rnd"))],
    "ablations": [(t, "td3bc", m) for t in ABLATION_TASKS for m in ("I+R", "I+P", "I+U", "A+R", "A+P")],
    "metrics": [(t, "td3bc", f"active-{m}") for t in MAIN_TASKS for m in ("var", "mean", "min")],
}


def is_complete(runs_dir: str, cfg) -> bool:
    run = RunDir(run_path(runs_dir, cfg.task, cfg.learner, cfg.method, cfg.seed))
    metrics = run.read_metrics() if run.metrics_path.exists() else []
    expected = cfg.epochs if cfg.total_budget else 0
    return bool(metrics) and metrics[-1]["epoch"] == expected


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=[*PARTS, "all"], default="main")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--tasks", nargs="*", default=None, help="restrict to these tasks")
    p.add_argument("--methods", nargs="*", default=None, help="restrict to these methods")
    p.add_argument("--protocol", default="cpu")
    p.add_argument("--runs-dir", default="benchmarks/runs/maze2d")
    p.add_argument("--time-budget-min", type=float, default=None,
                   help="start no new run after this many minutes (a started run finishes)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and whether they are done")
    p.add_argument("--progress", action="store_true", help="show progress bars")
    args = p.parse_args()

    parts = list(PARTS) if args.part == "all" else [args.part]
    jobs = [(t, learner, m, s) for part in parts for (t, learner, m) in PARTS[part] for s in args.seeds
            if (args.tasks is None or t in args.tasks) and (args.methods is None or m in args.methods)]
    # Seed-major within a task, so the shared offline phase of a seed is trained once, early.
    jobs.sort(key=lambda j: (MAIN_TASKS.index(j[0]), j[3]))
    configs = [make_config(t, m, learner, seed, args.protocol) for t, learner, m, seed in jobs]
    t0 = time.time()
    for cfg in configs:
        label = f"{cfg.task} {cfg.learner}-{cfg.method} seed {cfg.seed}"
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
        d4rl = last.get("score_d4rl_mean", float("nan"))
        print(f"{label}: epoch {last['epoch']}, env steps {last['env_steps']}, "
              f"score {last['score_mean']:.1f} (D4RL {d4rl:.1f}), {time.time() - start:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
