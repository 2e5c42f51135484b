"""Find and read run directories: everything a report shows comes from these files alone."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from activerl.experiment.run_dir import RunDir


@dataclasses.dataclass(frozen=True)
class RunRecord:
    path: Path
    task: str
    learner: str
    method: str
    seed: int
    config: dict
    metrics: tuple[dict, ...]  # one per epoch, epoch 0 = the offline policy

    @property
    def name(self) -> str:
        """The method, with the learner unless it is TD3+BC (`finetune`, `iql-active`)."""
        return self.method if self.learner == "td3bc" else f"{self.learner}-{self.method}"

    @property
    def variant(self) -> str:
        """The protocol variant the run was made under, '' for the presets."""
        return self.config.get("variant") or ""

    @property
    def label(self) -> str:
        """How the run is named in tables: its name and variant (`finetune+online0.5`)."""
        return f"{self.name}+{self.variant}" if self.variant else self.name


def find_runs(root: str | Path) -> list[RunRecord]:
    """Every directory under `root` holding a config.json and a metrics.jsonl, or a config.json and
    a same_as.json: a run that is another under a second name, read from that run's directory."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"runs directory {root} does not exist")
    runs = []
    for config_path in sorted(root.rglob("config.json")):
        run = RunDir(config_path.parent)
        if "_offline" in config_path.parts:
            continue
        run = RunDir(run.same_as() or run.root)
        if not run.metrics_path.exists():
            continue
        try:
            config = json.loads(config_path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{config_path} is not valid JSON: {e}") from e
        for field in ("task", "learner", "method", "seed"):
            if field not in config:
                raise ValueError(f"{config_path} has no field `{field}`")
        metrics = tuple(run.read_metrics())
        if not metrics:
            continue
        runs.append(RunRecord(run.root, config["task"], config["learner"], config["method"],
                              int(config["seed"]), config, metrics))
    if not runs:
        raise FileNotFoundError(f"no run directories (config.json + metrics.jsonl) under {root}")
    return runs


def group_runs(runs: list[RunRecord]) -> dict[str, dict[str, list[RunRecord]]]:
    """task -> label -> runs (one per seed), sorted by seed."""
    out: dict[str, dict[str, list[RunRecord]]] = {}
    for r in runs:
        out.setdefault(r.task, {}).setdefault(r.label, []).append(r)
    for by_label in out.values():
        for label in by_label:
            by_label[label].sort(key=lambda r: r.seed)
    return out
