"""A sweep's grid, from a small TOML file: blocks of tasks x methods x variants x seeds, each
trial one `make_config`.

    runs_dir = "benchmarks/runs/maze2d"    # optional; relative to the current directory
    protocol = "cpu"                       # optional default of every block
    seeds = [0, 1, 2]                      # optional default of every block

    [variants.y25k]                        # a named departure from the presets
    learner_steps_per_epoch = 25000        # top-level ExperimentConfig fields
    agent = { "termination.rule" = "horizon", "termination.max_trajectory_steps" = "none" }
    learner_config = { critic_layer_norm = true }
    model_config = { hidden = 512 }

    [[trials]]                             # one block: the product of its lists
    name = "main"                          # optional; `--blocks main` picks main and main-*
    tasks = ["maze2d-medium-easy", "maze2d-large-easy"]
    methods = ["finetune", "active"]
    variants = ["", "y25k"]                # optional, default [""] (the presets)
    learner = "td3bc"                      # optional, default: the task family's learner
    seeds = [0, 1]                         # optional, else the file's
    protocol = "online"                    # optional, else the file's

`[variants.""]` (TOML's quoted empty key) overrides the presets' own trials, the variant "" that a
block gets without `variants` (locomotion's grid sets its evaluation episodes so); other variants
do not inherit it. TOML has no null: the string "none" stands for None (e.g. no trajectory cap). Lists become
tuples (hidden sizes)."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

from activerl.experiment.config import ExperimentConfig, make_config

TOP_KEYS = {"runs_dir", "protocol", "seeds", "variants", "trials"}
BLOCK_KEYS = {"name", "tasks", "methods", "variants", "learner", "seeds", "protocol"}
NESTED_OVERRIDES = {"agent": "agent_overrides", "learner_config": "learner_overrides",
                    "model_config": "model_overrides"}


@dataclasses.dataclass(frozen=True)
class Trial:
    """One run of the sweep, and the grid blocks that make it (a run may sit in several: a table's
    block and the ablation block that also holds it)."""

    config: ExperimentConfig
    blocks: tuple[str, ...]

    @property
    def block(self) -> str:
        return self.blocks[0]

    @property
    def label(self) -> str:
        return f"{self.config.task} {self.config.run_name} seed {self.config.seed}"


@dataclasses.dataclass(frozen=True)
class Grid:
    source: str
    runs_dir: str | None
    trials: tuple[Trial, ...]


def _value(v):
    if v == "none":
        return None
    if isinstance(v, list):
        return tuple(_value(x) for x in v)
    if isinstance(v, dict):
        return {k: _value(x) for k, x in v.items()}
    return v


def variant_overrides(name: str, table: dict, where: str) -> dict:
    """The `make_config` keywords of one `[variants.<name>]` table."""
    if not isinstance(table, dict):
        raise ValueError(f"{where}: expect [variants.{name}] to be a table, actually: {table!r}")
    kwargs = {}
    for key, value in table.items():
        if key in NESTED_OVERRIDES:
            if not isinstance(value, dict):
                raise ValueError(f"{where}: expect variants.{name}.{key} to be a table of fields, "
                                 f"actually: {value!r}")
            kwargs[NESTED_OVERRIDES[key]] = _value(value)
        elif key in ("task", "method", "learner", "seed", "protocol", "variant"):
            raise ValueError(f"{where}: variants.{name}.{key} is set by the trial block, not a variant")
        else:
            kwargs[key] = _value(value)
    return kwargs


def _str_list(block: dict, key: str, where: str, default=None) -> list:
    value = block.get(key, default)
    if value is None:
        raise ValueError(f"{where}: missing `{key}`")
    if not isinstance(value, list) or not value:
        raise ValueError(f"{where}: expect `{key}` to be a non-empty list, actually: {value!r}")
    return value


def parse_grid(doc: dict, source: str = "<grid>") -> Grid:
    """The trials of a parsed grid document; errors name `source` and the key at fault."""
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; expect some of {sorted(TOP_KEYS)}")
    variants = {"": {}}
    for name, table in doc.get("variants", {}).items():
        variants[name] = variant_overrides(name, table, source)
    blocks = doc.get("trials")
    if not isinstance(blocks, list) or not blocks:
        raise ValueError(f"{source}: expect at least one [[trials]] block")
    trials: dict[tuple, Trial] = {}
    for i, block in enumerate(blocks):
        name = str(block.get("name", f"trials[{i}]"))
        where = f"{source}, [[trials]] {name!r}"
        unknown = sorted(set(block) - BLOCK_KEYS)
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; expect some of {sorted(BLOCK_KEYS)}")
        seeds = _str_list(block, "seeds", where, doc.get("seeds"))
        if not all(isinstance(s, int) and s >= 0 for s in seeds):
            raise ValueError(f"{where}: expect `seeds` to be non-negative integers, actually: {seeds!r}")
        protocol = block.get("protocol", doc.get("protocol", "cpu"))
        for variant in _str_list(block, "variants", where, [""]):
            if variant not in variants:
                raise ValueError(f"{where}: variant {variant!r} is not defined; defined: "
                                 f"{sorted(v for v in variants if v)} (as [variants.<name>])")
            for task in _str_list(block, "tasks", where):
                for method in _str_list(block, "methods", where):
                    for seed in seeds:
                        try:
                            cfg = make_config(task, method, block.get("learner"), seed, protocol,
                                              variant=variant, **_copy(variants[variant]))
                        except (ValueError, KeyError, TypeError) as e:
                            raise ValueError(f"{where} (task {task}, method {method}, variant "
                                             f"{variant!r}, seed {seed}): {e}") from e
                        key = (cfg.task, cfg.run_name, cfg.seed)
                        if key not in trials:
                            trials[key] = Trial(cfg, (name,))
                        elif trials[key].config != cfg:
                            raise ValueError(f"{where}: {cfg.task} {cfg.run_name} seed {seed} is also "
                                             f"made by block {trials[key].block!r} with another config")
                        elif name not in trials[key].blocks:
                            trials[key] = Trial(cfg, (*trials[key].blocks, name))
    runs_dir = doc.get("runs_dir")
    if runs_dir is not None and not isinstance(runs_dir, str):
        raise ValueError(f"{source}: expect `runs_dir` to be a path string, actually: {runs_dir!r}")
    return Grid(source, runs_dir, tuple(trials.values()))


def _copy(kwargs: dict) -> dict:
    # make_config pops from its overrides: give each call its own dicts
    return {k: dict(v) if isinstance(v, dict) else v for k, v in kwargs.items()}


def load_grid(path: str | Path) -> Grid:
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no grid file {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from e
    return parse_grid(doc, str(path))


def _block_matches(block: str, wanted: str) -> bool:
    return block == wanted or block.startswith(f"{wanted}-")


def select(grid: Grid, blocks=None, tasks=None, methods=None, seeds=None) -> list[Trial]:
    """The trials in any of `blocks` (a name picks that block and the blocks `<name>-*`) whose
    task, method and seed are in the given lists (None: any)."""
    known = {b for t in grid.trials for b in t.blocks}
    for wanted in blocks or ():
        if not any(_block_matches(b, wanted) for b in known):
            raise ValueError(f"{grid.source}: no block named {wanted!r} or {wanted}-*; "
                             f"blocks: {sorted(known)}")
    return [t for t in grid.trials
            if (blocks is None or any(_block_matches(b, w) for b in t.blocks for w in blocks))
            and (tasks is None or t.config.task in tasks)
            and (methods is None or t.config.method in methods) and (seeds is None or t.config.seed in seeds)]
