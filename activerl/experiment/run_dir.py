"""The files of one run, and the shared offline-phase cache beside them.

    <runs>/<task>/<learner>-<method>[+<variant>]/seed<k>/
        config.json            everything needed to rerun
        metrics.jsonl          one line per epoch (epoch 0 = the offline policy)
        machine.jsonl          one line per start or resume: its epoch, the machine and numeric
                               stack (`activerl.machine`), and what the offline learner was trained on
        collected/epoch_XXX.json   per-trajectory records (start, why it stopped, uncertainties)
        collected/epoch_XXX.npz    the transitions collected that epoch
        collected/epoch_XXX_positions.npz     maze tasks: collected (x, y) and starts (small)
        collected/epoch_XXX_uncertainty.npz   maze tasks: the model's uncertainty grid after it
        checkpoint/LATEST      name of the newest complete checkpoint directory
        checkpoint/epoch_XXX/  learner, model, buffer, state.json
        figures/
        same_as.json           instead of metrics and collected data: the run made by the same
                               config under another name (`sweep.find_same_run`), which stands for it
    <runs>/<task>/_offline/learner-<name>-<hash>/   offline learner + its evaluation + machine.json
    <runs>/<task>/_offline/model-<name>-<hash>/     offline uncertainty model

Every file is written atomically; a checkpoint counts only once LATEST names it.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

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
        self.write_metrics([x for x in self.read_metrics() if x["epoch"] <= last_epoch])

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
        base = self.collected_dir / f"epoch_{epoch:03d}"
        fields = {k: getattr(transitions, k) for k in (*FIELDS, "episode_ids")}
        if transitions.sim_states is not None:
            fields["sim_states"] = transitions.sim_states
        atomic_write_with(base.with_suffix(".npz"), lambda p: np.savez_compressed(p, **fields))
        atomic_write_json(base.with_suffix(".json"), json_safe({"epoch": epoch, "trajectories": records}))

    def load_collection_records(self, epoch: int) -> list[dict]:
        """The per-trajectory records of `epoch` (what `save_collected` wrote beside the data)."""
        path = (self.collected_dir / f"epoch_{epoch:03d}").with_suffix(".json")
        if not path.is_file():
            raise FileNotFoundError(f"no collection records for epoch {epoch} at {path}")
        return read_json(path)["trajectories"]

    def load_collected(self, epoch: int) -> Transitions:
        path = (self.collected_dir / f"epoch_{epoch:03d}").with_suffix(".npz")
        if not path.is_file():
            raise FileNotFoundError(f"no collected transitions for epoch {epoch} at {path}")
        z = np.load(path)
        return Transitions(**{k: z[k] for k in z.files if k != "sim_states"},
                           sim_states=z["sim_states"] if "sim_states" in z.files else None, source=str(path))

    def save_positions(self, epoch: int, transitions: Transitions) -> None:
        """Maze tasks: the (x, y) of each collected state (float16) and which ones start a
        trajectory; small enough to commit, and all the figures need."""
        starts = np.zeros(len(transitions), bool)
        starts[transitions.episode_starts()] = True
        path = self.collected_dir / f"epoch_{epoch:03d}_positions.npz"
        xy = transitions.observations[:, :2].astype(np.float16)
        atomic_write_with(path, lambda p: np.savez_compressed(p, xy=xy, starts=starts))

    def load_positions(self, epoch: int) -> tuple[np.ndarray, np.ndarray]:
        path = self.collected_dir / f"epoch_{epoch:03d}_positions.npz"
        if not path.is_file():
            raise FileNotFoundError(f"no collected positions for epoch {epoch} at {path}")
        z = np.load(path)
        return z["xy"].astype(np.float32), z["starts"]

    def save_uncertainty_grid(self, epoch: int, grid: np.ndarray, resolution: int) -> None:
        """The model's state-uncertainty grid after `epoch` (maze tasks), for figures."""
        path = self.collected_dir / f"epoch_{epoch:03d}_uncertainty.npz"
        atomic_write_with(path, lambda p: np.savez_compressed(p, uncertainty=grid.astype(np.float32),
                                                              resolution=resolution))

    def load_uncertainty_grid(self, epoch: int) -> tuple[np.ndarray, int] | None:
        path = self.collected_dir / f"epoch_{epoch:03d}_uncertainty.npz"
        if not path.is_file():
            return None
        z = np.load(path)
        return z["uncertainty"], int(z["resolution"])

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
