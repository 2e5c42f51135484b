"""Reproduce the paper's maze2d tables (main, I/A x R/P/U ablations, uncertainty metrics) under the
`cpu` protocol, in resumable parts.

    python benchmarks/maze2d_table.py --part main --seeds 0 1 2
    python benchmarks/maze2d_table.py --part ablations --seeds 0 1 2 --time-budget-min 60
    python benchmarks/maze2d_table.py --part ablations --variants y25k-noterm --seeds 0
    python benchmarks/maze2d_table.py --part metrics --seeds 0 1 2
    python benchmarks/maze2d_table.py --part metrics --variants y25k-noterm --seeds 0
    python benchmarks/maze2d_table.py --part variants --seeds 0 --tasks maze2d-medium-easy
    python benchmarks/maze2d_table.py --part restricted --seeds 0 1 2
    python benchmarks/maze2d_table.py --part online --seeds 0 1 2   # protocol `online`, hours
    activerl report benchmarks/runs/maze2d

The grid is benchmarks/grids/maze2d.toml: its tasks, the methods each variant runs, and the
variants with what each changes and why; `--part P` runs its blocks named P or P-*, under the
given seeds and protocol (the online part keeps protocol `online`).
`activerl sweep benchmarks/grids/maze2d.toml --blocks main` runs the main part on Ray
(`--blocks table`: the runs of the main table in benchmarks/RESULTS.md).

Each run lives in benchmarks/runs/maze2d/<task>/<learner>-<method>/seed<k>; finished runs are
skipped and unfinished ones resumed from their last epoch checkpoint, so the script can be
stopped (or run out of time) and started again. The offline phase is shared by every method
of a task and seed. Runs that would duplicate another run exactly are not repeated: A+U is
`active`, and `active-max` is `active` too (max is the paper's metric); `active-mean` is
`active-var`: the mean squared pairwise distance is 2K/(K-1) times the variance, and the agent
uses uncertainties only through argmaxes and a percentile threshold of its own scores, so the
two runs are the same run (checked: every epoch-1 figure equal, the threshold 2.5x at K = 5).
And a run whose config equals a finished run's but for its names is not run but recorded as that
run (`same_as.json`, activerl/experiment/sweep.py): I+P under y25k-noterm (rho starts, the
policy's noise, no early stop) is finetune+y25k. The ablations add D+U (our extension: a random
one of the candidates drawn from rho-hat, not the most uncertain; activerl/experiment/methods.py).

The comparison to read is the `y25k` variant (the paper's Y = 25,000 learner steps per epoch):
under the `cpu` preset's Y = 5,000 finetune cannot use its data and stays at the offline level
(benchmarks/RESULTS.md), which flatters the active method. The presets stay for the ablations,
whose cost at Y = 25,000 this machine cannot pay.

    python benchmarks/maze2d_table.py --part variants --variants y25k --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from activerl.experiment.grid import Grid, parse_grid, select  # noqa: E402
from activerl.experiment.sweep import add_sweep_arguments, run_sweep  # noqa: E402

GRID_PATH = Path(__file__).parent / "grids" / "maze2d.toml"


def read_grid_doc() -> dict:
    return tomllib.loads(GRID_PATH.read_text())


def table_grid(doc: dict, seeds, protocol: str) -> Grid:
    """The grid file's trials under the command line's seeds and protocol (blocks that name their
    own protocol, `online`, keep it)."""
    return parse_grid({**doc, "seeds": list(seeds), "protocol": protocol}, str(GRID_PATH))


def part_of(block: str) -> str:
    """A block's part: its name before the first "-" ("variants-y25k" is of part "variants")."""
    return block.partition("-")[0]


def main() -> int:
    doc = read_grid_doc()
    parts = dict.fromkeys(part_of(block["name"]) for block in doc["trials"])
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=[*parts, "all"], default="main")
    p.add_argument("--variants", nargs="*", default=None, choices=["", *doc["variants"]],
                   help="restrict to these variants ('' = the presets)")
    add_sweep_arguments(p, runs_dir=doc["runs_dir"])
    args = p.parse_args()

    grid = table_grid(doc, args.seeds, args.protocol)
    task_order = list(dict.fromkeys(t.config.task for t in grid.trials))
    blocks = None if args.part == "all" else [args.part]  # the part's blocks: P and P-*
    trials = [t for t in select(grid, blocks, args.tasks, args.methods)
              if args.variants is None or t.config.variant in args.variants]
    # Task-major, then seed: a seed's shared offline phase is trained once, early.
    trials.sort(key=lambda t: (task_order.index(t.config.task), t.config.seed))
    run_sweep([t.config for t in trials], args.runs_dir, args.time_budget_min, args.dry_run, args.progress,
              log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
