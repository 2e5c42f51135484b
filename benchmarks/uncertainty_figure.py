"""The README's uncertainty map: the paper's representation ensemble trained on the pruned
maze2d-large-hard dataset, its state uncertainty drawn over the maze.

    .venv/bin/python benchmarks/uncertainty_figure.py
    # -> docs/figures/uncertainty-maze2d-large-hard.png
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np
import tyro

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec
from activerl.report.uncertainty_map import uncertainty_map
from activerl.tasks.registry import get_task
from activerl.uncertainty import get_uncertainty_model


@dataclasses.dataclass(frozen=True)
class Args:
    task: str = "maze2d-large-hard"  # a maze2d task with a pruned region
    # size of the generated full stream before pruning (D4RL's is 4M; about 5% survives pruning)
    num_samples: int = 800_000
    model: str = "representation"  # registry name of the uncertainty model
    steps: int = 5000  # gradient steps per member (batch 256, paper's network sizes)
    seed: int = 0
    resolution: int = 16  # pixels per maze cell
    out: str = "docs/figures/uncertainty-maze2d-large-hard.png"


def main(args: Args) -> None:
    task = get_task(args.task, num_samples=args.num_samples, seed=args.seed)
    data = task.offline_dataset()
    model = get_uncertainty_model(args.model)
    state = model.init(jax.random.PRNGKey(args.seed), DataSpec.from_transitions(data), model.config_cls())
    t0 = time.perf_counter()
    state, metrics = model.fit(state, ReplayBuffer.from_transitions(data).arrays(), args.steps,
                               jax.random.PRNGKey(args.seed + 1))
    jax.block_until_ready(state.params)
    loss = np.asarray(metrics["loss"])
    print(f"{args.task}: {len(data)} offline transitions; {args.model} fit {args.steps} steps in "
          f"{time.perf_counter() - t0:.1f} s (compile included), loss {loss[:100].mean():.3f} -> "
          f"{loss[-100:].mean():.3f}")
    path = uncertainty_map(task, model, state, args.out, dataset=data, resolution=args.resolution)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(tyro.cli(Args))
