"""D4RL-style locomotion datasets: a fixed behaviour policy run on the Gymnasium v5 env.

D4RL's `random` data is a uniform random policy; its `medium` data is the medium SAC policy
(about a third of expert return); 1M transitions each, episodes ending at a termination
(Hopper / Walker2d falling) or at the 1000-step time limit. Here the medium policy acts with
sampled actions (our reading of D4RL: the stochastic SAC policy, as it acts online).

Here `n_envs` envs are stepped in lockstep so a NumPy behaviour policy is called once per step on
all of them; each env is reset as soon as its episode ends. Episodes are kept in the order they
end (ties by env index) until they hold `num_samples` transitions; the last kept episode is cut
to the exact size and its last row marked `timeouts` (as D4RL's final episode), episodes still
running are dropped. `sim_states[t]` = concat(qpos, qvel) (float64, root x included) at
`observations[t]`. Every env's resets and the action noise come from generators spawned from
`seed`, so the same seed gives byte-identical arrays.

Note: D4RL collected one env's stream; the lockstep batch only changes the episode order.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.tasks.locomotion_env import HORIZON, LocomotionEnv

GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes
# actions [B, A] from observations [B, obs] and the noise generator
Policy = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def uniform_policy(low: np.ndarray, high: np.ndarray) -> Policy:
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    return lambda obs, rng: rng.uniform(low, high, size=(len(obs), len(low))).astype(np.float32)


def generate_locomotion(env_name: str, policy: Policy | None, num_samples: int, seed: int,
                        n_envs: int = 16, horizon: int = HORIZON, label: str = "",
                        progress=None) -> Transitions:
    """`num_samples` transitions of `policy` (None: uniform random actions) on `env_name`.

    progress: an `activerl.progress` reporter (`phase`, `advance`), or None."""
    if num_samples <= 0:
        raise ValueError(f"Expect `num_samples` to be positive, actually: {num_samples}")
    if n_envs <= 0:
        raise ValueError(f"Expect `n_envs` to be positive, actually: {n_envs}")
    envs = [LocomotionEnv(env_name, horizon) for _ in range(n_envs)]
    spec = envs[0].spec_
    policy = policy or uniform_policy(envs[0].action_space.low, envs[0].action_space.high)
    seq = np.random.SeedSequence(seed)
    action_rng, *reset_rngs = (np.random.default_rng(s) for s in seq.spawn(n_envs + 1))

    def reset(i: int) -> np.ndarray:
        return envs[i].reset(seed=int(reset_rngs[i].integers(2**31)))[0]

    # Per-env episode in progress: [n_envs, horizon, ...]
    obs_buf = np.zeros((n_envs, horizon + 1, spec.obs_dim), np.float32)
    act_buf = np.zeros((n_envs, horizon, spec.act_dim), np.float32)
    rew_buf = np.zeros((n_envs, horizon), np.float32)
    sim_buf = np.zeros((n_envs, horizon, spec.nq + spec.nv), np.float64)
    length = np.zeros(n_envs, np.int64)
    obs = np.stack([reset(i) for i in range(n_envs)])
    obs_buf[:, 0] = obs
    episodes: list[tuple[int, int, bool]] = []  # (env, length, terminated), in order of ending
    parts: list[dict[str, np.ndarray]] = []
    kept = 0
    if progress is not None:
        progress.phase(f"generating {env_name} {label}".strip(), num_samples)
    while kept < num_samples:
        actions = np.asarray(policy(obs, action_rng), np.float32)
        if actions.shape != (n_envs, spec.act_dim) or not np.all(np.isfinite(actions)):
            raise ValueError(f"{env_name}: the behaviour policy returned actions of shape {actions.shape} "
                             f"(expected ({n_envs}, {spec.act_dim})), "
                             f"finite: {bool(np.isfinite(actions).all())}")
        for i in range(n_envs):
            t = length[i]
            sim_buf[i, t] = envs[i].sim_state()
            act_buf[i, t] = actions[i]
            o, r, terminated, truncated, _ = envs[i].step(actions[i])
            rew_buf[i, t] = r
            obs_buf[i, t + 1] = o
            length[i] = t + 1
            obs[i] = o
            if (terminated or truncated) and kept < num_samples:
                n = int(length[i])
                episodes.append((i, n, bool(terminated)))
                parts.append({"obs": obs_buf[i, : n + 1].copy(), "act": act_buf[i, :n].copy(),
                              "rew": rew_buf[i, :n].copy(), "sim": sim_buf[i, :n].copy()})
                kept += n
                if progress is not None:
                    progress.advance(n)
            if terminated or truncated:
                obs[i] = reset(i)
                obs_buf[i, 0] = obs[i]
                length[i] = 0
    for env in envs:
        env.close()

    lengths = np.array([n for _, n, _ in episodes])
    terminals = np.concatenate([np.eye(1, n, n - 1, dtype=bool)[0] & term for _, n, term in episodes])
    timeouts = np.concatenate([np.eye(1, n, n - 1, dtype=bool)[0] & (not term) for _, n, term in episodes])
    ep_ids = np.repeat(np.arange(len(episodes), dtype=np.int64), lengths)
    cat = {k: np.concatenate([p[k][:-1] if k == "obs" else p[k] for p in parts])
           for k in ("obs", "act", "rew", "sim")}
    next_obs = np.concatenate([p["obs"][1:] for p in parts])
    s = slice(0, num_samples)
    timeouts = timeouts[s].copy()
    terminals = terminals[s].copy()
    if not (terminals[-1] or timeouts[-1]):
        timeouts[-1] = True  # the cut last episode
    return Transitions(
        observations=cat["obs"][s], actions=cat["act"][s], rewards=cat["rew"][s],
        next_observations=next_obs[s], terminals=terminals, timeouts=timeouts, episode_ids=ep_ids[s],
        sim_states=cat["sim"][s],
        source=f"<generated {env_name} {label}, {num_samples} samples, seed {seed}>",
    )

