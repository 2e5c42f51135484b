"""`activerl run`: one experiment per seed, with a progress bar and a summary table.

The flags are generated from the config tree (`ExperimentConfig`, its `agent`, `learner_config` and
`model_config`), so every field is settable and its `--help` text is the field's comment. Values
come in three layers: the task family's preset, the method's preset, then the flags given. The
flags that choose the presets (`--task`, `--method`, `--learner`, `--model`, `--protocol`) are
read first; `activerl run --task T --method M --help` shows the defaults of that combination.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import typing

import tyro

# Shown by `--help` without `--task`.
HELP_TASK = "maze2d-medium-easy"


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How the runs are executed (not part of any run's config)."""

    seeds: tuple[int, ...] = (0,)  # one run per seed, one after the other
    runs_dir: str = "runs"  # root of the run directories
    resume: bool = False  # continue runs from their last epoch checkpoint
    progress: bool = True  # show a progress bar
    tensorboard: bool = False  # also write TensorBoard event files (needs the `tensorboard` extra)

    def __post_init__(self):
        if not self.seeds:
            raise ValueError("Expect `--seeds` to name at least one seed, actually: none")
        bad = [s for s in self.seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
        if bad:
            raise ValueError(f"Expect `--seeds` to be integers >= 0, actually: {' '.join(map(str, bad))}")


def _preset_choices(argv: list[str]) -> dict:
    """The flags that choose the presets, read before the config's own flags exist."""
    parser = argparse.ArgumentParser(add_help=False)
    for flag in ("task", "method", "learner", "model", "protocol"):
        parser.add_argument(f"--{flag}")
    known, _ = parser.parse_known_args(argv)
    return {k: v for k, v in vars(known).items() if v is not None}


@functools.cache
def _command_class(learner_cls: type, model_cls: type) -> type:
    """A `RunCommand` dataclass whose config names the concrete learner and model configs (tyro
    needs concrete types to make their flags); `seed` is left out in favour of `--seeds`."""
    from activerl.experiment.config import ExperimentConfig

    concrete = dataclasses.dataclass(frozen=True)(type("ExperimentConfig", (ExperimentConfig,), {
        "__annotations__": {"seed": tyro.conf.Suppress[int], "learner_config": learner_cls,
                            "model_config": model_cls},
        "__module__": ExperimentConfig.__module__, "__qualname__": "ExperimentConfig",
        "__doc__": ExperimentConfig.__doc__}))
    return dataclasses.make_dataclass("RunCommand", [
        ("config", typing.Annotated[concrete, tyro.conf.arg(name="")]),
        ("options", typing.Annotated[RunOptions, tyro.conf.arg(name="")]),
    ], frozen=True)


def parse(argv: list[str]) -> tuple[list, RunOptions]:
    """Every seed's validated config and the run options; raises ValueError on bad input, before any
    work starts."""
    from activerl.experiment.config import ExperimentConfig, make_config

    choices = _preset_choices(argv)
    task = choices.pop("task", None)
    if task is None and not {"-h", "--help"} & set(argv):
        raise ValueError("Expect `--task` (e.g. maze2d-medium-easy; `activerl data list` shows them all)")
    model = {"model": choices["model"]} if "model" in choices else {}
    preset = make_config(task or HELP_TASK, choices.pop("method", "active"), choices.pop("learner", None),
                         0, choices.pop("protocol", "cpu"), **model)
    cls = _command_class(type(preset.learner_config), type(preset.model_config))
    config_cls = typing.get_args(dataclasses.fields(cls)[0].type)[0]
    default = cls(config=config_cls(**{f.name: getattr(preset, f.name) for f in dataclasses.fields(preset)}),
                  options=RunOptions())
    command = tyro.cli(cls, default=default, args=argv, prog="activerl run",
                       description="Run the offline phase (cached) and the active epochs of one method "
                                   "on one task.")
    fields = {f.name: getattr(command.config, f.name) for f in dataclasses.fields(ExperimentConfig)}
    configs = [ExperimentConfig(**{**fields, "seed": seed}) for seed in command.options.seeds]
    return configs, command.options


def summary_table(title: str, rows: list[tuple[str, list[dict]]]):
    """A rich table: per run, the offline, final, last-two-mean and best scores."""
    from rich.table import Table

    table = Table(title=title)
    for col in ("run", "offline", "final", "last-2 mean", "best", "env steps"):
        table.add_column(col, justify="right" if col != "run" else "left")
    for name, metrics in rows:
        scores = [m["score_mean"] for m in metrics]
        last2 = sum(scores[-2:]) / len(scores[-2:])
        table.add_row(name, f"{scores[0]:.1f}", f"{scores[-1]:.1f}", f"{last2:.1f}", f"{max(scores):.1f}",
                      str(metrics[-1]["env_steps"]))
    return table


def score_scale_name(task) -> str:
    """Whose reference returns `score_mean` uses: locomotion tasks have only D4RL's."""
    return "D4RL" if task.reference_returns == task.d4rl_reference_returns else "our"


def main(argv: list[str]) -> int:
    configs, options = parse(argv)  # a ValueError reaches the user as one line (activerl.cli.main)
    from rich.console import Console

    from activerl.experiment.loop import run_experiment
    from activerl.progress import progress_for
    from activerl.tasks import get_task

    rows = []
    for cfg in configs:
        label = f"{cfg.task} {cfg.run_name} seed {cfg.seed}"
        with progress_for(label, options.progress) as progress:
            metrics = run_experiment(cfg, options.runs_dir, resume=options.resume, progress=progress,
                                     tensorboard=options.tensorboard)
        rows.append((f"{cfg.run_name} seed {cfg.seed}", metrics))
    scale = score_scale_name(get_task(configs[0].task))
    Console().print(summary_table(f"{configs[0].task}: normalised score ({scale} reference returns)", rows))
    return 0
