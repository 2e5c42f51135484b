"""The files of one run, and the shared offline-phase cache beside them.

    <runs>/<task>/<learner>-<method>[+<variant>]/seed<k>/
        config.json            everything needed to rerun
        metrics.jsonl          one line per epoch (epoch 0 = the offline policy)
        machine.jsonl          one line per start or resume: its epoch, the machine and numeric
                               stack (`activerl.machine`), and what the offline learner was trained on
        summary.npz            the compact record of what the run collected (below): all the
                               report and the analysis scripts read besides the three files above
        same_as.json           instead of metrics and summary: the run made by the same config
                               under another name (`sweep.find_same_run`), which stands for it
      not committed (git-ignored), only where the run was made:
        collected/epoch_XXX.npz    the transitions collected that epoch
        collected/epoch_XXX.json   its per-trajectory records, every field of `TrajectoryRecord`
        checkpoint/LATEST      name of the newest complete checkpoint directory
        checkpoint/epoch_XXX/  learner, model, buffer, state.json
    <runs>/<task>/_offline/learner-<name>-<hash>/   offline learner + its evaluation + machine.json
    <runs>/<task>/_offline/model-<name>-<hash>/     offline uncertainty model

summary.npz holds columns (one row per trajectory or per epoch, never one object per
trajectory), so a run directory stays within the 100 KB that tests/test_run_record_budget.py
allows (the largest committed run, maze2d-large-easy over 16 epochs in 1,601 trajectories,
holds 93 KB: 28 KB of config and metrics, 65 KB of summary):

    trajectories.*   per trajectory, every task: epoch, episode_return, length, stop_reason,
                     threshold, candidates_max/median_uncertainty (NaN: the start came from rho),
                     travel_steps, travel_reached (-1: no travel), travel_target (reach runs)
                     -- the report's collection table, maze2d_starts.py, maze2d_known_region.py
    positions.*      tasks with positions (`Task.positions`: the mazes, the roundabout), per epoch:
                     the first observation of every trajectory, exact (its leading
                     `Task.start_features` columns: the roundabout's ego), and every k-th position
                     after it (k = ceil(steps / MAX_POSITIONS)) on a grid of POSITION_QUANTUM --
                     the dataset-evolution, collected-trajectories and roundabout figures
    grids.*          maze tasks: the model's state-uncertainty grid after the epochs in
                     GRID_EPOCHS, its logarithm on GRID_LEVELS levels -- the dataset-evolution
                     figure's uncertainty column (a log colour scale of 256 colours)
    candidates.*     tasks whose rho-hat is a small fixed pool (`Task.small_candidate_pool`, at most
                     MAX_CANDIDATES_KEPT rows: the roundabout's 64): every candidate's state
                     uncertainty under the model the next epoch's agent uses, after the offline
                     phase (epoch 0) and every epoch -- the roundabout figure's ring points

Every file is written atomically; a checkpoint counts only once LATEST names it.
"""

from __future__ import annotations

import json
import math
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import FIELDS, Transitions
from activerl.files import atomic_write_json, atomic_write_text, atomic_write_with, read_json, read_jsonl


def run_path(runs_root: str | Path, task: str, learner: str, method: str, seed: int,
             variant: str = "") -> Path:
    name = f"{learner}-{method}" + (f"+{variant}" if variant else "")
    return Path(runs_root) / task / name / f"seed{seed}"


def run_path_for(runs_root: str | Path, cfg) -> Path:
    """The directory of the run `cfg` (an ExperimentConfig) describes."""
    return run_path(runs_root, cfg.task, cfg.learner, cfg.method, cfg.seed, cfg.variant)


def offline_path(runs_root: str | Path, task: str, part: str, name: str, key: str) -> Path:
    return Path(runs_root) / task / "_offline" / f"{part}-{name}-{key}"


