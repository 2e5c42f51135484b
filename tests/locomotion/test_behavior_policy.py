"""Behaviour-policy files: export from SAC, load, act (NumPy == JAX), integrity checks."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from activerl.behavior.training import online_spec
from activerl.learners import sac
from activerl.tasks.behavior_policy import BehaviorPolicy, shipped_policy_path
from activerl.tasks.locomotion_env import LocomotionEnv

SHIPPED = sorted(p.stem for p in shipped_policy_path("x").parent.glob("*-medium.json"))


def _tiny_sac(env: LocomotionEnv, seed: int = 0):
    cfg = sac.SACConfig(hidden_dims=(16, 16), batch_size=8)
    return sac.init(jax.random.PRNGKey(seed), online_spec(env), cfg)


def test_exported_policy_loads_and_acts_like_the_sac_actor(tmp_path):
    env = LocomotionEnv("hopper")
    state = _tiny_sac(env)
    policy = BehaviorPolicy.from_sac(state, "hopper", info={"command": "test", "seed": 0})
    wpath, jpath = policy.save(tmp_path, "hopper-medium")
    loaded = BehaviorPolicy.load(jpath)
    assert loaded.info["command"] == "test" and loaded.info["sac_config"]["hidden_dims"] == [16, 16]
    obs = np.stack([env.reset(seed=i)[0] for i in range(5)])
    np.testing.assert_allclose(loaded.act(obs), np.asarray(sac.act(state, jnp.asarray(obs))), atol=1e-5)
    sampled = loaded.act(obs, np.random.default_rng(0))
    assert sampled.shape == (5, 3) and np.all(np.abs(sampled) <= 1.0)
    assert not np.allclose(sampled, loaded.act(obs))
    # Same rng, same samples: generation is reproducible.
    np.testing.assert_array_equal(sampled, loaded.act(obs, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="observations of shape"):
        loaded.act(obs[:, :5])

    # A changed weights file is refused.
    blob = bytearray(wpath.read_bytes())
    blob[-1] ^= 1
    wpath.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="weights_sha256"):
        BehaviorPolicy.load(jpath)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_loads_acts_and_states_its_provenance(name):
    policy = BehaviorPolicy.load(shipped_policy_path(name))
    meta = json.loads(Path(shipped_policy_path(name)).read_text())
    for key in ("command", "training_config", "sac_updates", "evaluation"):
        assert key in meta, key
    env = LocomotionEnv(policy.env)
    obs = np.stack([env.reset(seed=i)[0] for i in range(4)])
    actions = policy.act(obs, np.random.default_rng(0))
    assert actions.shape == (4, env.spec_.act_dim) and np.all(np.isfinite(actions))
    # A trained medium policy keeps the agent going far longer than random actions (~20 steps).
    total = 0.0
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, r, terminated, _, _ = env.step(policy.act(obs[None])[0])
        total += r
        if terminated:
            break
    assert total > 150.0, total


def test_medium_dataset_comes_from_the_behavior_policy_and_records_it(tmp_path, monkeypatch):
    from activerl.datasets import minari_io
    from activerl.tasks.locomotion import LocomotionTask

    env = LocomotionEnv("hopper")
    policy = BehaviorPolicy.from_sac(_tiny_sac(env, seed=1), "hopper", info={"command": "test"})
    _, jpath = policy.save(tmp_path / "policies", "hopper-medium")
    shipped = BehaviorPolicy.load(jpath)
    monkeypatch.setattr(LocomotionTask, "_behavior_policy", lambda self: shipped)
    task = LocomotionTask("hopper", "medium", num_samples=400, data_root=tmp_path / "data")
    t = task.full_dataset(progress=False)
    meta = minari_io.read_sidecar(task.full_dataset_id, task.data_root)["metadata"]
    assert meta["behavior_policy_sha256"] == shipped.info["weights_sha256"]
    # Every action is a sample of the policy at its state: within 4 std of its mean, not uniform.
    mean, log_std = shipped._mean_log_std(t.observations)
    u = np.arctanh(np.clip(t.actions, -0.999999, 0.999999))
    assert np.all(np.abs(u - mean) < 4.0 * np.exp(log_std) + 1e-3)
    # A changed policy does not silently reuse the stored data.
    other = BehaviorPolicy.from_sac(_tiny_sac(env, seed=2), "hopper", info={})
    _, jpath2 = other.save(tmp_path / "policies2", "hopper-medium")
    loaded2 = BehaviorPolicy.load(jpath2)
    monkeypatch.setattr(LocomotionTask, "_behavior_policy", lambda self: loaded2)
    again = LocomotionTask("hopper", "medium", num_samples=400, data_root=tmp_path / "data")
    with pytest.raises(ValueError, match="behavior_policy_sha256"):
        again.full_dataset(progress=False)
