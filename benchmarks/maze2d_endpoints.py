"""Where a maze2d policy's evaluation episodes end: the check behind the score swings.

Replays the evaluation of a run's last checkpoint (the same resets as the epoch's recorded
evaluation, so the returns match its `metrics.jsonl` line) and prints, per episode, where it
ends, how close it came to the goal, and the share of its steps inside the reward radius.

    python benchmarks/maze2d_endpoints.py benchmarks/runs/maze2d/maze2d-medium-easy/td3bc-finetune+y25k/seed0
    python benchmarks/maze2d_endpoints.py RUN_DIR --json out.json

A policy that "collapses" from ~90 to ~0 between two epochs can still drive to the goal: it
may park just outside the 0.5 reward radius (in a corner of the goal cell), which the score,
nearly binary in where the policy comes to rest, cannot tell from never arriving.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import numpy as np  # noqa: E402

from activerl.experiment.evaluation import jitted_policy, reset_seed  # noqa: E402
from activerl.experiment.loop import eval_seed  # noqa: E402
from activerl.experiment.run_dir import RunDir  # noqa: E402
from activerl.files import atomic_write_json, read_json  # noqa: E402
from activerl.learners.protocol import get_learner  # noqa: E402
from activerl.tasks.maze2d import GOAL_RADIUS  # noqa: E402
from activerl.tasks.registry import get_task  # noqa: E402


def endpoints(task, learner, state, n_episodes: int, seed: int) -> list[dict]:
    """Roll out the deterministic policy like `activerl.experiment.evaluation.evaluate`,
    keeping the positions."""
    policy = jitted_policy(learner)
    rows = []
    for i in range(n_episodes):
        env = task.make_env()
        obs, _ = env.reset(seed=reset_seed(seed, i))
        xy, inside, ret = [obs[:2].copy()], [False], 0.0
        for _ in range(task.horizon):
            action = np.asarray(policy(state, obs[None].astype(np.float32)))[0]
            obs, r, terminated, truncated, info = env.step(action)
            xy.append(obs[:2].copy())
            inside.append(bool(info["success"]))  # the env's own test of the reward radius
            ret += r
            if terminated or truncated:
                break
        env.close()
        xy, inside = np.array(xy), np.array(inside)
        dist = np.hypot(*(xy - np.asarray(task.goal_xy)).T)
        rows.append({"episode": i, "start": [round(float(v), 2) for v in xy[0]],
                     "end": [round(float(v), 2) for v in xy[-1]],
                     "return": ret, "min_goal_distance": float(dist.min()),
                     "end_goal_distance": float(dist[-1]),
                     "first_step_in_radius": int(np.argmax(inside)) if inside.any() else None,
                     "ended_in_radius": bool(inside[-1]), "share_in_radius": float(inside[1:].mean())})
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path, help="a maze2d run directory with a checkpoint/")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args()
    run = RunDir(args.run_dir)
    checkpoint = run.latest_checkpoint()
    if checkpoint is None:
        sys.exit(f"{args.run_dir}: no checkpoint/ to replay")
    cfg = read_json(run.root / "config.json")
    if not cfg["task"].startswith("maze2d"):
        sys.exit(f"{run.root / 'config.json'}: task {cfg['task']!r} is not a maze2d task")
    epoch = int(read_json(checkpoint / "state.json")["epoch"])
    task, learner = get_task(cfg["task"]), get_learner(cfg["learner"])
    state = learner.load(checkpoint / "learner.msgpack")
    rows = endpoints(task, learner, state, int(cfg["eval_episodes"]), eval_seed(int(cfg["seed"]), epoch))
    recorded = next(m for m in run.read_metrics() if m["epoch"] == epoch)
    goal = [round(float(v), 2) for v in task.goal_xy]
    print(f"{run.root} epoch {epoch}: goal {goal}, radius {GOAL_RADIUS}")
    print("| episode | start | end | return | closest to goal | end distance | share of steps in radius |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['episode']} | {r['start']} | {r['end']} | {r['return']:.0f} "
              f"| {r['min_goal_distance']:.2f} | {r['end_goal_distance']:.2f} | {r['share_in_radius']:.2f} |")
    returns = np.array([r["return"] for r in rows])
    score = float(np.mean(task.normalized_score(returns)))
    came = sum(r["first_step_in_radius"] is not None for r in rows)
    ended = sum(r["ended_in_radius"] for r in rows)
    print(f"replayed mean score {score:.1f}, recorded {recorded['score_mean']:.1f}; episodes that came "
          f"within the radius: {came}/{len(rows)}, ended in it: {ended}/{len(rows)}")
    if args.json:
        atomic_write_json(args.json, {"run": str(run.root), "epoch": epoch, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