def json_safe(obj):
    """NaN/inf become null so metrics files are strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj


OFFLINE_MACHINE_FILE = "machine.json"  # beside a cached offline learner: what trained it
# beside a cached offline learner or model: the SHA-256 of the data it was trained on. Its key is
# the config's alone, so a regenerated dataset under the same id would otherwise reuse it silently.
OFFLINE_DATA_FILE = "data.json"


def check_offline_data(entry: Path, digest: str) -> None:
    """Refuse the cached offline `entry` if it was trained on other data than `digest`'s (an entry
    made before digests were kept is taken as it is)."""
    path = entry / OFFLINE_DATA_FILE
    if not path.is_file():
        return
    kept = read_json(path).get("sha256")
    if kept != digest:
        raise ValueError(f"{entry}: trained on other data (sha256 {str(kept)[:12]}...) than the task's "
                         f"dataset now ({digest[:12]}...): the dataset was made again; delete {entry} "
                         f"to train it on the current data")

# --- The compact record ---
SUMMARY_FILE = "summary.npz"
SUMMARY_FORMAT = 1  # bump when summary.npz's layout changes; a reader names the file it cannot read
# Positions kept per epoch, about: each trajectory's start and every k-th step after it, k =
# ceil(steps / MAX_POSITIONS) (every 8th at 5,000 steps an epoch, under half a maze unit apart:
# the figures draw the path through them, which follows the trajectory at their scale).
MAX_POSITIONS = 700
POSITION_QUANTUM = 1 / 64  # maze units (about a pixel of the figures: 45 to 95 pixels a unit); roundabout m
# The uncertainty grids kept: after the offline phase and after epochs 1, 3, 7 and 15, the maps
# the agents of epochs 1, 2, 4, 8 and 16 used: the rows of the dataset-evolution figure under
# `activerl report --evolution-epochs` 1 4 8 16 (the default) and 1 2 4 8 (the committed maze report).
GRID_EPOCHS = (0, 1, 3, 7, 15)
GRID_LEVELS = 255  # levels of a kept grid's log-uncertainty (uint8; 0 marks a wall)
MAX_CANDIDATES_KEPT = 256  # rho-hat rows scored per epoch at most (float32: 1 KB an epoch)


def without_wall_clock(lines: list[dict]) -> list[dict]:
    """Metrics lines without their `wall_*` fields: what a run computed, which the same config and
    seed reproduce exactly, whatever machine or load ran it."""
    return [{k: v for k, v in line.items() if not k.startswith("wall_")} for line in lines]


class Positions(NamedTuple):
    """Where one epoch's collection went (tasks with positions), as the figures draw it."""

    xy: np.ndarray  # [M, 2] float32: each trajectory's start, then every k-th position of it
    starts: np.ndarray  # [M] bool: True at the trajectory starts
    steps: int  # transitions collected that epoch (M <= steps)


