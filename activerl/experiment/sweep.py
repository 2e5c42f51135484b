"""Run many experiments one after the other, resumably: finished runs are skipped, unfinished
ones resumed from their last epoch checkpoint, and a time budget stops the sweep between runs.
The benchmark scripts that reproduce the paper's tables are sweeps.

A config that makes exactly the run of another finished one (`ExperimentConfig.behaviour_key`:
I+P without the early stop is finetune) is not run again: its directory gets its config and a
`same_as.json` naming that run, which the report reads in its place. Checked on
maze2d-large-easy seed 0: I+P+y25k-noterm, run on a later machine, equalled finetune+y25k in every
figure of every epoch (docs/findings.md, "Runs that are others under a second name")."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from activerl.experiment.config import ExperimentConfig
from activerl.experiment.loop import run_experiment
from activerl.experiment.run_dir import RunDir, run_path_for
from activerl.progress import progress_for


def is_complete(runs_dir: str | Path, cfg: ExperimentConfig) -> bool:
    """True when the run directory's metrics reach the config's last epoch."""
    run = RunDir(run_path_for(runs_dir, cfg))
    metrics = RunDir(run.same_as() or run.root).read_metrics()
    expected = cfg.epochs if cfg.total_budget else 0
    return bool(metrics) and metrics[-1]["epoch"] == expected


def find_same_run(runs_dir: str | Path, cfg: ExperimentConfig) -> Path | None:
    """A complete run of `cfg`'s task under `runs_dir`, other than `cfg`'s own, that `cfg` would
    repeat exactly; None if there is none."""
    key, own = cfg.behaviour_key(), run_path_for(runs_dir, cfg)
    for config_path in sorted((Path(runs_dir) / cfg.task).glob("*/seed*/config.json")):
        run = RunDir(config_path.parent)
        if run.root == own or run.same_as_path.exists():
            continue
        try:
            other = ExperimentConfig.from_dict(run.read_config())
        except (ValueError, TypeError, KeyError):
            continue  # written by an older schema: not comparable, so not taken for this run
        if other.behaviour_key() == key and is_complete(runs_dir, other):
            return run.root
    return None


def twin_of(runs_dir: str | Path, cfg: ExperimentConfig, record: bool = True) -> Path | None:
    """For a run not begun: the complete run it would repeat exactly (`find_same_run`), recorded
    in its directory as `same_as.json` when `record`; None for a begun run (it resumes) or one
    without a twin."""
    run = RunDir(run_path_for(runs_dir, cfg))
    same = None if run.metrics_path.exists() else find_same_run(runs_dir, cfg)
    if same is not None and record:
        run.write_config(cfg.to_dict())
        run.write_same_as(same, why="the same config apart from its method and variant names")
    return same


def add_sweep_arguments(parser: argparse.ArgumentParser, runs_dir: str) -> None:
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--tasks", nargs="*", default=None, help="restrict to these tasks")
    parser.add_argument("--methods", nargs="*", default=None, help="restrict to these methods")
    parser.add_argument("--protocol", default="cpu")
    parser.add_argument("--runs-dir", default=runs_dir)
    parser.add_argument("--time-budget-min", type=float, default=None,
                        help="start no new run after this many minutes (a started run finishes)")
    parser.add_argument("--dry-run", action="store_true", help="list the runs and whether they are done")
    parser.add_argument("--progress", action="store_true", help="show progress bars")


def run_sweep(configs: list[ExperimentConfig], runs_dir: str | Path, time_budget_min: float | None = None,
              dry_run: bool = False, progress: bool = False, log: Callable[[str], None] = print) -> int:
    """Run every config not yet complete, in order; returns how many runs were started."""
    t0, started = time.time(), 0
    for cfg in configs:
        label = f"{cfg.task} {cfg.run_name} seed {cfg.seed}"
        done = is_complete(runs_dir, cfg)
        if done:
            if dry_run:
                log(f"done  {label}")
            continue
        same = twin_of(runs_dir, cfg, record=not dry_run)
        if same is not None:
            log(f"same  {label} = {same.parent.name} seed {cfg.seed} (not run again)")
            continue
        if dry_run:
            log(f"todo  {label}")
            continue
        if time_budget_min is not None and time.time() - t0 > 60 * time_budget_min:
            log(f"time budget of {time_budget_min} min spent; stopping before {label}")
            break
        start = time.time()
        started += 1
        with progress_for(label, progress) as bar:
            metrics = run_experiment(cfg, runs_dir, resume=True, progress=bar)
        last = metrics[-1]
        d4rl = last.get("score_d4rl_mean")
        log(f"{label}: epoch {last['epoch']}, env steps {last['env_steps']}, score {last['score_mean']:.1f}"
            + (f" (D4RL scale {d4rl:.1f})" if d4rl is not None else "") + f", {time.time() - start:.0f} s")
    return started
