"""Throughput of one fixed grid run three ways, one after the other in this script: today's
sequential runner (`activerl sweep --sequential`, one process pinned to one core), the Ray sweep
with 1 worker, and with 2 workers (each worker single-threaded and pinned to its own core).

    python benchmarks/sweep_throughput.py                 # benchmarks/grids/sweep_throughput.toml
    python benchmarks/sweep_throughput.py --grid G.toml --out /tmp/sweep-throughput

Prints each way's wall time and total learner updates per second (the offline phase once per
task and seed, plus every trial's epochs), the ratios to the sequential runner, and whether every
trial's metrics (all but the wall-clock fields) are identical across the three ways: they must
be, since each way runs a trial on one core with the same XLA flags. Each way starts from an
empty runs directory; the offline dataset is generated before the clocks start. Run it alone on
the machine: beside another CPU-heavy job every figure is many times slower.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from activerl.experiment.grid import load_grid
from activerl.experiment.ray_sweep import WORKER_ENV, shared_key
from activerl.experiment.run_dir import RunDir, run_path_for, without_wall_clock
from activerl.machine import machine_record

HERE = Path(__file__).parent


def learner_updates(trials) -> int:
    groups = {shared_key(t.config): t.config.offline_steps for t in trials if shared_key(t.config)}
    return sum(groups.values()) + sum(t.config.epochs * t.config.learner_steps_per_epoch for t in trials)


def comparable(runs_dir: Path, trials) -> dict:
    return {t.label: without_wall_clock(RunDir(run_path_for(runs_dir, t.config)).read_metrics())
            for t in trials}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", type=Path, default=HERE / "grids" / "sweep_throughput.toml")
    p.add_argument("--out", type=Path, default=Path("/tmp/activerl-sweep-throughput"))
    p.add_argument("--core", type=int, default=0, help="the sequential runner's core")
    args = p.parse_args()
    grid = load_grid(args.grid)
    trials = list(grid.trials)
    from activerl.tasks import get_task

    datasets = {(t.config.task, t.config.num_samples, t.config.dataset_seed): t.config for t in trials}
    for cfg in datasets.values():
        get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed).offline_dataset()
    updates = learner_updates(trials)
    base = [sys.executable, "-m", "activerl.cli", "sweep", str(args.grid), "--no-progress"]
    env = {**os.environ, **WORKER_ENV}
    ways = {
        "sequential (1 process, 1 core)": ["taskset", "-c", str(args.core), *base, "--sequential"],
        "ray sweep, 1 worker": [*base, "--workers", "1"],
        "ray sweep, 2 workers": [*base, "--workers", "2"],
    }
    results = {}
    for i, (name, cmd) in enumerate(ways.items()):
        runs_dir = args.out / f"way{i}"
        shutil.rmtree(runs_dir, ignore_errors=True)
        t0 = time.perf_counter()
        done = subprocess.run([*cmd, "--runs-dir", str(runs_dir)], env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            print(done.stdout[-3000:], done.stderr[-3000:], file=sys.stderr)
            raise SystemExit(f"{name} failed (exit {done.returncode})")
        results[name] = {"wall_s": wall, "updates_per_s": updates / wall, "runs_dir": runs_dir,
                         "metrics": comparable(runs_dir, trials)}
        print(f"{name}: {wall:.0f} s, {updates / wall:.0f} learner updates/s", flush=True)
    first = next(iter(results.values()))
    print(f"\n{len(trials)} trials, {updates:,} learner updates in all ({args.grid}); "
          f"{machine_record()['cpu']}, {os.cpu_count()} cores")
    print("| way | wall s | learner updates/s | vs sequential | metrics identical to sequential |")
    print("|---|---|---|---|---|")
    for name, r in results.items():
        same = r["metrics"] == first["metrics"]
        print(f"| {name} | {r['wall_s']:.0f} | {r['updates_per_s']:.0f} | "
              f"{first['wall_s'] / r['wall_s']:.2f}x | {'yes' if same else 'NO'} |")
    summary = {name: {"wall_s": r["wall_s"], "updates_per_s": r["updates_per_s"]}
               for name, r in results.items()}
    (args.out / "summary.json").write_text(json.dumps({"updates": updates, "ways": summary}, indent=1))
    return 0 if all(r["metrics"] == first["metrics"] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
