"""`activerl run`: one experiment per seed, with a progress bar and a summary table."""

from __future__ import annotations

import dataclasses
import sys

import tyro


@dataclasses.dataclass
class RunArgs:
    """Run the offline phase (cached) and the active epochs of one method on one task."""

    task: str  # e.g. maze2d-large-hard (`activerl data list` shows them all)
    method: str = "active"  # offline, finetune, rnd, active, I+R..A+U, D+R..D+U, active-{max,mean,min,var},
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
    # override beta: uncertainty (paper), uncertainty-unrewarded, uncertainty-until-reward, horizon
    termination: str | None = None
    start_at_rest: bool | None = None  # active/random starts: zero the candidates' velocities (maze2d)
    candidates: str | None = None  # active/random starts: draw the candidates from rho-hat (paper) or rho
    rho_start_fraction: float | None = None  # active/random starts: this share starts from rho instead
    reach_tolerance: float | None = None  # restricted: override the travel tolerance (maze: (x, y) units)
    reach_max_steps: int | None = None  # restricted: override the travel-step cap
    travel_only_from_known: bool | None = None  # restricted: no travel from a reset that is unknown
    learner_set: tuple[str, ...] = ()  # learner config fields, FIELD=VALUE (e.g. critic_layer_norm=true)
    model_set: tuple[str, ...] = ()  # uncertainty-model config fields, FIELD=VALUE (e.g. num_members=3)
    variant: str | None = None  # label runs that depart from the preset: dir `<learner>-<method>+<variant>`
    progress: bool = True  # show a progress bar
    tensorboard: bool = False  # also write TensorBoard event files (needs the `tensorboard` extra)


TOP_LEVEL = ("epochs", "steps_per_epoch", "offline_steps", "learner_steps_per_epoch", "model_fit_steps",
             "model_refit_steps", "eval_episodes", "num_samples", "learner_online_fraction", "variant")
AGENT_LEVEL = ("epsilon", "noise_scale", "threshold_percentile", "max_trajectory_steps", "termination",
               "start_at_rest", "candidates", "rho_start_fraction", "reach_tolerance", "reach_max_steps",
               "travel_only_from_known")


def _parse_value(raw: str, default, flag: str, name: str):
    """`raw` as the type of the field's default; bools take true/false/1/0, integer tuples
    (layer widths) comma-separated integers."""
    if isinstance(default, bool):
        if raw.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{flag} {name}: expect true or false, actually: {raw!r}")
        return raw.lower() in ("true", "1")
    if isinstance(default, (int, float, str)):
        try:
            return type(default)(raw)
        except ValueError:
            raise ValueError(f"{flag} {name}: expect {type(default).__name__}, actually: {raw!r}") from None
    if isinstance(default, tuple) and all(isinstance(v, int) for v in default):
        try:
            return tuple(int(v) for v in raw.split(","))
        except ValueError:
            raise ValueError(f"{flag} {name}: expect integers separated by commas, "
                             f"actually: {raw!r}") from None
    raise ValueError(f"{flag} {name}: a {type(default).__name__} field cannot be set from the command line")


def field_overrides(pairs: tuple[str, ...], config_cls, flag: str) -> dict:
    """FIELD=VALUE strings -> {field: value}, typed by the config class's defaults; a clear error
    names the flag and the field (with the fields there are) on any bad pair."""
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    out = {}
    for pair in pairs:
        name, sep, raw = pair.partition("=")
        if not sep or not name:
            raise ValueError(f"{flag}: expect FIELD=VALUE, actually: {pair!r}")
        if name not in fields:
            raise ValueError(f"{flag}: {config_cls.__name__} has no field {name!r}; it has {sorted(fields)}")
        f = fields[name]
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out[name] = _parse_value(raw, default, flag, name)
    return out


def configs_from_args(args: RunArgs) -> list:
    """Build and validate every seed's config before any work starts."""
    from activerl.experiment.config import make_config
    from activerl.experiment.methods import get_method
    from activerl.learners.protocol import get_learner
    from activerl.uncertainty.protocol import get_uncertainty_model

    overrides = {k: getattr(args, k) for k in TOP_LEVEL if getattr(args, k) is not None}
    agent = {k: getattr(args, k) for k in AGENT_LEVEL if getattr(args, k) is not None}
    learner_set = field_overrides(args.learner_set, get_learner(args.learner).config_cls, "--learner-set")
    model_cls = get_uncertainty_model(get_method(args.method).model).config_cls
    model_set = field_overrides(args.model_set, model_cls, "--model-set")
    return [make_config(args.task, args.method, args.learner, seed, args.protocol, agent_overrides=agent,
                        learner_overrides=learner_set, model_overrides=model_set, **overrides)
            for seed in args.seeds]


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
    from activerl.progress import progress_for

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
