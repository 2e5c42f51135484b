"""What a trajectory started at each of the roundabout's 8 ring points does (issue 47).

    python benchmarks/roundabout_ring_probe.py                       # seed 0's offline IQL policy
    python benchmarks/roundabout_ring_probe.py --seed 1 --draws 8
    python benchmarks/roundabout_ring_probe.py --random-tries 100    # and 100 random rollouts a point

The active method starts its trajectories at the ring points the offline data never visited (their
uncertainty is highest). This drives, from every ring point and `--draws` of its traffic draws
(rho-hat's rows, `RoundaboutTask.candidate_pool`), the grid's offline IQL policy (its deterministic
action, the `policy` exploration rule) and the `dataset` rule (the offline data's action at the
nearest data state), then the route expert to the west exit (can it be reached from there?) and,
with `--random-tries`, uniform random actions (how often chance reaches it), each up to the 25 s
horizon, and prints per point how each trajectory ended (steps : outcome; O off the road, C crash, T
time limit, else the exit taken) and the first action. The offline policy comes from the grid's
offline cache under `--runs-dir` (trained there first if missing, as `activerl sweep
benchmarks/grids/roundabout.toml` would).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import tyro

from activerl.collect.dataset_actions import DatasetActions
from activerl.datasets.transitions import DataSpec
from activerl.experiment.evaluation import jitted_policy
from activerl.experiment.grid import load_grid
from activerl.experiment.loop import offline_phase
from activerl.learners import get_learner
from activerl.progress import NullProgress
from activerl.tasks import get_task
from activerl.tasks.roundabout import CANDIDATE_DRAWS
from activerl.tasks.roundabout_env import RING_POINTS
from activerl.tasks.roundabout_expert import RouteExpert

POINT_NAMES = ("S", "SE", "E", "NE", "N", "NW", "W", "SW")  # ring point k at polar angle -90 + 45k, north up


@dataclasses.dataclass
class Args:
    seed: int = 0  # the grid's seed whose offline policy is probed
    draws: int = 4  # traffic draws per ring point (at most CANDIDATE_DRAWS)
    runs_dir: Path = Path("benchmarks/runs/roundabout")
    grid: Path = Path("benchmarks/grids/roundabout.toml")
    random_tries: int = 0  # also this many uniform-random rollouts per ring point (over its draws)


def outcome(steps: int, info: dict) -> str:
    end = "C" if info["crashed"] else "O" if info["off_road"] else (info["exit"] or "T")
    return f"{steps}:{end}"


def main(args: Args) -> None:
    if not 1 <= args.draws <= CANDIDATE_DRAWS:
        raise SystemExit(f"--draws must be in [1, {CANDIDATE_DRAWS}], got {args.draws}")
    cfg = next(t.config for t in load_grid(args.grid).trials
               if t.config.method == "offline" and t.config.learner == "iql" and t.config.seed == args.seed)
    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    offline = task.offline_dataset(progress=False)
    spec = DataSpec.from_transitions(offline)
    state, evaluation, _, _ = offline_phase(cfg, task, offline, spec, args.runs_dir, NullProgress())
    print(f"{cfg.task} seed {args.seed}: offline IQL score {evaluation['score_mean']:.1f}")
    policy = jitted_policy(get_learner(cfg.learner))
    data = DatasetActions(offline, spec)
    pool, env = task.candidate_pool(), task.make_env()
    rules = {"policy": lambda obs: np.asarray(policy(state, obs[None].astype(np.float32)))[0],
             "dataset": data.action}
    for rule, act in rules.items():
        print(f"\n{rule} rule: per ring point, steps : outcome of each draw, and the first action "
              f"[acceleration, steering]")
        for k in range(RING_POINTS):
            ends, first = [], None
            for d in range(args.draws):
                obs, _ = env.reset_to(pool.sim_states[k * CANDIDATE_DRAWS + d])
                steps, done = 0, False
                while not done:
                    a = act(obs)
                    first = a if first is None else first
                    obs, _, terminated, truncated, info = env.step(a)
                    steps, done = steps + 1, terminated or truncated
                ends.append(outcome(steps, info))
            print(f"  {POINT_NAMES[k]:>2}  {' '.join(ends)}  first {np.round(first, 2)}")
    expert = RouteExpert(env, "west")
    print("\nthe route expert to the west exit: per ring point, steps : outcome of each draw")
    for k in range(RING_POINTS):
        ends = []
        for d in range(args.draws):
            env.reset_to(pool.sim_states[k * CANDIDATE_DRAWS + d])
            expert.reset()
            steps, done = 0, False
            while not done:
                _, _, terminated, truncated, info = env.step(expert.act())
                steps, done = steps + 1, terminated or truncated
            ends.append(outcome(steps, info))
        print(f"  {POINT_NAMES[k]:>2}  {' '.join(ends)}")
    if args.random_tries:
        rng = np.random.default_rng(args.seed)
        print(f"\nuniform random actions, {args.random_tries} rollouts per ring point: how they ended "
              f"(count) and their mean length")
        for k in range(RING_POINTS):
            ends, lengths = {}, []
            for i in range(args.random_tries):
                env.reset_to(pool.sim_states[k * CANDIDATE_DRAWS + i % args.draws])
                steps, done = 0, False
                while not done:
                    _, _, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, 2).astype(np.float32))
                    steps, done = steps + 1, terminated or truncated
                end = outcome(steps, info).split(":")[1]
                ends[end] = ends.get(end, 0) + 1
                lengths.append(steps)
            print(f"  {POINT_NAMES[k]:>2}  {dict(sorted(ends.items()))}  mean length {np.mean(lengths):.1f}")


if __name__ == "__main__":
    main(tyro.cli(Args))
