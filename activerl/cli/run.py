"""`activerl run`: one experiment per seed, with a progress bar and a summary table."""

from __future__ import annotations

import dataclasses
import sys

import tyro


@dataclasses.dataclass
class RunArgs:
    """Run the offline phase (cached) and the active epochs of one method on one task."""

    task: str  # e.g. maze2d-large-hard (`activerl data list` shows them all)
    method: str = "active"  # offline, finetune, rnd, active, I+R..A+U, active-{max,mean,min,var},
    # restricted; online-td3 and online-active (no offline data: use protocol online)
    learner: str = "td3bc"  # td3bc, iql, cql, bc
    seeds: tuple[int, ...] = (0,)  # one run per seed, one after the other
    protocol: str = "cpu"  # cpu (fits 2 cores), paper (the appendix's compute) or online (zero dataset)
    runs_dir: str = "runs"  # root of the run directories
    resume: bool = False  # continue runs from their last epoch checkpoint
    epochs: int | None = None  # override the protocol's epoch count
    steps_per_epoch: int | None = None  # override X
    offline_steps: int | None = None  # override N_offline
    learner_steps_per_epoch: int | None = None  # override Y
    model_fit_steps: int | None = None  # override the offline fit of the uncertainty model
    model_refit_steps: int | None = None  # override the per-epoch refit
    eval_episodes: int | None = None  # override evaluation episodes per epoch
    num_samples: int | None = None  # size of the generated full dataset (default: D4RL's)
    learner_online_fraction: float | None = None  # share of learner batches from collected data
    epsilon: float | None = None  # override the exploration probability
    noise_scale: float | None = None  # override beta (candidate-action noise)
    threshold_percentile: float | None = None  # override the early-stop percentile
    max_trajectory_steps: int | None = None  # override the per-trajectory cap
    termination: str | None = None  # override beta: uncertainty (paper), uncertainty-unrewarded, horizon
    reach_tolerance: float | None = None  # restricted: override the travel tolerance (maze: (x, y) units)
    reach_max_steps: int | None = None  # restricted: override the travel-step cap
    variant: str | None = None  # label runs that depart from the preset: dir `<learner>-<method>+<variant>`
    progress: bool = True  # show a progress bar
    tensorboard: bool = False  # also write TensorBoard event files (needs the `tensorboard` extra)


TOP_LEVEL = ("epochs", "steps_per_epoch", "offline_steps", "learner_steps_per_epoch", "model_fit_steps",
             "model_refit_steps", "eval_episodes", "num_samples", "learner_online_fraction", "variant")
AGENT_LEVEL = ("epsilon", "noise_scale", "threshold_percentile", "max_trajectory_steps", "termination",
               "reach_tolerance", "reach_max_steps")


def configs_from_args(args: RunArgs) -> list:
    """Build and validate every seed's config before any work starts."""
    from activerl.experiment.config import make_config

    overrides = {k: getattr(args, k) for k in TOP_LEVEL if getattr(args, k) is not None}
    agent = {k: getattr(args, k) for k in AGENT_LEVEL if getattr(args, k) is not None}
    return [make_config(args.task, args.method, args.learner, seed, args.protocol,
                        agent_overrides=agent, **overrides) for seed in args.seeds]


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
    args = tyro.cli(RunArgs, args=argv, prog="activerl run")
    try:
        configs = configs_from_args(args)
    except ValueError as e:
        print(f"activerl run: {e}", file=sys.stderr)
        return 2
    from rich.console import Console

    from activerl.experiment.loop import run_experiment
    from activerl.experiment.progress import progress_for

    rows = []
    for cfg in configs:
        label = f"{cfg.task} {cfg.run_name} seed {cfg.seed}"
        with progress_for(label, args.progress) as progress:
            metrics = run_experiment(cfg, args.runs_dir, resume=args.resume, progress=progress,
                                     tensorboard=args.tensorboard)
        rows.append((f"{cfg.run_name} seed {cfg.seed}", metrics))
    from activerl.tasks import get_task

    scale = score_scale_name(get_task(args.task))
    Console().print(summary_table(f"{args.task}: normalised score ({scale} reference returns)", rows))
    return 0
