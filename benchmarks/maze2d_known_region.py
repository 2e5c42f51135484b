"""How fast an active maze2d run's uncertainty model comes to call the pruned region known.

Two readings:

- from the committed `summary.npz` alone (works on a clean clone): per epoch, the
  median over trajectories of (candidates' median uncertainty / threshold) and of (candidates'
  max / threshold). A ratio near 1 means the N candidates drawn from rho-hat are no more
  uncertain than the agent's own data, so the active start has nothing left to choose between;
- with `--model` (a model checkpoint, e.g. the offline cache or `checkpoint/epoch_016/model.msgpack`)
  and optionally `--buffer` (that checkpoint's replay buffer, for the threshold): the share of
  rho-hat's states in the pruned and in the known region whose uncertainty is below the
  threshold (60th percentile of the agent's own data, as `ActiveAgent.fit_threshold`), and an
  uncertainty map (`--figure`).

    python benchmarks/maze2d_known_region.py benchmarks/runs/maze2d/maze2d-large-hard/td3bc-active+y25k/seed0
    C=benchmarks/runs/maze2d/maze2d-large-hard/td3bc-active+y25k-noterm/seed2/checkpoint/epoch_016
    python benchmarks/maze2d_known_region.py maze2d-large-hard --model $C/model.msgpack --buffer $C/buffer.npz
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import numpy as np  # noqa: E402

from activerl.experiment.run_dir import RunDir  # noqa: E402

THRESHOLD_PERCENTILE = 60.0  # AgentConfig.threshold_percentile's default
SAMPLE = 20_000  # states scored per set (AgentConfig.threshold_sample_size)


def candidate_ratios(run_root: Path) -> list[tuple[int, float, float, int]]:
    """Per epoch: (epoch, median candidates-median / threshold, median candidates-max / threshold,
    trajectories), over the trajectories that drew candidates (epochs without one are left out).
    Reads the trajectory columns of the run's summary.npz only."""
    run = RunDir(run_root)
    run = RunDir(run.same_as() or run.root)  # an alias reads the run it names, as the report does
    t = run.load_trajectories()
    rows = []
    for epoch in np.unique(t["epoch"]):
        # NaN: the start came from rho (every start of a restricted epoch with travel_only_from_known)
        drew = (t["epoch"] == epoch) & ~np.isnan(t["candidates_median_uncertainty"])
        if not drew.any():
            continue
        threshold = t["threshold"][drew].astype(np.float64)
        med = np.median(t["candidates_median_uncertainty"][drew].astype(np.float64) / threshold)
        top = np.median(t["candidates_max_uncertainty"][drew].astype(np.float64) / threshold)
        rows.append((int(epoch), float(med), float(top), int(drew.sum())))
    if not rows:
        raise ValueError(f"{run.summary_path}: no trajectory has `candidates_median_uncertainty` "
                         "(a run from rho?)")
    return rows


def known_shares(task_name: str, model_path: Path, buffer_path: Path | None, figure: Path | None,
                 seed: int = 0) -> dict:
    """Threshold and the share of rho-hat's states below it, in and out of the pruned region."""
    # imported here: the collected-only reading needs no JAX
    from activerl.datasets.replay_buffer import ReplayBuffer  # noqa: PLC0415
    from activerl.tasks.registry import get_task  # noqa: PLC0415
    from activerl.uncertainty import get_uncertainty_model  # noqa: PLC0415
    from activerl.uncertainty.grid import score_states  # noqa: PLC0415

    task = get_task(task_name)
    if getattr(task, "region", None) is None:
        raise ValueError(f"task {task_name!r} has no pruned region to test")
    model = get_uncertainty_model("representation")
    state = model.load(model_path)
    rng = np.random.default_rng(seed)

    def sample(obs: np.ndarray) -> np.ndarray:
        return obs[rng.choice(len(obs), size=min(SAMPLE, len(obs)), replace=False)]

    own = ReplayBuffer.load(buffer_path).observations if buffer_path else task.offline_dataset().observations
    threshold = float(np.percentile(score_states(model, state, sample(own)), THRESHOLD_PERCENTILE))
    pool = task.candidate_pool().observations
    inside = np.asarray(task.inside_region(pool), bool)
    shares = {}
    for name, obs in (("known region", pool[~inside]), ("pruned region", pool[inside])):
        u = score_states(model, state, sample(obs))
        shares[name] = {"below_threshold": float((u < threshold).mean()), "median_over_threshold":
                        float(np.median(u) / threshold)}
    if figure is not None:
        from activerl.report.uncertainty_map import uncertainty_map  # noqa: PLC0415
        uncertainty_map(task, model, state, figure, title=f"{task_name}: {model_path.parent.name} model "
                        f"(threshold {threshold:.1f}), state uncertainty at zero velocity")
    return {"threshold": threshold, "shares": shares}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", help="a run directory (reads its summary.npz) or, with --model, a maze2d task")
    p.add_argument("--model", type=Path, help="a representation-model checkpoint (model.msgpack)")
    p.add_argument("--buffer", type=Path, help="the replay buffer whose states set the threshold "
                   "(default: the task's offline data)")
    p.add_argument("--figure", type=Path, help="also draw the model's uncertainty map here (PNG)")
    args = p.parse_args()
    try:
        if args.model is None:
            print("| epoch | trajectories | candidates' median / threshold | candidates' max / threshold |")
            print("|---|---|---|---|")
            for epoch, med, top, n in candidate_ratios(Path(args.target)):
                print(f"| {epoch} | {n} | {med:.2f} | {top:.2f} |")
            return 0
        r = known_shares(args.target, args.model, args.buffer, args.figure)
    except (FileNotFoundError, ValueError, KeyError) as e:
        sys.exit(str(e))
    print(f"threshold {r['threshold']:.2f} ({THRESHOLD_PERCENTILE:.0f}th percentile of "
          f"{'the buffer' if args.buffer else 'the offline data'})")
    for name, s in r["shares"].items():
        print(f"  rho-hat states in the {name}: {100 * s['below_threshold']:.1f}% below the threshold, "
              f"median uncertainty {s['median_over_threshold']:.2f} x threshold")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
