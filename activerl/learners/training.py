"""The training loop every learner shares: `n_steps` updates inside one `lax.scan`.

One step draws a batch with `sample_batch(buffer, batch_key, config.batch_size)` and applies
the learner's `update(state, batch, update_key)`. The keys are derived as

    step_keys = jax.random.split(key, n_steps)
    batch_key, update_key = jax.random.split(step_keys[i])

so `train(state, buffer, n, key)` equals n calls of `update` made with those keys (the
contract test checks it). The buffer is an argument, not a closed-over constant: its capacity
is fixed and its `size` traced, so a run on a growing buffer compiles once.

Metrics come back *stacked*: each value has shape [n_steps] (plus a leading seed axis under
vmap); average them yourself. Seeds vectorise as

    states = jax.vmap(functools.partial(init, spec=spec, config=cfg))(jax.random.split(key, n))
    states, metrics = vmap_seeds(lambda s, k: train(s, buffer, n_steps, k))(states, keys)

(the buffer is shared by all seeds and `n_steps` stays a static Python int by closure).
`vmap_seeds` is `jax.vmap` with the seeds' step counters shared, which keeps TD3+BC's delayed
actor update a `cond` (a plain vmap computes it on every step: 0.77x the speed, measured by
benchmarks/learner_speed_levers.py); the results are the same.
`mean_metrics` averages stacked metrics, counting delayed updates (TD3+BC's actor) only on the
steps they ran.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from activerl import checks
from activerl.datasets.replay_buffer import sample_batch


def make_train(update: Callable) -> Callable:
    """Build `train(state, buffer, n_steps, key) -> (state, stacked metrics)` from `update`."""

    @functools.partial(jax.jit, static_argnames="n_steps")
    def train(state, buffer, n_steps: int, key: jax.Array):
        if not isinstance(n_steps, int) or n_steps <= 0:
            raise ValueError(f"Expect `n_steps` to be a positive int, actually: {n_steps!r}")

        def step(state, step_key):
            batch_key, update_key = jax.random.split(step_key)
            batch = sample_batch(buffer, batch_key, state.config.batch_size)
            return update(state, batch, update_key)

        return jax.lax.scan(step, state, jax.random.split(key, n_steps))

    train.__doc__ = f"`n_steps` calls of `{update.__module__}.update` in one lax.scan (see training.py)."
    return train


# Integer counters of a learner state that every seed of a vmapped run shares (they start equal
# and all seeds take the same number of updates).
SHARED_COUNTERS = ("step", "finetune_start", "finetune_steps", "ppo_start")


def vmap_seeds(fn: Callable, in_axes=0) -> Callable:
    """`jax.jit(jax.vmap(fn, in_axes))` over seeds whose first argument is a stacked learner state,
    with the state's counters (`SHARED_COUNTERS`) passed unbatched: under a plain vmap the step
    counter is batched, so a delayed update's `lax.cond` on it (TD3+BC's actor) becomes a select
    that computes the skipped branch on every step; with one shared counter it stays a cond.
    Returns `(states, rest)` with the counters broadcast back to the seed axis. The seeds' counters
    must be equal (they are when the states come from one vmapped `init` and share each call)."""
    axes = in_axes if isinstance(in_axes, tuple) else None

    def counters_of(states):
        return [f for f in SHARED_COUNTERS if hasattr(states, f)]

    @jax.jit
    def run(states, *args):
        n = jax.tree_util.tree_leaves(states)[0].shape[0]
        names = counters_of(states)
        shared = states.replace(**{f: getattr(states, f)[0] for f in names})
        state_axes = jax.tree_util.tree_map(lambda _: 0, shared).replace(**{f: None for f in names})
        rest_axes = axes[1:] if axes is not None else (in_axes,) * len(args)
        vmapped = jax.vmap(fn, in_axes=(state_axes, *rest_axes), out_axes=(state_axes, 0))
        out, rest = vmapped(shared, *args)
        return out.replace(**{f: jnp.broadcast_to(getattr(out, f), (n,)) for f in names}), rest

    return run


def mean_metrics(metrics: dict) -> dict[str, float]:
    """The mean of each stacked metric. A group with a `<group>/updated` flag (1 on steps where
    that part was updated, 0 where it was skipped and its metrics are 0) is averaged over its
    updated steps only, so a delayed actor's loss is not diluted by the skipped steps."""
    out = {}
    for name, values in metrics.items():
        values = np.asarray(values, np.float64)
        group = name.split("/", 1)[0]
        flag = metrics.get(f"{group}/updated")
        if flag is not None and not name.endswith("/updated"):
            weight = np.asarray(flag, np.float64)
            out[name] = float((values * weight).sum() / weight.sum()) if weight.sum() > 0 else float("nan")
        else:
            out[name] = float(values.mean())
    return out


def adam_step(tx: optax.GradientTransformation, params, opt_state, grads):
    """One optimiser step; returns (params, opt_state)."""
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state


def check_config(config, positive: tuple[str, ...] = (), unit: tuple[str, ...] = ()) -> None:
    """Fail early, naming the field: `positive` fields must be > 0, `unit` fields in [0, 1], and
    `hidden_dims` (when the config has it) one or more positive widths."""
    checks.positive(config, *positive)
    for name in unit:
        checks.in_closed(config, name, 0.0, 1.0)
    if hasattr(config, "hidden_dims"):
        checks.positive_sizes(config, "hidden_dims")


def unchanged_by_finetune(state, total_steps: int):
    """`begin_finetune` of learners that fine-tune with their offline update: the same state."""
    if not isinstance(total_steps, int) or total_steps <= 0:
        raise ValueError(f"Expect `total_steps` to be a positive int, actually: {total_steps!r}")
    return state
