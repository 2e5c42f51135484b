"""Throughput of the uncertainty models: states scored per second (start selection over many
candidates), pairs scored per second (20 states x 256 actions; 1 state x 256 actions, the
per-step exploration case) and ensemble training steps per second (batch 256 per member), for
each registered model at its default (paper / reference) sizes on maze2d-shaped data.

    .venv/bin/python benchmarks/uncertainty_scoring.py            # full run (run it alone)
    .venv/bin/python benchmarks/uncertainty_scoring.py --repeats 3 --train-steps 50   # smoke
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.uncertainty import get_uncertainty_model


@dataclasses.dataclass(frozen=True)
class Args:
    models: tuple[str, ...] = ("representation", "dynamics", "rnd")  # registry names
    obs_dim: int = 4  # maze2d: [x, y, vx, vy]
    act_dim: int = 2
    num_states: int = 4096  # states per state-scoring call
    num_actions: int = 256  # M actions per state in pair scoring
    repeats: int = 50  # timed calls per measurement (after one warm-up call)
    train_steps: int = 1000  # steps per timed `fit` call (compiled once before)
    buffer_size: int = 100_000  # rows in the synthetic buffer


def timed(fn, repeats: int) -> float:
    """Seconds per call, after one warm-up (compile) call."""
    jax.block_until_ready(fn())
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / repeats


def synthetic(args: Args) -> Transitions:
    rng = np.random.default_rng(0)
    n = args.buffer_size
    obs = rng.normal(size=(n, args.obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, (n, args.act_dim)).astype(np.float32)
    return Transitions(obs, act, np.zeros(n, np.float32), obs + 0.01, np.zeros(n, bool),
                       np.zeros(n, bool), np.zeros(n, np.int64))


def main(args: Args) -> None:
    data = synthetic(args)
    spec = DataSpec.from_transitions(data)
    buffer = ReplayBuffer.from_transitions(data).arrays()
    key = jax.random.PRNGKey(1)
    rng = np.random.default_rng(1)
    states = jnp.asarray(rng.normal(size=(args.num_states, args.obs_dim)), jnp.float32)
    pair_obs = {b: jnp.asarray(rng.normal(size=(b, args.obs_dim)), jnp.float32) for b in (20, 1)}
    pair_act = {b: jnp.asarray(rng.uniform(-1, 1, (b, args.num_actions, args.act_dim)), jnp.float32)
                for b in (20, 1)}
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}; obs {args.obs_dim}, act {args.act_dim}")
    print(f"{'model':<15} {'states/s':>12} {'pairs/s (20x' + str(args.num_actions) + ')':>20} "
          f"{'pairs/s (1x' + str(args.num_actions) + ')':>19} {'1-state call ms':>16} {'train steps/s':>14}")
    for name in args.models:
        model = get_uncertainty_model(name)
        state = model.init(jax.random.PRNGKey(0), spec, model.config_cls())
        t_fit = timed(lambda s=state, m=model: m.fit(s, buffer, args.train_steps, key)[0].step,
                      max(1, args.repeats // 25))
        t_states = timed(lambda s=state, m=model: m.state_uncertainty(s, states), args.repeats)
        t_p20 = timed(lambda s=state, m=model: m.pair_uncertainty(s, pair_obs[20], pair_act[20]),
                      args.repeats)
        t_p1 = timed(lambda s=state, m=model: m.pair_uncertainty(s, pair_obs[1], pair_act[1]), args.repeats)
        print(f"{name:<15} {args.num_states / t_states:>12,.0f} {20 * args.num_actions / t_p20:>20,.0f} "
              f"{args.num_actions / t_p1:>19,.0f} {1e3 * t_p1:>16.2f} {args.train_steps / t_fit:>14,.0f}")


if __name__ == "__main__":
    main(tyro.cli(Args))
