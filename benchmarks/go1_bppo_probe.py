"""Does BPPO's improvement undo the cloned gait on the flat data alone? (issue 48)

    python benchmarks/go1_bppo_probe.py                                  # 5,000 PPO steps, offline data
    python benchmarks/go1_bppo_probe.py --set k_steps=1000000000         # pi_old never renewed
    python benchmarks/go1_bppo_probe.py --set k_steps=1000 restart_decay=true   # several overrides: one --set
    python benchmarks/go1_bppo_probe.py --at 0 500 2000 --episodes 10

In the Go1 grid's active phase BPPO's fine-tuned policy rose once and then fell in every episode,
with and without the collected data's novelty (finetune, rnd). This starts from the grid's offline
BC policy (its `_offline/` cache, seed `--seed`; trained first if missing, as `activerl sweep
benchmarks/grids/go1.toml` would), runs BPPO's policy improvement on the flat-ground data only (no
collection, so the data cannot be the cause), with the learner settings the grid's run has and
`--set` overrides (BPPOConfig fields), and evaluates the policy after each of `--at` PPO steps on
`go1-hard` (the table's score) and on `go1-easy` (the data's own terrain): score, fall share and
metres walked. It prints one line per evaluation and the PPO metrics of the last chunk.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import numpy as np
import tyro

from activerl.collect.refit import train_in_chunks
from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.experiment.evaluation import evaluate_episodes
from activerl.experiment.grid import load_grid
from activerl.experiment.loop import _scores, _spec_for, eval_seed, offline_phase
from activerl.learners import get_learner
from activerl.progress import NullProgress
from activerl.tasks import get_task


@dataclasses.dataclass
class Args:
    seed: int = 0  # the grid's seed whose offline policy is improved
    at: tuple[int, ...] = (0, 200, 1000, 2000, 5000)  # PPO steps after which to evaluate
    episodes: int = 20  # evaluation episodes per terrain (the grid's 20 seeded spawns)
    terrains: tuple[str, ...] = ("go1-hard", "go1-easy")
    set: tuple[str, ...] = ()  # BPPOConfig overrides, FIELD=VALUE
    runs_dir: Path = Path("benchmarks/runs/go1")
    grid: Path = Path("benchmarks/grids/go1.toml")


def overridden(config, pairs: tuple[str, ...]):
    """`config` with FIELD=VALUE overrides, each parsed as the field's current type."""
    changes = {}
    for pair in pairs:
        field, sep, value = pair.partition("=")
        if not sep or not hasattr(config, field):
            raise SystemExit(f"--set {pair!r}: expected FIELD=VALUE with a {type(config).__name__} field")
        current = getattr(config, field)
        is_bool = isinstance(current, bool)
        changes[field] = value.lower() in ("1", "true", "yes") if is_bool else type(current)(value)
    return dataclasses.replace(config, **changes)


def main(args: Args) -> None:
    if list(args.at) != sorted(set(args.at)) or args.at[0] < 0:
        raise SystemExit(f"--at must be increasing non-negative step counts, got {args.at}")
    cfg = next(t.config for t in load_grid(args.grid).trials
               if t.config.method == "offline" and t.config.seed == args.seed)
    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    offline = task.offline_dataset(progress=False)
    spec = _spec_for(task, offline)
    learner = get_learner(cfg.learner)
    state, evaluation, _, _ = offline_phase(cfg, task, offline, spec, args.runs_dir, NullProgress())
    state = state.replace(config=overridden(state.config, args.set))
    print(f"{cfg.task} seed {args.seed}: offline {cfg.learner} score {evaluation['score_mean']:.1f}; "
          f"improving on the {len(offline):,} flat-ground rows, overrides {list(args.set) or 'none'}")
    state = learner.begin_finetune(state, max(args.at[-1], 1))
    arrays = ReplayBuffer.from_transitions(offline).arrays()
    tasks = {name: get_task(name, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
             for name in args.terrains}
    done, key, metrics = 0, jax.random.PRNGKey(10_000 + args.seed), {}
    for i, target in enumerate(args.at):
        t0 = time.time()
        state, metrics = train_in_chunks(learner.train, state, arrays, target - done,
                                         jax.random.fold_in(key, i), 1000)
        train_s, done = time.time() - t0, target
        cells = []
        for name, t in tasks.items():
            scores = _scores(t, evaluate_episodes(t, learner, state, args.episodes, eval_seed(args.seed, 0)))
            cells.append(f"{name} {scores['score_mean']:5.1f} (fell {scores.get('eval_fell', np.nan):.2f}, "
                         f"{scores.get('eval_distance', np.nan):.2f} m)")
        print(f"PPO steps {target:6d} ({train_s:5.0f} s): " + "; ".join(cells), flush=True)
    shown = {k: round(float(v), 5) for k, v in metrics.items() if k.startswith(("ppo/", "critic/", "value/"))}
    print(f"last chunk's metrics: {shown}")


if __name__ == "__main__":
    main(tyro.cli(Args))
