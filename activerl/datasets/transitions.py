"""Flat transition arrays, the one vocabulary every part of activerl speaks.

`terminals` only cuts bootstrapping (a true end of the MDP); `timeouts` only ends an episode
(time limit, budget cut, early stop, or the end of a pruned episode). Both can be false on the
last transition of a stream only if the stream continues.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from activerl.datasets.scaling import STD_EPS, fit_statistics

FIELDS = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")


@dataclasses.dataclass(frozen=True)
class Transitions:
    observations: np.ndarray  # [N, obs_dim] float32
    actions: np.ndarray  # [N, act_dim] float32
    rewards: np.ndarray  # [N] float32
    next_observations: np.ndarray  # [N, obs_dim] float32
    terminals: np.ndarray  # [N] bool
    timeouts: np.ndarray  # [N] bool
    episode_ids: np.ndarray  # [N] int64, non-decreasing within a stream
    # Simulator state (qpos then qvel) at `observations`, so any dataset state can be reset to.
    sim_states: np.ndarray | None = None  # [N, nq + nv] float64
    source: str = "<memory>"  # file the arrays came from, named in errors

    def __post_init__(self):
        n = len(self.observations)
        named = {f: getattr(self, f) for f in (*FIELDS, "episode_ids")}
        if self.sim_states is not None:
            named["sim_states"] = self.sim_states
        for name, arr in named.items():
            if not isinstance(arr, np.ndarray):
                raise TypeError(f"{self.source}: field `{name}` must be a numpy array, got {type(arr)}")
            if len(arr) != n:
                raise ValueError(
                    f"{self.source}: field `{name}` has {len(arr)} rows but `observations` has {n}"
                )
        for name in ("observations", "next_observations", "actions"):
            if getattr(self, name).ndim != 2:
                raise ValueError(f"{self.source}: field `{name}` must be 2-D, got shape "
                                 f"{getattr(self, name).shape}")
        if self.observations.shape != self.next_observations.shape:
            raise ValueError(f"{self.source}: `observations` {self.observations.shape} and "
                             f"`next_observations` {self.next_observations.shape} differ")
        for name in ("observations", "actions", "rewards", "next_observations"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{self.source}: field `{name}` contains NaN or inf")

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[1]

    @property
    def act_dim(self) -> int:
        return self.actions.shape[1]

    def select(self, mask_or_index: np.ndarray) -> Transitions:
        """Rows picked by a boolean mask or an index array (order kept)."""
        sim = None if self.sim_states is None else self.sim_states[mask_or_index]
        return Transitions(
            **{f: getattr(self, f)[mask_or_index] for f in (*FIELDS, "episode_ids")},
            sim_states=sim,
            source=self.source,
        )

    @staticmethod
    def concatenate(parts: list[Transitions], source: str = "<concatenated>") -> Transitions:
        if not parts:
            raise ValueError("cannot concatenate an empty list of Transitions")
        with_sim = [p.sim_states is not None for p in parts]
        sim = np.concatenate([p.sim_states for p in parts]) if all(with_sim) else None
        return Transitions(
            **{f: np.concatenate([getattr(p, f) for p in parts]) for f in (*FIELDS, "episode_ids")},
            sim_states=sim,
            source=source,
        )

    def episode_starts(self) -> np.ndarray:
        """Index of the first transition of each episode."""
        ends = self.terminals | self.timeouts
        starts = np.flatnonzero(np.concatenate([[True], ends[:-1]]))
        return starts


@dataclasses.dataclass(frozen=True)
class DataSpec:
    """What a learner or an uncertainty model must know about the data before it is built.

    The standardisation statistics are fitted once, on the offline data, and then kept: a
    growing buffer must not move them (the reference code refit them, a bug).
    """

    obs_dim: int
    act_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    obs_mean: tuple[float, ...]
    obs_std: tuple[float, ...]

    @staticmethod
    def from_transitions(t: Transitions, action_low: float = -1.0, action_high: float = 1.0,
                         eps: float = STD_EPS) -> DataSpec:
        if len(t) == 0:
            mean = np.zeros(t.obs_dim)
            std = np.ones(t.obs_dim)
        else:
            mean, std = fit_statistics(t.observations, eps)
        return DataSpec(
            obs_dim=t.obs_dim,
            act_dim=t.act_dim,
            action_low=(float(action_low),) * t.act_dim,
            action_high=(float(action_high),) * t.act_dim,
            obs_mean=tuple(float(x) for x in mean),
            obs_std=tuple(float(x) for x in std),
        )

    @staticmethod
    def without_statistics(obs_dim: int, act_dim: int, action_low, action_high) -> DataSpec:
        """For a run without offline data (the online variant): dimensions and action bounds from
        the environment, zero mean and unit std, so standardising with this spec is the identity."""
        low = np.broadcast_to(np.asarray(action_low, np.float64), (act_dim,))
        high = np.broadcast_to(np.asarray(action_high, np.float64), (act_dim,))
        return DataSpec(obs_dim=int(obs_dim), act_dim=int(act_dim),
                        action_low=tuple(float(x) for x in low), action_high=tuple(float(x) for x in high),
                        obs_mean=(0.0,) * obs_dim, obs_std=(1.0,) * obs_dim)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict) -> DataSpec:
        return DataSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
