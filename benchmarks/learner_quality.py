"""Normalised scores of TD3+BC, IQL, CQL and BC on the full (unpruned) maze2d datasets.

    PYTHONPATH=. python benchmarks/learner_quality.py --algos td3bc iql cql bc \
        --tasks maze2d-medium maze2d-large --seeds 0 1 2 --steps 200000

Each (algo, task, seed) is its own resumable run under `--out` (default
`runs/learner_quality/<task>/<algo>/seed<k>/`): a checkpoint after every `--chunk` updates
(learner state + progress; resuming continues with the same keys, so a resumed run equals an
uninterrupted one), each chunk's mean training metrics in `chunks.json` (TD3+BC's `critic/q`: the
mean Q on its batches), and `result-<steps>.json` once `--steps` updates are done; finished runs are
skipped, and a later call with a larger `--steps` continues the same run (keep `--chunk`). Evaluation: the
deterministic policy, `--episodes` episodes from rho (`activerl.experiment.evaluation.evaluate`,
D4RL's protocol), scored on both our reference returns and D4RL's. The table printed at the
end sits next to CORL's published D4RL figures (last checkpoint) from shared/notes/anchors.md;
note those come from D4RL's own environment and 1M updates.

`--data-from RUN_DIR` trains instead on the data a run ended with (the replay buffer of its last
checkpoint: the pruned offline data plus everything it collected), from scratch, on the run's
task; results go under `--out/<task>/<run>/<algo>/seed<k>/`. This separates "the collected
data cannot teach the task" from "fine-tuning did not learn what the data could teach":

    PYTHONPATH=. python benchmarks/learner_quality.py --algos td3bc iql --seeds 0 --steps 100000 \
        --data-from benchmarks/runs/maze2d/maze2d-large-hard/td3bc-active+y25k-online0.5/seed0 \
        --out benchmarks/runs/retrain
Hyper-parameters: each learner's paper defaults (IQL: its locomotion settings, as CORL's maze2d
configs; BC: d3rlpy's, as the paper). Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec
from activerl.experiment.evaluation import evaluate
from activerl.experiment.run_dir import RunDir
from activerl.files import atomic_write_json, read_json
from activerl.learners import get_learner
from activerl.learners.training import mean_metrics
from activerl.tasks import get_task

# CORL, D4RL v1 normalised score, last checkpoint (shared/notes/anchors.md).
PUBLISHED = {
    ("maze2d-medium", "bc"): 0.8, ("maze2d-medium", "td3bc"): 59.5, ("maze2d-medium", "iql"): 34.9,
    ("maze2d-medium", "cql"): 86.1, ("maze2d-large", "bc"): 2.3, ("maze2d-large", "td3bc"): 97.1,
    ("maze2d-large", "iql"): 61.7, ("maze2d-large", "cql"): 23.8,
}


def run_data(data_from: Path) -> tuple[str, Path]:
    """The task of a run directory and the path of its final replay buffer (last checkpoint)."""
    run = RunDir(data_from)
    checkpoint = run.latest_checkpoint()
    if checkpoint is None:
        raise SystemExit(f"{data_from}: no checkpoint/ whose buffer to train on")
    return read_json(run.root / "config.json")["task"], checkpoint / "buffer.npz"


def run_one(algo: str, task_name: str, seed: int, args: argparse.Namespace) -> dict:
    steps, chunk, episodes = args.steps, args.chunk, args.episodes
    if args.data_from is None:
        run_dir = args.out / task_name / algo / f"seed{seed}"
    else:
        run_dir = (args.out / task_name / args.data_from.parent.name / args.data_from.name
                   / algo / f"seed{seed}")
    result_path = run_dir / f"result-{steps}.json"
    if result_path.is_file():
        return read_json(result_path)
    task = get_task(task_name, num_samples=args.num_samples)
    # Standardisation comes from the training data itself, as for any offline learner.
    data = (task.offline_dataset() if args.data_from is None
            else ReplayBuffer.load(run_data(args.data_from)[1]).transitions())
    spec = DataSpec.from_transitions(data)
    buffer = ReplayBuffer.from_transitions(data).arrays()
    defn = get_learner(algo)
    keys = jax.random.split(jax.random.PRNGKey(seed), 2)
    progress_path, ckpt = run_dir / "progress.json", run_dir / "learner.ckpt"
    # every chunk's mean training metrics (e.g. TD3+BC's critic/q), kept beside the checkpoint
    chunks_path = run_dir / "chunks.json"
    if progress_path.is_file():
        progress = read_json(progress_path)
        done, seconds = progress["steps"], progress["train_seconds"]
        if done > steps:
            raise SystemExit(f"{progress_path} is at {done} updates, past --steps {steps}")
        state = defn.load(ckpt)
        # a chunk recorded past the last checkpoint is trained (and recorded) again
        chunks = [c for c in (read_json(chunks_path) if chunks_path.is_file() else []) if c["steps"] <= done]
    else:
        done, seconds, state = 0, 0.0, defn.init(keys[0], spec, defn.config_cls())
        chunks = []
    while done < steps:
        n = min(chunk, steps - done)
        start = time.perf_counter()
        # Chunk k's key depends only on (seed, k): resuming, even with a larger --steps, is exact.
        state, metrics = defn.train(state, buffer, n, jax.random.fold_in(keys[1], done // chunk))
        jax.block_until_ready(state)
        seconds += time.perf_counter() - start
        done += n
        summary = mean_metrics(metrics)
        chunks.append({"steps": done, "train_seconds": seconds, **summary})
        defn.save(state, ckpt)
        atomic_write_json(chunks_path, chunks)
        atomic_write_json(progress_path, {"steps": done, "train_seconds": seconds})
        print(f"{task_name} {algo} seed{seed}: {done}/{steps} updates, {seconds:.0f}s, "
              + ", ".join(f"{k} {v:.3g}" for k, v in sorted(summary.items())), flush=True)
    returns = evaluate(task, defn, state, episodes, seed=1000 + seed)
    result = {
        "algo": algo, "task": task_name, "seed": seed, "steps": steps, "episodes": episodes,
        "data": "offline dataset" if args.data_from is None else str(args.data_from),
        "transitions": len(data), "rewarding_transitions": int((data.rewards > 0).sum()),
        "train_seconds": seconds, "return_mean": float(returns.mean()),
        "score": float(task.normalized_score(returns).mean()),
        "score_d4rl_ref": float(task.normalized_score(returns, reference="d4rl").mean()),
    }
    atomic_write_json(result_path, result)
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["td3bc", "iql", "cql", "bc"])
    p.add_argument("--tasks", nargs="+", default=["maze2d-medium", "maze2d-large"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=200_000, help="gradient updates per run")
    p.add_argument("--chunk", type=int, default=25_000, help="updates between checkpoints")
    p.add_argument("--episodes", type=int, default=50, help="evaluation episodes per run")
    p.add_argument("--num-samples", type=int, default=None,
                   help="size of the generated dataset (default D4RL's: 2M medium, 4M large)")
    p.add_argument("--out", type=Path, default=Path("runs/learner_quality"))
    p.add_argument("--data-from", type=Path, default=None, metavar="RUN_DIR",
                   help="train on this run's final replay buffer instead (its task; --tasks ignored)")
    args = p.parse_args()
    if args.data_from is not None:
        args.tasks = [run_data(args.data_from)[0]]
    for name, value in (("steps", args.steps), ("chunk", args.chunk), ("episodes", args.episodes)):
        if value <= 0:
            raise SystemExit(f"Expect `--{name}` to be positive, actually: {value}")
    results = [run_one(a, t, s, args)
               for t in args.tasks for a in args.algos for s in args.seeds]
    print("\n| task | algo | score (ours ref) | score (D4RL ref) | CORL published | seeds | steps |")
    print("|---|---|---|---|---|---|---|")
    for t in args.tasks:
        for a in args.algos:
            rs = [r for r in results if r["task"] == t and r["algo"] == a]
            ours = np.array([r["score"] for r in rs])
            d4rl = np.array([r["score_d4rl_ref"] for r in rs])
            print(f"| {t} | {a} | {ours.mean():.1f} +- {ours.std():.1f} "
                  f"| {d4rl.mean():.1f} +- {d4rl.std():.1f} "
                  f"| {PUBLISHED.get((t, a), float('nan'))} | {len(rs)} | {args.steps} |")


if __name__ == "__main__":
    main()
