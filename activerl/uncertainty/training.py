"""What every uncertainty model shares: its state pytree, the `lax.scan` training loop in which
each ensemble member draws its own minibatches and has its own Adam state, config checks,
and one save/load pair (config + spec + arrays in one atomically written file).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import flax.serialization
import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax

from activerl import checks
from activerl.datasets.replay_buffer import Batch, BufferArrays, sample_batch
from activerl.datasets.transitions import DataSpec
from activerl.files import atomic_write_bytes
from activerl.uncertainty.metrics import check_metric
from activerl.uncertainty.protocol import UncertaintyDef, register

FORMAT_VERSION = 1


class UncertaintyState(flax.struct.PyTreeNode):
    params: Any  # trained parameters; every leaf has the member axis first, [K, ...]
    opt_state: Any  # one Adam state per member (vmapped), leaves [K, ...]
    fixed: Any  # parameters never trained (RND's random targets); {} for the other models
    step: jax.Array  # int32 scalar: gradient steps taken so far
    config: Any = flax.struct.field(pytree_node=False)  # the model's frozen config dataclass
    spec: DataSpec = flax.struct.field(pytree_node=False)  # dims and offline standardisation


# loss_fn(params, state, batch with fields [K, B, ...], key) -> (per-member loss [K], info {name: [K]})
LossFn = Callable[[Any, UncertaintyState, Batch, jax.Array], tuple[jax.Array, dict]]


def make_optimizer(config) -> optax.GradientTransformation:
    return optax.adam(config.lr)


def new_state(config, spec: DataSpec, params, fixed=None) -> UncertaintyState:
    opt_state = jax.vmap(make_optimizer(config).init)(params)
    return UncertaintyState(params=params, opt_state=opt_state, fixed={} if fixed is None else fixed,
                            step=jnp.zeros((), jnp.int32), config=config, spec=spec)


def fit_members(state: UncertaintyState, buffer: BufferArrays, n_steps: int, key: jax.Array,
                loss_fn: LossFn, num_members: int, one_member_per_step: bool = False
                ) -> tuple[UncertaintyState, dict]:
    """`n_steps` gradient steps in one `lax.scan`. One step: member k draws its own batch of
    `config.batch_size` rows (with `config.recent_fraction` of them from the newest data) and
    takes one Adam step on its own loss; summing the member losses keeps the members' gradients
    independent. With `one_member_per_step` only one member, drawn uniformly, is updated (the
    reference code's schedule). Metrics come back stacked, [n_steps], averaged over members.
    Call again on a grown buffer to refit: training continues from the current parameters.
    """
    cfg = state.config
    optimizer = make_optimizer(cfg)

    def step(state: UncertaintyState, key: jax.Array):
        key_batch, key_loss, key_member = jax.random.split(key, 3)
        batch = jax.vmap(lambda k: sample_batch(buffer, k, cfg.batch_size, cfg.recent_fraction))(
            jax.random.split(key_batch, num_members))  # fields [K, B, ...]

        def total_loss(params):
            losses, info = loss_fn(params, state, batch, key_loss)  # [K]
            return losses.sum(), (losses, info)

        grads, (losses, info) = jax.grad(total_loss, has_aux=True)(state.params)
        updates, opt_state = jax.vmap(optimizer.update)(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        if one_member_per_step:
            chosen = jnp.arange(num_members) == jax.random.randint(key_member, (), 0, num_members)

            def keep_chosen(new, old):
                return jnp.where(chosen.reshape((num_members,) + (1,) * (new.ndim - 1)), new, old)

            params = jax.tree_util.tree_map(keep_chosen, params, state.params)
            opt_state = jax.tree_util.tree_map(keep_chosen, opt_state, state.opt_state)
        metrics = {"loss": losses.mean(), **{name: v.mean() for name, v in info.items()}}
        return state.replace(params=params, opt_state=opt_state, step=state.step + 1), metrics

    return jax.lax.scan(step, state, jax.random.split(key, n_steps))


def check_common_config(config) -> None:
    """Checks every model's config shares; call from `__post_init__`."""
    checks.positive(config, "batch_size", "lr")
    checks.in_closed(config, "recent_fraction", 0.0, 1.0)


def check_ensemble_config(config) -> None:
    """`check_common_config` plus what the disagreement models (ensembles) share."""
    check_common_config(config)
    check_metric(config.metric)
    checks.at_least(config, "num_members", 2)  # a disagreement needs two members


def check_scoring_inputs(spec: DataSpec, obs, actions=None) -> None:
    """Shape checks at trace time, naming the argument at fault."""
    if obs.ndim != 2 or obs.shape[1] != spec.obs_dim:
        raise ValueError(f"Expect `obs` of shape [B, {spec.obs_dim}], actually: {obs.shape}")
    if actions is not None and (actions.ndim != 3 or actions.shape[0] != obs.shape[0]
                                or actions.shape[2] != spec.act_dim):
        raise ValueError(f"Expect `actions` of shape [{obs.shape[0]}, M, {spec.act_dim}], "
                         f"actually: {actions.shape}")


# --- Save / load (shared by all models) ---
def save_state(model_name: str, state: UncertaintyState, path: str | os.PathLike) -> None:
    """One msgpack file holding the model name, config, spec and all arrays; written atomically."""
    meta = {"type": model_name, "format": FORMAT_VERSION,
            "config": dataclasses.asdict(state.config), "spec": state.spec.to_dict()}
    arrays = jax.tree_util.tree_map(np.asarray, flax.serialization.to_state_dict(state))
    payload = {"meta": json.dumps(meta), "state": arrays}
    atomic_write_bytes(path, flax.serialization.msgpack_serialize(payload))


def load_state(model_name: str, config_cls: type, init: Callable, path: str | os.PathLike
               ) -> UncertaintyState:
    """Rebuild the template with `init` from the stored config and spec, then fill in the arrays."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no uncertainty model checkpoint at {path}")
    try:
        raw = flax.serialization.msgpack_restore(path.read_bytes())
        meta = json.loads(raw["meta"])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path} is not an uncertainty model checkpoint: {e}") from e
    if meta.get("type") != model_name:
        raise ValueError(f"{path} holds a {meta.get('type')!r} model, expected {model_name!r}")
    try:
        config = config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["config"].items()})
    except TypeError as e:
        raise ValueError(f"{path}: stored config does not fit {config_cls.__name__}: {e}") from e
    spec = DataSpec.from_dict(meta["spec"])
    template = init(jax.random.PRNGKey(0), spec, config)
    try:
        state = flax.serialization.from_state_dict(template, raw["state"])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: arrays do not match the {model_name!r} model they claim: {e}") from e
    want = [np.shape(x) for x in jax.tree_util.tree_leaves(template)]
    got = [np.shape(x) for x in jax.tree_util.tree_leaves(state)]
    if want != got:
        raise ValueError(f"{path}: array shapes {got} differ from those its config builds, {want}")
    return jax.tree_util.tree_map(jnp.asarray, state)


def define(name: str, config_cls: type, init: Callable, fit: Callable, state_uncertainty: Callable,
           pair_uncertainty: Callable) -> UncertaintyDef:
    """Register a model whose checkpoints are the shared msgpack file above."""
    return register(UncertaintyDef(
        name=name, config_cls=config_cls, init=init, fit=fit, state_uncertainty=state_uncertainty,
        pair_uncertainty=pair_uncertainty, save=functools.partial(save_state, name),
        load=functools.partial(load_state, name, config_cls, init)))
