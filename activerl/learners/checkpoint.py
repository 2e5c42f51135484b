"""Save and load any learner state: config, data spec and arrays in one atomic file.

The file is a msgpack dict `{"learner": name, "config": json, "spec": json, "n_seeds": n or
-1, "state": arrays}`. `load` rebuilds a template through the learner's own `init` from the
stored config and spec (vmapped over `n_seeds` for a seed-stacked state), then restores the
arrays into it (OGBench's `restore_agent`), so a loaded state is exactly the saved one.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from activerl.datasets.transitions import DataSpec
from activerl.files import atomic_write_bytes
from activerl.learners.protocol import LearnerDef, get_learner, learner_names


def learner_of(config) -> LearnerDef:
    """The registered learner whose config class `config` is."""
    for name in learner_names():
        if get_learner(name).config_cls is type(config):
            return get_learner(name)
    raise ValueError(f"no registered learner has config class {type(config).__name__}")


def config_to_dict(config) -> dict:
    """`{"type": name, "params": {...}}`, the form a run's config.json nests (d3rlpy style)."""
    return {"type": learner_of(config).name, "params": dataclasses.asdict(config)}


def config_from_dict(d: dict):
    """Inverse of `config_to_dict`; unknown fields are an error that names them."""
    if set(d) != {"type", "params"}:
        raise ValueError(f"Expect a learner config dict with keys type, params; actually: {sorted(d)}")
    cls = get_learner(d["type"]).config_cls
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d["params"]) - fields)
    if unknown:
        raise ValueError(f"unknown fields for {cls.__name__}: {unknown}; known: {sorted(fields)}")
    # JSON turns tuples into lists; configs must stay hashable (they are static under jit).
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["params"].items()})


def save(state, path: str | os.PathLike) -> None:
    step = np.asarray(state.step)
    payload = {
        "learner": learner_of(state.config).name,
        "config": json.dumps(config_to_dict(state.config)),
        "spec": json.dumps(state.spec.to_dict()),
        "n_seeds": int(step.shape[0]) if step.ndim else -1,
        "state": jax.tree_util.tree_map(np.asarray, flax.serialization.to_state_dict(state)),
    }
    atomic_write_bytes(path, flax.serialization.msgpack_serialize(payload))


def load(path: str | os.PathLike):
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no learner checkpoint at {path}")
    try:
        payload = flax.serialization.msgpack_restore(path.read_bytes())
        defn = get_learner(payload["learner"])
        config = config_from_dict(json.loads(payload["config"]))
        spec = DataSpec.from_dict(json.loads(payload["spec"]))
        n_seeds = int(payload["n_seeds"])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path} is not a learner checkpoint: {e}") from e
    key = jax.random.PRNGKey(0)
    if n_seeds < 0:
        template = defn.init(key, spec, config)
    else:
        template = jax.vmap(lambda k: defn.init(k, spec, config))(jax.random.split(key, n_seeds))
    try:
        restored = flax.serialization.from_state_dict(template, payload["state"])
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"checkpoint {path} does not match a fresh {defn.name} state: {e}") from e
    for (where, a), b in zip(jax.tree_util.tree_leaves_with_path(restored),
                             jax.tree_util.tree_leaves(template), strict=True):
        if np.shape(a) != np.shape(b):
            raise ValueError(f"checkpoint {path}: {jax.tree_util.keystr(where)} has shape {np.shape(a)}, "
                             f"a fresh {defn.name} state has {np.shape(b)}")
    return jax.tree_util.tree_map(jnp.asarray, restored)
