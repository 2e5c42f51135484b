"""Does the `online` protocol's stand-in change TD3's outcome from scratch? (issue 50)

    python benchmarks/online_update_interleave.py --steps 30000 --seeds 0       # maze2d-umaze
    python benchmarks/online_update_interleave.py --task maze2d-medium --steps 50000 --seeds 0 1

The paper's online runs update after every transition (TD3 once per step). A `lax.scan` of many
updates costs less than a Python round trip per update, so our loop trains in blocks: first Y = 1
update per collected step after each X = 1,000 (the `online` protocol's first stand-in), now every
50 steps while collecting (`ExperimentConfig.update_every`, the protocol's since this check: `--ways
blocks --block 50`). Both ways run here on the same task, seed and budget, one after the other: the
same `online-td3` learner config (TD3+BC with bc_weight 0, no observation standardisation, its
Gaussian exploration noise), no warm-up, a buffer that starts empty, `--steps` environment steps and
as many updates (none until the buffer holds a batch). "paper" updates after each step; "blocks"
collects `--block` steps, then runs that many updates. Every `--eval-every` steps each is scored on
`--eval-episodes` episodes from rho (our scale). Printed: one line per evaluation, and the mean of
each way's last evaluations.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from activerl.datasets.replay_buffer import BufferArrays
from activerl.experiment.config import make_config
from activerl.experiment.evaluation import evaluate
from activerl.experiment.loop import _spec_for, no_offline_data
from activerl.learners import get_learner
from activerl.tasks import get_task


@dataclasses.dataclass
class Args:
    task: str = "maze2d-umaze"
    steps: int = 30_000  # environment steps (= updates) per way and seed
    block: int = 1000  # the `online` protocol's X
    eval_every: int = 5000
    eval_episodes: int = 10
    seeds: tuple[int, ...] = (0,)
    ways: tuple[str, ...] = ("paper", "blocks")  # "paper": update after each step; "blocks": every --block


def empty_buffer(capacity: int, obs_dim: int, act_dim: int) -> BufferArrays:
    z = jnp.zeros
    return BufferArrays(z((capacity, obs_dim)), z((capacity, act_dim)), z(capacity),
                        z((capacity, obs_dim)), z(capacity), jnp.int32(0), jnp.int32(0), jnp.float32(0.0))


@jax.jit
def append(buf: BufferArrays, obs, action, reward, next_obs, terminal) -> BufferArrays:
    """One transition at row `size`, on the device (no copy of the buffer from the host)."""
    i = buf.size
    return buf.replace(observations=buf.observations.at[i].set(obs),
                       actions=buf.actions.at[i].set(action), rewards=buf.rewards.at[i].set(reward),
                       next_observations=buf.next_observations.at[i].set(next_obs),
                       terminals=buf.terminals.at[i].set(terminal), size=i + 1)


def run(way: str, args: Args, seed: int) -> list[tuple[int, float]]:
    cfg = make_config(args.task, "online-td3", "td3bc", seed=seed, protocol="online")
    task = get_task(args.task)
    spec = _spec_for(task, no_offline_data(task))
    learner = get_learner("td3bc")
    state = learner.init(jax.random.PRNGKey(seed), spec, cfg.learner_config)
    batch = cfg.learner_config.batch_size
    buf = empty_buffer(args.steps, spec.obs_dim, spec.act_dim)
    env = task.make_env()
    obs, _ = env.reset(seed=seed)
    key = jax.random.PRNGKey(1_000 + seed)
    pending, scores = 0, []
    for step in range(1, args.steps + 1):
        key, k_act, k_train = jax.random.split(key, 3)
        action = np.asarray(learner.exploration_action(state, jnp.asarray(obs[None], jnp.float32), k_act))[0]
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buf = append(buf, obs, action, reward, next_obs, float(terminated))
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()
        pending += 1
        if way == "paper" and step >= batch:
            state, _ = learner.train(state, buf, 1, k_train)
            pending = 0
        elif way == "blocks" and step % args.block == 0 and step >= batch:
            state, _ = learner.train(state, buf, pending, k_train)
            pending = 0
        if step % args.eval_every == 0:
            returns = evaluate(task, learner, state, args.eval_episodes, seed=10_000 + step)
            scores.append((step, float(task.normalized_score(returns).mean())))
    return scores


def main(args: Args) -> None:
    print(f"{args.task}: TD3 from scratch, {args.steps:,} steps = updates, blocks of {args.block}, "
          f"{args.eval_episodes} evaluation episodes every {args.eval_every:,} steps")
    unknown = set(args.ways) - {"paper", "blocks"}
    if unknown:
        raise SystemExit(f"--ways: unknown {sorted(unknown)}; known: paper, blocks")
    finals: dict[str, list[float]] = {way: [] for way in args.ways}
    for seed in args.seeds:
        for way in args.ways:
            t0 = time.time()
            scores = run(way, args, seed)
            print(f"seed {seed} {way:>6}: " + ", ".join(f"{s // 1000}k {v:.1f}" for s, v in scores)
                  + f"  ({time.time() - t0:.0f} s)", flush=True)
            finals[way].append(np.mean([v for _, v in scores[-2:]]))
    for way, v in finals.items():
        print(f"{way:>6}: mean of the last two evaluations over seeds {np.mean(v):.1f} ± {np.std(v):.1f} "
              f"({', '.join(f'{x:.1f}' for x in v)})")


if __name__ == "__main__":
    main(tyro.cli(Args))
