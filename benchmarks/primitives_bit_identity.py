"""Do two checkouts give bit-identical learners, uncertainty models and data primitives?

    python benchmarks/primitives_bit_identity.py --against /path/to/other/checkout

Each checkout runs in its own child process (PYTHONPATH set to it, the same XLA flags and cores):
a short training of every learner (TD3+BC with and without LayerNorm critics, IQL, BC
deterministic and Gaussian, CQL, SAC without and with observation standardisation) and every
uncertainty model (representation, dynamics, RND) on a tiny dataset, under the committed
action bounds [-1, 1] and asymmetric ones [-0.5, 2]; also the shipped behaviour policy's
actions and the start clusters. Each case prints a SHA-256 of its final state's leaves and
its outputs (actions, candidate actions, uncertainties, labels). Equal hashes mean the two
checkouts compute the same floats. Written to show that giving the networks, standardisation
and action scaling one home each moved no float (all 24 cases equal against c1d38c8); it takes
about five minutes per checkout on two busy cores, mostly compiling.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

STEPS = 20
BOUNDS = {"unit": (-1.0, 1.0), "asym": (-0.5, 2.0)}


def digest(*trees) -> str:
    import jax
    import numpy as np

    leaves = [x for t in trees for x in jax.tree_util.tree_leaves(t)]
    return hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in leaves)).hexdigest()[:16]


def dataset(low: float, high: float):
    import numpy as np

    from activerl.datasets.transitions import Transitions

    rng = np.random.default_rng(0)
    n, obs_dim, act_dim = 256, 4, 2
    obs = (rng.normal(size=(n, obs_dim)) * 2.0 + 1.0).astype(np.float32)
    unit = np.tanh(obs @ rng.normal(size=(obs_dim, act_dim)) * 0.5)
    actions = (low + (unit + 1.0) * 0.5 * (high - low)).astype(np.float32)
    return Transitions(observations=obs, actions=actions, rewards=np.sin(obs[:, 0]).astype(np.float32),
                       next_observations=(obs + 0.1 * rng.normal(size=obs.shape)).astype(np.float32),
                       terminals=rng.random(n) < 0.1, timeouts=np.zeros(n, bool),
                       episode_ids=np.zeros(n, np.int64))


def learner_cases() -> dict[str, str]:
    import jax
    import jax.numpy as jnp

    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.datasets.transitions import DataSpec
    from activerl.learners import get_learner

    variants = {"td3bc": {}, "td3bc-ln": dict(critic_layer_norm=True), "iql": {}, "bc": {},
                "bc-gauss": dict(stochastic=True), "cql": dict(cql_n_actions=4), "sac": {},
                "sac-std": dict(normalize_obs=True)}
    out = {}
    for bounds, (low, high) in BOUNDS.items():
        t = dataset(low, high)
        spec = DataSpec.from_transitions(t, action_low=low, action_high=high)
        buffer = ReplayBuffer.from_transitions(t, extra_capacity=16).arrays()
        obs = jnp.asarray(t.observations[:8])
        for variant, overrides in variants.items():
            defn = get_learner(variant.split("-")[0])
            cfg = defn.config_cls(hidden_dims=(32, 32), batch_size=16, **overrides)
            state = defn.init(jax.random.PRNGKey(0), spec, cfg)
            state, metrics = defn.train(state, buffer, STEPS, jax.random.PRNGKey(1))
            outputs = (defn.act(state, obs), defn.act(state, obs, jax.random.PRNGKey(2), deterministic=False),
                       defn.sample_actions(state, obs, 4, jax.random.PRNGKey(3), 0.3),
                       defn.exploration_action(state, obs, jax.random.PRNGKey(4)))
            out[f"learner/{variant}/{bounds}"] = digest(state, metrics, outputs)
    return out


def model_cases() -> dict[str, str]:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.datasets.transitions import DataSpec
    from activerl.uncertainty import get_uncertainty_model

    small = {"representation": dict(hidden=32, embed_dim=8, batch_size=32, recent_fraction=0.25),
             "dynamics": dict(hidden=(32, 32), batch_size=32, recent_fraction=0.25),
             "rnd": dict(hidden=(32,), out_dim=8, batch_size=32, recent_fraction=0.25)}
    out = {}
    for bounds, (low, high) in BOUNDS.items():
        t = dataset(low, high)
        spec = DataSpec.from_transitions(t, action_low=low, action_high=high)
        buffer = ReplayBuffer.from_transitions(t).arrays()
        obs = jnp.asarray(t.observations[:8])
        actions = jnp.asarray(np.random.default_rng(1).uniform(low, high, (8, 5, 2)), jnp.float32)
        for name, cfg in small.items():
            model = get_uncertainty_model(name)
            state = model.init(jax.random.PRNGKey(0), spec, model.config_cls(**cfg))
            state, metrics = model.fit(state, buffer, STEPS, jax.random.PRNGKey(1))
            outputs = (model.state_uncertainty(state, obs), model.pair_uncertainty(state, obs, actions))
            out[f"model/{name}/{bounds}"] = digest(state, metrics, outputs)
    return out


def data_cases() -> dict[str, str]:
    import numpy as np

    from activerl.collect.start_clusters import StartClusterConfig, cluster_states

    try:
        from activerl.tasks.behavior_policy import load_shipped
    except ImportError:  # a checkout from before the generators moved into tasks
        from activerl.datasets.behavior_policy import load_shipped

    out = {}
    rng = np.random.default_rng(0)
    policy = load_shipped("hopper-medium")
    obs = rng.normal(size=(64, policy.spec.obs_dim)).astype(np.float32)
    out["behavior_policy/hopper-medium"] = digest(policy.act(obs), policy.act(obs, np.random.default_rng(1)))
    blobs = [rng.normal(size=(300, 4)), rng.normal(size=(300, 4)) * 0.5 + 6.0]
    states = np.concatenate(blobs).astype(np.float32)
    clusters = cluster_states(states, StartClusterConfig(sample_size=400, num_neighbors=6), seed=3)
    nearest = [clusters.nearest_node(s) for s in states[::7]]
    out["start_clusters"] = digest(clusters.states, clusters.labels, clusters.mean, clusters.std,
                                   np.asarray(nearest))
    return out


def child() -> None:
    print(json.dumps({**learner_cases(), **model_cases(), **data_cases()}))


def run_child(checkout: Path) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(checkout.resolve())}
    script = str(Path(__file__).resolve())  # this file runs in both checkouts' children
    done = subprocess.run([sys.executable, script, "--child"], env=env, capture_output=True, text=True,
                          cwd=checkout)
    if done.returncode != 0:
        raise SystemExit(f"the child run on {checkout} failed:\n{done.stderr[-4000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", type=Path, help="another checkout to compare with (e.g. a git worktree)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child()
        return
    here = run_child(Path(__file__).resolve().parents[1])
    other = run_child(args.against) if args.against else {}
    print("XLA_FLAGS:", os.environ.get("XLA_FLAGS", "(unset)"))
    differ = 0
    for case, h in here.items():
        o = other.get(case)
        mark = "" if o is None else ("  same" if o == h else f"  DIFFERS ({args.against}: {o})")
        differ += o is not None and o != h
        print(f"{case:36s} {h}{mark}")
    if other:
        print(f"{len(here) - differ} of {len(here)} cases bit-identical")
        sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
