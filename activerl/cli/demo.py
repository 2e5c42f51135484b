"""`activerl demo`: finetune vs active on maze2d-medium-easy, small enough for 2 CPU cores.

It generates the dataset if missing, runs the shared offline phase once, then both methods with
the paper's interaction budget (8 epochs of 5000 steps) and reduced compute, prints a table and
writes the uncertainty map and the collected-trajectories figure. Rerunning resumes.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import tyro


@dataclasses.dataclass
class DemoArgs:
    """A small finetune-vs-active comparison on maze2d-medium-easy."""

    out: str = "demo-output"  # where runs and figures go
    seed: int = 0  # experiment seed
    task: str = "maze2d-medium-easy"  # a pruned maze task
    num_samples: int | None = 500_000  # generated full-dataset size (D4RL's is 2M; smaller is faster)
    epochs: int = 8  # the paper's count for the medium maze
    offline_steps: int = 20_000  # TD3+BC steps in the offline phase
    learner_steps_per_epoch: int = 2500  # Y
    model_fit_steps: int = 4000  # representation-ensemble steps offline
    model_refit_steps: int = 1000  # and after each epoch
    eval_episodes: int = 10  # evaluation episodes per epoch
    # Share of each learner batch drawn from the collected data, for both methods: with this
    # little fine-tuning compute, uniform sampling (the paper's, 0.0) barely sees the new data.
    learner_online_fraction: float = 0.5
    progress: bool = True  # show progress bars


def main(argv: list[str]) -> int:
    args = tyro.cli(DemoArgs, args=argv, prog="activerl demo")
    from rich.console import Console

    from activerl.cli.run import score_scale_name, summary_table
    from activerl.experiment.config import make_config
    from activerl.experiment.loop import run_experiment
    from activerl.experiment.run_dir import RunDir, run_path_for
    from activerl.progress import progress_for
    from activerl.report.trajectories import collected_trajectories_figure
    from activerl.tasks import get_task

    console = Console()
    out = Path(args.out)
    runs_root = out / "runs"
    t0 = time.time()
    overrides = dict(epochs=args.epochs, offline_steps=args.offline_steps,
                     learner_steps_per_epoch=args.learner_steps_per_epoch,
                     model_fit_steps=args.model_fit_steps, model_refit_steps=args.model_refit_steps,
                     eval_episodes=args.eval_episodes, num_samples=args.num_samples,
                     learner_online_fraction=args.learner_online_fraction)
    configs = [make_config(args.task, method, "td3bc", args.seed, "cpu", **overrides)
               for method in ("finetune", "active")]
    task = get_task(args.task, num_samples=args.num_samples)
    console.print(f"[bold]activerl demo[/]: {task.describe()}")
    offline = task.offline_dataset(progress=args.progress)

    rows, panels = [], []
    for cfg in configs:
        with progress_for(f"{cfg.method}", args.progress) as progress:
            metrics = run_experiment(cfg, runs_root, resume=True, progress=progress)
        rows.append((cfg.method, metrics))
        run = RunDir(run_path_for(runs_root, cfg))
        panels.append((cfg.method, [run.load_positions(e) for e in range(1, cfg.epochs + 1)]))

    scale = score_scale_name(task)
    title = f"{args.task}: normalised score ({scale} reference returns), seed {args.seed}"
    console.print(summary_table(title, rows))
    figures = out / "figures"
    collected_trajectories_figure(task, task.trajectory_positions(offline), panels,
                                  figures / "collected-trajectories.png")
    written = [figures / "collected-trajectories.png"]
    written += _uncertainty_maps(task, configs[1], runs_root, figures)
    console.print("figures: " + ", ".join(str(p) for p in written))
    console.print(f"done in {time.time() - t0:.0f} s")
    return 0


def _uncertainty_maps(task, cfg, runs_root: Path, figures: Path) -> list[Path]:
    """The offline model's map and the active run's final one."""
    from activerl.experiment.run_dir import RunDir, offline_path, run_path_for
    from activerl.report.uncertainty_map import uncertainty_map
    from activerl.uncertainty.protocol import get_uncertainty_model

    model = get_uncertainty_model(cfg.model)
    offline_state = model.load(offline_path(runs_root, cfg.task, "model", cfg.model, cfg.offline_key("model"))
                               / "model.msgpack")
    from activerl.datasets.replay_buffer import ReplayBuffer

    run = RunDir(run_path_for(runs_root, cfg))
    final_state = model.load(run.latest_checkpoint() / "model.msgpack")
    grown = ReplayBuffer.load(run.latest_checkpoint() / "buffer.npz").transitions()
    paths = [figures / "uncertainty-offline.png", figures / "uncertainty-after-active.png"]
    uncertainty_map(task, model, offline_state, paths[0], title=f"{task.name}: before (offline data)")
    uncertainty_map(task, model, final_state, paths[1], dataset=grown,
                    title=f"{task.name}: after {cfg.epochs} active epochs (offline + collected data)")
    return paths
