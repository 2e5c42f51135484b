"""A growable replay buffer with a fixed capacity, so jitted training compiles once per run.

The host side (`ReplayBuffer`) appends numpy transitions; `arrays()` hands a pytree of device
arrays of the full capacity plus the traced `size` to jitted code, where `sample_batch` draws
indices below `size`. Capacity = offline size + online budget is known up front.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from activerl.datasets.transitions import Transitions


@flax.struct.dataclass
class Batch:
    observations: jax.Array  # [B, obs_dim]
    actions: jax.Array  # [B, act_dim]
    rewards: jax.Array  # [B]
    next_observations: jax.Array  # [B, obs_dim]
    terminals: jax.Array  # [B] float32, 1.0 cuts bootstrapping


@flax.struct.dataclass
class BufferArrays:
    """The buffer as jitted code sees it: rows >= size are padding and never sampled."""

    observations: jax.Array  # [C, obs_dim]
    actions: jax.Array  # [C, act_dim]
    rewards: jax.Array  # [C]
    next_observations: jax.Array  # [C, obs_dim]
    terminals: jax.Array  # [C]
    size: jax.Array  # int32 scalar
    recent_start: jax.Array  # int32 scalar: first row of the newest data (for mixed sampling)
    # float32 scalar: share of a batch drawn from rows >= recent_start when the caller of
    # `sample_batch` does not fix one; traced, so changing it does not recompile.
    recent_fraction: jax.Array

    @property
    def capacity(self) -> int:
        return self.observations.shape[0]


def sample_batch(buffer: BufferArrays, key: jax.Array, batch_size: int,
                 recent_fraction: float | None = None) -> Batch:
    """Uniform rows below `size`, mixed with rows from [recent_start, size) (uniform there too;
    falls back to uniform if that range is empty).

    With a static `recent_fraction`, exactly that share of the batch is recent. With None the
    buffer's traced `recent_fraction` applies, row by row (each row is recent with that
    probability), so the mixture can change between calls without recompiling."""
    key_all, key_recent = jax.random.split(key)
    idx = jax.random.randint(key_all, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    lo = jnp.minimum(buffer.recent_start, jnp.maximum(buffer.size - 1, 0))
    if recent_fraction is None:
        key_recent, key_coin = jax.random.split(key_recent)
        recent = jax.random.randint(key_recent, (batch_size,), lo, jnp.maximum(buffer.size, lo + 1))
        take_recent = jax.random.uniform(key_coin, (batch_size,)) < buffer.recent_fraction
        idx = jnp.where(take_recent, recent, idx)
    elif recent_fraction > 0.0:
        n_recent = int(round(batch_size * recent_fraction))
        recent = jax.random.randint(key_recent, (n_recent,), lo, jnp.maximum(buffer.size, lo + 1))
        idx = idx.at[:n_recent].set(recent)
    return Batch(
        observations=buffer.observations[idx],
        actions=buffer.actions[idx],
        rewards=buffer.rewards[idx],
        next_observations=buffer.next_observations[idx],
        terminals=buffer.terminals[idx],
    )


class ReplayBuffer:
    """Host-side storage. `add` appends; `arrays()` gives the jit-facing view."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, sim_dim: int | None = None):
        if capacity <= 0:
            raise ValueError(f"Expect `capacity` to be positive, actually: {capacity}")
        self.capacity = int(capacity)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.observations = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.rewards = np.zeros((capacity,), np.float32)
        self.next_observations = np.zeros((capacity, obs_dim), np.float32)
        self.terminals = np.zeros((capacity,), bool)
        self.timeouts = np.zeros((capacity,), bool)
        self.episode_ids = np.zeros((capacity,), np.int64)
        self.sim_states = None if sim_dim is None else np.zeros((capacity, sim_dim), np.float64)
        self.size = 0
        self.recent_start = 0

    @staticmethod
    def from_transitions(t: Transitions, extra_capacity: int = 0) -> ReplayBuffer:
        sim_dim = None if t.sim_states is None else t.sim_states.shape[1]
        buf = ReplayBuffer(max(len(t) + extra_capacity, 1), t.obs_dim, t.act_dim, sim_dim)
        if len(t):
            buf.add(t)
        buf.recent_start = 0
        return buf

    def add(self, t: Transitions, mark_recent: bool = True) -> None:
        if t.obs_dim != self.obs_dim or t.act_dim != self.act_dim:
            raise ValueError(
                f"transitions from {t.source} have obs/act dims ({t.obs_dim}, {t.act_dim}), "
                f"buffer expects ({self.obs_dim}, {self.act_dim})"
            )
        n = len(t)
        if self.size + n > self.capacity:
            raise ValueError(
                f"buffer capacity {self.capacity} exceeded: holds {self.size}, adding {n}"
            )
        s = slice(self.size, self.size + n)
        self.observations[s] = t.observations
        self.actions[s] = t.actions
        self.rewards[s] = t.rewards
        self.next_observations[s] = t.next_observations
        self.terminals[s] = t.terminals
        self.timeouts[s] = t.timeouts
        self.episode_ids[s] = t.episode_ids
        if self.sim_states is not None and t.sim_states is not None:
            self.sim_states[s] = t.sim_states
        if mark_recent:
            self.recent_start = self.size
        self.size += n

    def mark_recent(self, start: int) -> None:
        """Rows from `start` on are the newest data (as if one `add` had written them)."""
        if not 0 <= start <= self.size:
            raise ValueError(f"Expect `start` in [0, {self.size}], actually: {start}")
        self.recent_start = start

    def transitions(self, start: int = 0, stop: int | None = None) -> Transitions:
        stop = self.size if stop is None else stop
        s = slice(start, stop)
        return Transitions(
            observations=self.observations[s].copy(),
            actions=self.actions[s].copy(),
            rewards=self.rewards[s].copy(),
            next_observations=self.next_observations[s].copy(),
            terminals=self.terminals[s].copy(),
            timeouts=self.timeouts[s].copy(),
            episode_ids=self.episode_ids[s].copy(),
            sim_states=None if self.sim_states is None else self.sim_states[s].copy(),
            source="<replay buffer>",
        )

    def arrays(self, recent_start: int | None = None, recent_fraction: float = 0.0) -> BufferArrays:
        """The jit-facing view. `recent_start` (default: the start of the newest `add`) and
        `recent_fraction` set the mixture `sample_batch` draws when its caller fixes none."""
        if not 0.0 <= recent_fraction <= 1.0:
            raise ValueError(f"Expect `recent_fraction` in [0, 1], actually: {recent_fraction}")
        return BufferArrays(
            observations=jnp.asarray(self.observations),
            actions=jnp.asarray(self.actions),
            rewards=jnp.asarray(self.rewards),
            next_observations=jnp.asarray(self.next_observations),
            terminals=jnp.asarray(self.terminals, jnp.float32),
            size=jnp.asarray(self.size, jnp.int32),
            recent_start=jnp.asarray(self.recent_start if recent_start is None else recent_start, jnp.int32),
            recent_fraction=jnp.asarray(recent_fraction, jnp.float32),
        )

    def sample(self, key: jax.Array, batch_size: int) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayBuffer")
        return sample_batch(self.arrays(), key, batch_size)

    def save(self, path) -> None:
        from activerl.files import atomic_write_with

        fields = dict(observations=self.observations[: self.size],
                      actions=self.actions[: self.size], rewards=self.rewards[: self.size],
                      next_observations=self.next_observations[: self.size],
                      terminals=self.terminals[: self.size], timeouts=self.timeouts[: self.size],
                      episode_ids=self.episode_ids[: self.size],
                      meta=np.array([self.capacity, self.size, self.recent_start]))
        if self.sim_states is not None:
            fields["sim_states"] = self.sim_states[: self.size]
        atomic_write_with(path, lambda p: np.savez(p, **fields))

    @staticmethod
    def load(path) -> ReplayBuffer:
        try:
            z = np.load(path)
        except (OSError, ValueError) as e:
            raise ValueError(f"cannot read replay buffer {path}: {e}") from e
        capacity, size, recent = (int(x) for x in z["meta"])
        sim = z["sim_states"] if "sim_states" in z else None
        buf = ReplayBuffer(capacity, z["observations"].shape[1], z["actions"].shape[1],
                           None if sim is None else sim.shape[1])
        t = Transitions(observations=z["observations"], actions=z["actions"],
                        rewards=z["rewards"], next_observations=z["next_observations"],
                        terminals=z["terminals"], timeouts=z["timeouts"],
                        episode_ids=z["episode_ids"], sim_states=sim, source=str(path))
        if size:
            buf.add(t)
        buf.recent_start = recent
        return buf
