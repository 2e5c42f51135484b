"""Derive each run's compact record (summary.npz) from the per-epoch files runs wrote before it.

Runs made before `RunDir` wrote summary.npz kept, per epoch, `collected/epoch_NNN.json` (one
JSON object per trajectory), `collected/epoch_NNN_positions.npz` (every collected (x, y) as
float16, maze tasks) and `collected/epoch_NNN_uncertainty.npz` (the model's grid, float32). This
script writes the run's summary.npz from them through the same `RunDir` methods a run uses now,
reads it back and checks it against them (the columns exactly, the trajectory starts exactly,
every kept position within POSITION_QUANTUM / 2, the grids within half a level), and with
`--delete` then removes the per-epoch files it replaced (git-ignored files a local run also keeps
under collected/, the transitions `epoch_NNN.npz`, are left alone).

    python benchmarks/compact_run_records.py benchmarks/runs/maze2d benchmarks/runs/locomotion
    python benchmarks/compact_run_records.py benchmarks/runs --delete   # then `git rm` what went

A run that already has a summary.npz is left as it is (rerunning is a no-op).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from activerl.experiment.run_dir import GRID_EPOCHS, GRID_LEVELS, MAX_POSITIONS, POSITION_QUANTUM, RunDir
from activerl.files import read_json

RECORDS = "epoch_[0-9][0-9][0-9].json"


def old_files(run: RunDir) -> dict[str, dict[int, Path]]:
    """The run's per-epoch files of the old layout, by kind and epoch."""
    kinds = {"records": RECORDS, "positions": "epoch_[0-9][0-9][0-9]_positions.npz",
             "grids": "epoch_[0-9][0-9][0-9]_uncertainty.npz"}
    return {kind: {int(p.name[6:9]): p for p in sorted(run.collected_dir.glob(pattern))}
            for kind, pattern in kinds.items()}


def compact(run: RunDir) -> dict[str, int]:
    """Write `run`'s summary.npz from its old files and check it; returns what it holds."""
    files = old_files(run)
    records = {e: read_json(p)["trajectories"] for e, p in files["records"].items()}
    for epoch, trajectories in records.items():
        run.record_trajectories(epoch, trajectories)
    for epoch, path in files["positions"].items():
        if epoch not in records:
            raise ValueError(f"{path}: positions of an epoch without trajectory records")
        z = np.load(path)
        starts = np.array([t["start_observation"] for t in records[epoch]], np.float32)
        run.record_positions(epoch, z["xy"], z["starts"], starts)
    for epoch, path in files["grids"].items():
        if epoch in GRID_EPOCHS:
            z = np.load(path)
            run.save_uncertainty_grid(epoch, z["uncertainty"], int(z["resolution"]))
    check(run, records, files)
    return {"epochs": len(records), "trajectories": sum(map(len, records.values())),
            "positions": len(files["positions"]), "grids": len(set(files["grids"]) & set(GRID_EPOCHS))}


def check(run: RunDir, records: dict[int, list[dict]], files: dict[str, dict[int, Path]]) -> None:
    """The summary read back agrees with the files it came from (raises naming what differs)."""
    for epoch, trajectories in records.items():
        got = run.load_trajectories(epoch)
        where = f"{run.summary_path} epoch {epoch}"
        for name in ("episode_return", "length", "threshold", "candidates_max_uncertainty",
                     "candidates_median_uncertainty", "travel_steps"):
            want = np.array([np.nan if t.get(name) is None else t[name] for t in trajectories], np.float64)
            if name == "travel_steps":
                want = np.nan_to_num(want, nan=0.0)  # older records have no travel fields
            if not np.array_equal(got[name].astype(np.float64), want, equal_nan=True):
                raise ValueError(f"{where}: column `{name}` differs from {files['records'][epoch]}")
        if list(got["stop_reason"]) != [t["stop_reason"] for t in trajectories]:
            raise ValueError(f"{where}: column `stop_reason` differs")
        if epoch in files["positions"]:
            starts = np.array([t["start_observation"] for t in trajectories], np.float64)
            if not np.array_equal(got["start_observation"].astype(np.float64), starts):
                raise ValueError(f"{where}: start observations differ")
            z, positions = np.load(files["positions"][epoch]), run.load_positions(epoch)
            xy, old_starts = z["xy"].astype(np.float32), z["starts"]
            # the documented rule, again: each trajectory's start and every k-th step after it
            stride = -(-len(xy) // MAX_POSITIONS)
            first = np.flatnonzero(old_starts)
            offset = np.arange(len(xy)) - first[np.cumsum(old_starts) - 1]
            kept = offset % stride == 0
            if positions.steps != len(xy) or not np.array_equal(positions.starts, old_starts[kept]):
                raise ValueError(f"{where}: the kept positions are not each trajectory's start and every "
                                 f"{stride}-th step after it")
            error = np.abs(positions.xy[~positions.starts] - xy[kept & ~old_starts])
            if len(error) and error.max() > POSITION_QUANTUM / 2 + 1e-6:
                raise ValueError(f"{where}: a kept position is {error.max():.4f} from where it was")
    for epoch, path in files["grids"].items():
        if epoch in GRID_EPOCHS:
            want, (got, _) = np.load(path)["uncertainty"], run.load_uncertainty_grid(epoch)
            positive = want[np.isfinite(want) & (want > 0)]
            half_level = np.log(positive.max() / positive.min()) / (GRID_LEVELS - 1) / 2
            wall = ~np.isfinite(want)
            error = np.abs(np.log(got[~wall]) - np.log(np.maximum(want[~wall], positive.min())))
            if not np.array_equal(wall, np.isnan(got)) or error.max() > half_level + 1e-5:
                raise ValueError(f"{run.summary_path}: the grid of epoch {epoch} differs from {path}")


def replaced_files(run: RunDir) -> list[Path]:
    return [p for by_epoch in old_files(run).values() for p in by_epoch.values()]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("roots", type=Path, nargs="+", help="directories searched for run directories")
    p.add_argument("--delete", action="store_true", help="remove the per-epoch files a summary replaced")
    args = p.parse_args()
    runs = [RunDir(c.parent) for root in args.roots for c in sorted(root.rglob("config.json"))
            if (c.parent / "collected").is_dir()]
    for run in runs:
        if not run.summary_path.exists():
            try:
                held = compact(run)
            except (FileNotFoundError, ValueError) as e:
                sys.exit(f"{run.root}: {e}")
            print(f"{run.root}: {held}, {run.summary_path.stat().st_size} bytes")
        if args.delete:
            for path in replaced_files(run):
                path.unlink()
            if not any(run.collected_dir.iterdir()):
                run.collected_dir.rmdir()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
