"""`activerl sweep GRID.toml`: every trial of a grid file (tasks x methods x variants x seeds),
on a local Ray with one single-threaded worker per core, or on a Ray cluster with `--address`."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro


@dataclasses.dataclass
class SweepArgs:
    """Run a grid of experiments (the format: activerl/experiment/grid.py), resumably: finished
    trials are skipped, unfinished ones resume from their last epoch."""

    grid: tyro.conf.Positional[str]  # the grid's TOML file
    runs_dir: str | None = None  # where the run directories go (default: the grid's `runs_dir`)
    # a running Ray cluster to join ('auto', or host:port of `ray start --head`); default: start a
    # local Ray on this machine for the sweep
    address: str | None = None
    workers: int | None = None  # concurrent trials (default: one per core of the machine or cluster)
    no_pin: bool = False  # do not pin each worker to a free core of its node
    sequential: bool = False  # run in this process, one trial after the other, without Ray
    blocks: tuple[str, ...] | None = None  # only these [[trials]] blocks (NAME also picks NAME-*)
    tasks: tuple[str, ...] | None = None  # only these tasks
    methods: tuple[str, ...] | None = None  # only these methods
    seeds: tuple[int, ...] | None = None  # only these seeds
    dry_run: bool = False  # list the trials and whether each is done; run nothing
    progress: bool = True  # a live display of the trials (off: one line per event)


def main(argv: list[str]) -> int:
    args = tyro.cli(SweepArgs, args=argv, prog="activerl sweep")
    from activerl.experiment.grid import load_grid, select
    from activerl.experiment.sweep import is_complete, run_sweep

    grid = load_grid(args.grid)
    runs_dir = args.runs_dir or grid.runs_dir
    if runs_dir is None:
        raise ValueError(f"{args.grid} sets no `runs_dir`; pass --runs-dir")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"Expect `--workers` to be at least 1, actually: {args.workers}")
    trials = select(grid, args.blocks, args.tasks, args.methods, args.seeds)
    if not trials:
        raise ValueError(f"{args.grid}: no trial matches the given --blocks / --tasks / --methods / --seeds")
    if args.dry_run:
        for t in trials:
            state = "done" if is_complete(runs_dir, t.config) else "todo"
            print(f"{state}  {t.label}  [{', '.join(t.blocks)}]")
        return 0
    if args.sequential:
        run_sweep([t.config for t in trials], runs_dir, progress=args.progress, log=print)
        return 0
    try:
        import ray  # noqa: F401
    except ImportError as e:
        raise SystemExit(f"activerl sweep: Ray is not installed ({e}); pip install -e '.[sweep]', or pass "
                         "--sequential") from e
    from activerl.experiment.ray_sweep import run_ray_sweep

    outcome = run_ray_sweep(trials, Path(runs_dir), args.workers, args.address, pin=not args.no_pin,
                            progress=args.progress and sys.stdout.isatty(), log=print)
    print(f"sweep: {len(outcome.finished)} finished, {len(outcome.skipped)} skipped (done before), "
          f"{len(outcome.failed)} failed")
    for label, error in outcome.failed.items():
        print(f"  FAILED {label}: {error}", file=sys.stderr)
    return 1 if outcome.failed else 0