class RunDir:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.config_path = self.root / "config.json"
        self.metrics_path = self.root / "metrics.jsonl"
        self.machine_path = self.root / "machine.jsonl"
        self.collected_dir = self.root / "collected"
        self.checkpoint_dir = self.root / "checkpoint"
        self.figures_dir = self.root / "figures"
        self.same_as_path = self.root / "same_as.json"

    # --- config ---
    def write_config(self, config_dict: dict) -> None:
        atomic_write_json(self.config_path, json_safe(config_dict))

    def read_config(self) -> dict:
        return read_json(self.config_path)

    # --- a run that is another run under a second name ---
    def write_same_as(self, other: Path, why: str) -> None:
        """Record that the run `other` (a run directory) is this run, bit for bit."""
        rel = Path(*[".."] * 2, Path(other).resolve().relative_to(self.root.resolve().parents[1]))
        atomic_write_json(self.same_as_path, {"run": rel.as_posix(), "why": why})

    def same_as(self) -> Path | None:
        """The run directory that stands for this one, if this one is an alias (and has no metrics)."""
        if self.metrics_path.exists() or not self.same_as_path.exists():
            return None
        target = (self.root / read_json(self.same_as_path)["run"]).resolve()
        if not (target / "metrics.jsonl").is_file():
            raise FileNotFoundError(f"{self.same_as_path}: field `run` names {target}, which holds no "
                                    "metrics.jsonl")
        return target

    # --- metrics ---
    def read_metrics(self) -> list[dict]:
        return read_jsonl(self.metrics_path)

    def write_metrics(self, lines: list[dict]) -> None:
        _write_jsonl(self.metrics_path, lines)

    def append_metrics(self, line: dict) -> None:
        # Rewritten whole (it is small), so a kill never leaves half a line behind.
        self.write_metrics([*self.read_metrics(), line])

    def truncate_metrics(self, last_epoch: int) -> None:
        """Drop what the run recorded after `last_epoch` (a resume from its checkpoint): metrics
        lines and the summary's epochs."""
        self.write_metrics([x for x in self.read_metrics() if x["epoch"] <= last_epoch])
        if self.summary_path.is_file():
            self._edit_summary(lambda s: s.truncate(last_epoch))

    # --- machines ---
    def record_start(self, start_epoch: int, machine: dict, offline_learner_machine: dict | None,
                     offline_train_s: float | None = None) -> None:
        """Append a line for this start (or resume) from `start_epoch`; `offline_learner_machine` is
        None where the offline learner was cached before machines were recorded, or there is none.
        `offline_train_s`, the seconds the (possibly cached) offline learner trained, is kept here
        because the cache itself is not committed."""
        lines = [*self.read_machines(), {"start_epoch": start_epoch, "machine": machine,
                                         "offline_learner_machine": offline_learner_machine,
                                         "offline_train_s": offline_train_s}]
        _write_jsonl(self.machine_path, lines)

    def read_machines(self) -> list[dict]:
        """The start lines (empty for a run made before machines were recorded)."""
        return read_jsonl(self.machine_path)

    # --- collected data ---
    def save_collected(self, epoch: int, transitions: Transitions, records: list[dict]) -> None:
        """The epoch's transitions and per-trajectory records in full under collected/ (local: for
        resume checks and analysis on the machine that ran it), and the records' columns in the
        compact summary."""
        base = self.collected_dir / f"epoch_{epoch:03d}"
        fields = {k: getattr(transitions, k) for k in (*FIELDS, "episode_ids")}
        if transitions.sim_states is not None:
            fields["sim_states"] = transitions.sim_states
        atomic_write_with(base.with_suffix(".npz"), lambda p: np.savez_compressed(p, **fields))
        atomic_write_json(base.with_suffix(".json"), json_safe({"epoch": epoch, "trajectories": records}))
        self.record_trajectories(epoch, records)

    def load_collected(self, epoch: int) -> Transitions:
        """The epoch's transitions (only where the run was made: collected/ is not committed)."""
        path = (self.collected_dir / f"epoch_{epoch:03d}").with_suffix(".npz")
        if not path.is_file():
            raise FileNotFoundError(f"no collected transitions for epoch {epoch} at {path}")
        z = np.load(path)
        return Transitions(**{k: z[k] for k in z.files if k != "sim_states"},
                           sim_states=z["sim_states"] if "sim_states" in z.files else None, source=str(path))

    def save_positions(self, epoch: int, transitions: Transitions, xy: np.ndarray,
                       start_record: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """Where the epoch's trajectories started and went (`xy` [N, 2], the task's positions of
        their rows), in the compact summary, with what `start_record(rows)` keeps of each start
        (`Task.start_record`; None: the whole observation)."""
        starts = np.zeros(len(transitions), bool)
        starts[transitions.episode_starts()] = True
        rows = np.flatnonzero(starts)
        kept = transitions.observations[rows] if start_record is None else start_record(rows)
        self.record_positions(epoch, xy, starts, kept)

    def save_uncertainty_grid(self, epoch: int, grid: np.ndarray, resolution: int) -> None:
        """The model's state-uncertainty grid after `epoch` (maze tasks), kept in the summary for
        the epochs in GRID_EPOCHS (the ones the figures draw)."""
        if epoch in GRID_EPOCHS:
            self._edit_summary(lambda s: s.set_grid(epoch, grid, resolution))

    def save_candidate_uncertainty(self, epoch: int, uncertainty: np.ndarray) -> None:
        """Every rho-hat candidate's state uncertainty [C] under the model after `epoch` (the one
        the next epoch's agent scores starts with), in the summary; replaces what the epoch had."""
        u = np.asarray(uncertainty, np.float32)
        if u.ndim != 1 or not 0 < len(u) <= MAX_CANDIDATES_KEPT:
            raise ValueError(f"{self.root} epoch {epoch}: expect 1 to {MAX_CANDIDATES_KEPT} candidate "
                             f"uncertainties [C], actually: shape {u.shape}")
        self._edit_summary(lambda s: s.set_candidates(epoch, u))

    def load_candidate_uncertainty(self, epoch: int) -> np.ndarray | None:
        """The candidates' uncertainties [C] float32 after `epoch` (row i = rho-hat's row i), or None
        where the summary keeps none for it (a task without a small pool, a run made before)."""
        return self._read_summary().candidates.get(epoch)

    # --- the compact summary (summary.npz) ---
    @property
    def summary_path(self) -> Path:
        return self.root / SUMMARY_FILE

    def record_trajectories(self, epoch: int, records: list[dict]) -> None:
        """Put the columns of `records` (dicts of `TrajectoryRecord` fields) as epoch `epoch`'s
        trajectories in the summary, replacing any the epoch had (a resumed epoch)."""
        columns = trajectory_columns(records, source=f"{self.root} epoch {epoch}")
        self._edit_summary(lambda s: s.trajectories.update({epoch: columns}))

    def record_positions(self, epoch: int, xy: np.ndarray, starts: np.ndarray,
                         start_observations: np.ndarray) -> None:
        """Put epoch `epoch`'s positions in the summary: `xy` [N, 2] of every collected step,
        `starts` [N] True at each trajectory's first step, `start_observations` [T, obs_dim] the
        observations there (kept exactly, the rest subsampled and quantised)."""
        encoded = encode_positions(xy, starts, start_observations, source=f"{self.root} epoch {epoch}")
        self._edit_summary(lambda s: s.positions.update({epoch: encoded}))

    def load_trajectories(self, epoch: int | None = None) -> dict[str, np.ndarray]:
        """Columns over the trajectories of `epoch` (default: every epoch, in order), each an
        array with one row per trajectory: `epoch`, `episode_return`, `length`, `stop_reason`
        (str), `threshold`, `candidates_max_uncertainty` and `candidates_median_uncertainty`
        (NaN where the start came from rho), `travel_steps`, `travel_reached` (1, 0, or -1: no
        travel), `travel_target` (reach runs; NaN rows: no travel), and `start_observation`
        [T, obs_dim or the task's `start_features`] where the summary holds the epochs' positions
        (tasks with positions)."""
        summary = self._read_summary()
        epochs = sorted(summary.trajectories) if epoch is None else [epoch]
        if not epochs or any(e not in summary.trajectories for e in epochs):
            raise FileNotFoundError(f"{self.summary_path}: no trajectories recorded for "
                                    f"{'any epoch' if epoch is None else f'epoch {epoch}'}")
        parts = [summary.trajectories[e] for e in epochs]
        columns = _concatenate_columns(parts, source=str(self.summary_path))
        columns["epoch"] = np.repeat(np.array(epochs, np.int32), [len(p["length"]) for p in parts])
        if all(e in summary.positions for e in epochs):
            columns["start_observation"] = np.concatenate(
                [summary.positions[e]["start_observation"] for e in epochs]).astype(np.float32)
        return columns

    def load_positions(self, epoch: int) -> Positions:
        summary = self._read_summary()
        if epoch not in summary.positions:
            raise FileNotFoundError(f"no collected positions for epoch {epoch} in {self.summary_path}")
        return decode_positions(summary.positions[epoch])

    def load_uncertainty_grid(self, epoch: int) -> tuple[np.ndarray, int] | None:
        """(grid [ny, nx] float32, NaN on walls; pixels per maze cell), or None where the summary
        keeps no grid for `epoch` (see GRID_EPOCHS)."""
        summary = self._read_summary()
        if epoch not in summary.grids:
            return None
        return summary.grid(epoch), summary.grid_resolution

    def _read_summary(self) -> _Summary:
        return _Summary.load(self.summary_path) if self.summary_path.is_file() else _Summary()

    def _edit_summary(self, edit) -> None:
        summary = self._read_summary()
        edit(summary)
        summary.save(self.summary_path)

    # --- checkpoints ---
    def save_checkpoint(self, epoch: int, learner_def, learner_state, model_def, model_state,
                        buffer: ReplayBuffer, state: dict) -> Path:
        name = f"epoch_{epoch:03d}"
        d = self.checkpoint_dir / name
        if d.exists():
            shutil.rmtree(d)
        d.mkdir(parents=True)
        learner_def.save(learner_state, d / "learner.msgpack")
        model_def.save(model_state, d / "model.msgpack")
        buffer.save(d / "buffer.npz")
        atomic_write_json(d / "state.json", json_safe({"epoch": epoch, **state}))
        atomic_write_text(self.checkpoint_dir / "LATEST", name + "\n")
        for old in self.checkpoint_dir.glob("epoch_*"):
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
        return d

    def latest_checkpoint(self) -> Path | None:
        latest = self.checkpoint_dir / "LATEST"
        if not latest.exists():
            return None
        d = self.checkpoint_dir / latest.read_text().strip()
        if not (d / "state.json").is_file():
            raise FileNotFoundError(f"{latest} names {d.name}, which is missing or incomplete")
        return d


def _write_jsonl(path: Path, lines: list[dict]) -> None:
    # Rewritten whole and atomically (these files are small), so a kill never leaves half a line.
    atomic_write_text(path, "".join(json.dumps(json_safe(x)) + "\n" for x in lines))


# --- summary.npz: columns in, columns out ---

# Per-trajectory record fields kept as columns: (dtype, value for a missing field or None).
# `episode_return` and `length` are required (the report's collection table); the rest are for
# the analysis scripts and have a "not there" value (older records lack the travel fields).
_NUMBER_COLUMNS: dict[str, tuple[type, float | int | None]] = {
    "episode_return": (np.float64, None),  # float64: a float32 sum of dense rewards is not exact
    "length": (np.int32, None),
    "threshold": (np.float32, np.nan),
    "candidates_max_uncertainty": (np.float32, np.nan),
    "candidates_median_uncertainty": (np.float32, np.nan),
    "travel_steps": (np.int32, 0),
}
_STOP_REASON_CODES = np.uint8  # `trajectories.stop_reason` indexes `trajectories.stop_reason_names`


def trajectory_columns(records: list[dict], source: str) -> dict[str, np.ndarray]:
    """The summary's columns of one epoch's trajectory records (see the module docstring)."""
    if not records:
        raise ValueError(f"{source}: no trajectory records to keep")
    columns = {}
    for name, (dtype, missing) in _NUMBER_COLUMNS.items():
        values = [r.get(name) for r in records]
        if missing is None and any(v is None for v in values):
            raise ValueError(f"{source}: a trajectory record has no `{name}`, which the report needs")
        columns[name] = np.array([missing if v is None else v for v in values], dtype)
    columns["stop_reason"] = np.array([r.get("stop_reason") or "" for r in records], str)
    reached = [r.get("travel_reached") for r in records]
    columns["travel_reached"] = np.array([-1 if v is None else int(bool(v)) for v in reached], np.int8)
    targets = [r.get("travel_target") for r in records]
    if any(t is not None for t in targets):
        width = len(next(t for t in targets if t is not None))
        columns["travel_target"] = np.array([[np.nan] * width if t is None else t for t in targets],
                                            np.float32)
    return columns


def _concatenate_columns(parts: list[dict[str, np.ndarray]], source: str) -> dict[str, np.ndarray]:
    """Epochs' columns stacked; `travel_target`, where only some epochs have it, NaN in the others."""
    names = list(parts[0])
    if "travel_target" not in names and any("travel_target" in p for p in parts):
        names.append("travel_target")
    out = {}
    for name in names:
        if name == "travel_target":
            width = next(p[name].shape[1] for p in parts if name in p)
            out[name] = np.concatenate([p.get(name, np.full((len(p["length"]), width), np.nan, np.float32))
                                        for p in parts])
        else:
            missing = [i for i, p in enumerate(parts) if name not in p]
            if missing:
                raise ValueError(f"{source}: column `{name}` is missing from part {missing[0]}")
            out[name] = np.concatenate([p[name] for p in parts])
    return out


def encode_positions(xy: np.ndarray, starts: np.ndarray, start_observations: np.ndarray,
                     source: str) -> dict[str, np.ndarray]:
    """One epoch's positions, compactly: each trajectory's first observation exactly, then every
    k-th of its positions (k = ceil(steps / MAX_POSITIONS)), as steps on a grid of
    POSITION_QUANTUM from the previous kept position of the same trajectory (small integers,
    which compress to about a byte a position)."""
    xy, starts = np.asarray(xy, np.float32), np.asarray(starts, bool)
    start_observations = np.asarray(start_observations, np.float32)
    n = len(xy)
    if n == 0 or xy.ndim != 2 or xy.shape[1] != 2 or starts.shape != (n,) or not starts[0]:
        raise ValueError(f"{source}: expect positions [N, 2] with N > 0 and `starts` [N] True at "
                         f"index 0, actually: positions {xy.shape}, starts {starts.shape}")
    first = np.flatnonzero(starts)
    if len(first) != len(start_observations):
        raise ValueError(f"{source}: {len(first)} trajectory starts but {len(start_observations)} "
                         "start observations")
    if not np.allclose(xy[first], start_observations[:, :2], atol=0.01):  # float16 positions of old runs
        raise ValueError(f"{source}: the start observations are not at the trajectories' first positions")
    stride = max(1, -(-n // MAX_POSITIONS))
    segment = np.cumsum(starts) - 1  # [N] trajectory index of each step
    kept = ((np.arange(n) - first[segment]) % stride == 0) & ~starts
    base = _quantise(start_observations[:, :2])  # [T, 2]
    q, seg = _quantise(xy[kept]), segment[kept]
    previous = np.concatenate([q[:1], q[:-1]])
    opens = np.ones(len(seg), bool)  # the first kept step of a trajectory
    opens[1:] = seg[1:] != seg[:-1]
    previous[opens] = base[seg[opens]]
    delta = q - previous
    reach = int(np.abs(delta).max()) if len(delta) else 0
    dtype = np.int8 if reach <= 127 else np.int16 if reach <= 32767 else np.int32
    return {"stride": np.int32(stride), "steps": np.int32(n), "start_observation": start_observations,
            "points": np.bincount(seg, minlength=len(first)).astype(np.int32), "delta": delta.astype(dtype)}


def decode_positions(encoded: dict[str, np.ndarray]) -> Positions:
    """The inverse of `encode_positions`: starts exact, the kept steps to within POSITION_QUANTUM / 2."""
    start_xy = np.asarray(encoded["start_observation"], np.float32)[:, :2]
    points = np.asarray(encoded["points"], np.int64)
    delta = np.asarray(encoded["delta"], np.int64).reshape(-1, 2)
    n_traj = len(points)
    seg = np.repeat(np.arange(n_traj), points)  # [P] trajectory of each kept step
    opens = np.concatenate([[0], np.cumsum(points)[:-1]])  # index in `delta` of each trajectory's first
    summed = np.concatenate([np.zeros((1, 2), np.int64), np.cumsum(delta, axis=0)])
    q = _quantise(start_xy)[seg] + summed[1:] - summed[opens][seg]
    xy = np.empty((n_traj + len(delta), 2), np.float32)
    starts = np.zeros(len(xy), bool)
    at_start = opens + np.arange(n_traj)  # each trajectory: its start, then its kept steps
    xy[at_start], starts[at_start] = start_xy, True
    xy[np.arange(len(delta)) + seg + 1] = q * POSITION_QUANTUM
    return Positions(xy, starts, int(encoded["steps"]))


def _quantise(xy: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(xy, np.float64) / POSITION_QUANTUM).astype(np.int64)


class _Summary:
    """summary.npz in memory: per epoch, its trajectory columns, its encoded positions and its
    uncertainty grid. On disk each part is one set of arrays over all its epochs."""

    def __init__(self):
        self.trajectories: dict[int, dict[str, np.ndarray]] = {}
        self.positions: dict[int, dict[str, np.ndarray]] = {}
        self.grids: dict[int, tuple[np.ndarray, tuple[float, float]]] = {}  # epoch -> (levels, log range)
        self.grid_resolution: int | None = None
        self.candidates: dict[int, np.ndarray] = {}  # epoch -> [C] float32 candidate uncertainties

    def set_candidates(self, epoch: int, uncertainty: np.ndarray) -> None:
        widths = {len(u) for e, u in self.candidates.items() if e != epoch}
        if widths and widths != {len(uncertainty)}:
            raise ValueError(f"Expect {widths.pop()} candidate uncertainties at every epoch of a run, "
                             f"actually: {len(uncertainty)} at epoch {epoch}")
        self.candidates[epoch] = uncertainty

    def set_grid(self, epoch: int, grid: np.ndarray, resolution: int) -> None:
        """Keep `grid` as the logarithm of its values on GRID_LEVELS levels between its smallest
        and largest positive value (0 marks a wall, NaN). The figure draws it on a logarithmic
        scale of 256 colours, so it cannot tell the levels from the values; a value <= 0, which
        that scale cannot show either, is kept as the smallest."""
        if self.grid_resolution is not None and resolution != self.grid_resolution:
            raise ValueError(f"Expect every grid of a run at resolution {self.grid_resolution}, "
                             f"actually: {resolution} at epoch {epoch}")
        grid = np.asarray(grid, np.float64)
        valid = np.isfinite(grid)
        positive = grid[valid & (grid > 0)]
        floor, top = (positive.min(), positive.max()) if len(positive) else (1.0, 1.0)
        lo, hi = float(np.log(floor)), float(np.log(top))
        logs = np.log(np.maximum(grid[valid], floor))
        levels = np.zeros(grid.shape, np.uint8)
        levels[valid] = 1 + np.round((logs - lo) / max(hi - lo, 1e-12) * (GRID_LEVELS - 1))
        self.grids[epoch] = (levels, (lo, hi))
        self.grid_resolution = int(resolution)

    def grid(self, epoch: int) -> np.ndarray:
        levels, (lo, hi) = self.grids[epoch]
        out = np.full(levels.shape, np.nan, np.float32)
        known = levels > 0
        out[known] = np.exp(lo + (levels[known] - 1.0) / (GRID_LEVELS - 1) * (hi - lo))
        return out

    def truncate(self, last_epoch: int) -> None:
        for part in (self.trajectories, self.positions, self.grids, self.candidates):
            for epoch in [e for e in part if e > last_epoch]:
                del part[epoch]

    # --- on disk ---
    def save(self, path: Path) -> None:
        arrays = {"format": np.int32(SUMMARY_FORMAT)}
        if self.trajectories:
            epochs = sorted(self.trajectories)
            parts = [self.trajectories[e] for e in epochs]
            columns = _concatenate_columns(parts, source=str(path))
            names, codes = np.unique(columns.pop("stop_reason"), return_inverse=True)
            arrays |= {f"trajectories.{k}": v for k, v in columns.items()}
            counts = [len(p["length"]) for p in parts]
            arrays["trajectories.epoch"] = np.repeat(np.array(epochs, np.int32), counts)
            arrays["trajectories.stop_reason"] = codes.astype(_STOP_REASON_CODES)
            arrays["trajectories.stop_reason_names"] = names
        if self.positions:
            epochs = sorted(self.positions)
            parts = [self.positions[e] for e in epochs]
            arrays["positions.epoch"] = np.array(epochs, np.int32)
            arrays["positions.trajectories"] = np.array([len(p["points"]) for p in parts], np.int32)
            for name in ("stride", "steps"):  # one value per epoch
                arrays[f"positions.{name}"] = np.array([p[name] for p in parts], np.int32)
            for name in ("start_observation", "points", "delta"):  # rows of trajectories, of kept steps
                values = [p[name] for p in parts]
                arrays[f"positions.{name}"] = np.concatenate(values).astype(np.result_type(*values))
        if self.grids:
            epochs = sorted(self.grids)
            arrays["grids.epoch"] = np.array(epochs, np.int32)
            arrays["grids.resolution"] = np.int32(self.grid_resolution)
            arrays["grids.log_uncertainty"] = np.stack([self.grids[e][0] for e in epochs])
            arrays["grids.log_range"] = np.array([self.grids[e][1] for e in epochs], np.float64)
        if self.candidates:
            epochs = sorted(self.candidates)
            arrays["candidates.epoch"] = np.array(epochs, np.int32)
            arrays["candidates.uncertainty"] = np.stack([self.candidates[e] for e in epochs])  # [E, C]

        def write(tmp: Path) -> None:
            # An .npz (np.load reads it) compressed with LZMA: about a tenth smaller than deflate here.
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_LZMA) as z:
                for name, value in arrays.items():
                    with z.open(f"{name}.npy", "w") as f:
                        np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)

        atomic_write_with(path, write)

    @classmethod
    def load(cls, path: Path) -> _Summary:
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
            raise ValueError(f"{path} is not a readable run summary: {e}") from e
        found = int(data["format"]) if "format" in data else None
        if found != SUMMARY_FORMAT:
            raise ValueError(f"{path}: field `format` is {found}; this activerl reads {SUMMARY_FORMAT}")
        out = cls()
        if "trajectories.epoch" in data:
            out.trajectories = _split_trajectories(data)
        if "positions.epoch" in data:
            out.positions = _split_positions(data)
        if "grids.epoch" in data:
            out.grid_resolution = int(data["grids.resolution"])
            for epoch, levels, (lo, hi) in zip(data["grids.epoch"], data["grids.log_uncertainty"],
                                               data["grids.log_range"], strict=True):
                out.grids[int(epoch)] = (levels, (float(lo), float(hi)))
        if "candidates.epoch" in data:
            out.candidates = {int(e): u for e, u in zip(data["candidates.epoch"],
                                                        data["candidates.uncertainty"], strict=True)}
        return out


def _split_trajectories(data: dict[str, np.ndarray]) -> dict[int, dict[str, np.ndarray]]:
    columns = {k.removeprefix("trajectories."): v for k, v in data.items() if k.startswith("trajectories.")}
    epoch_of_row, names = columns.pop("epoch"), columns.pop("stop_reason_names")
    columns["stop_reason"] = names[columns["stop_reason"]]
    out = {}
    for epoch in np.unique(epoch_of_row):
        part = {k: v[epoch_of_row == epoch] for k, v in columns.items()}
        if "travel_target" in part and np.isnan(part["travel_target"]).all():
            del part["travel_target"]  # this epoch had no travel
        out[int(epoch)] = part
    return out


def _split_positions(data: dict[str, np.ndarray]) -> dict[int, dict[str, np.ndarray]]:
    points = data["positions.points"]
    # each epoch's rows: of its trajectories (at least one an epoch), then of their kept steps
    traj_ends = np.cumsum(data["positions.trajectories"])
    step_ends = np.cumsum(points)[traj_ends - 1]
    out = {}
    for i, epoch in enumerate(data["positions.epoch"]):
        rows = slice(traj_ends[i - 1] if i else 0, traj_ends[i])
        steps = slice(step_ends[i - 1] if i else 0, step_ends[i])
        out[int(epoch)] = {"stride": data["positions.stride"][i], "steps": data["positions.steps"][i],
                           "start_observation": data["positions.start_observation"][rows],
                           "points": points[rows], "delta": data["positions.delta"][steps]}
    return out
