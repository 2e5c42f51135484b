"""Deterministic transforms of a dataset: prune a region, subsample whole episodes.

Both keep `episode_ids` of the source (so a derived row can be traced back) and keep rows in
order. An episode is a maximal run of rows with one episode id.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from activerl.datasets.transitions import Transitions


def _episode_bounds(t: Transitions) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) row indices (end exclusive) of each episode, by changes of `episode_ids`."""
    ids = t.episode_ids
    if len(ids) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    change = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(ids)]])
    return starts, ends


def prune_region(t: Transitions, inside: Callable[[np.ndarray], np.ndarray],
                 region_name: str = "region") -> Transitions:
    """Remove a region from the data, the way the paper's reference code prunes maze2d.

    `inside(observations [N, obs_dim]) -> bool [N]`. Semantics:
    - an episode whose first observation is inside the region is dropped;
    - any other episode is cut at its first transition whose observation *or* next observation
      is inside: that transition and everything after it are dropped, so no kept transition
      touches the region (not even as a next state, which would leak its value into bootstrapping);
    - the new last transition of a cut episode is marked `timeouts` (it did not end the MDP), and
      keeps its `terminals` flag;
    - an episode left with no transition is dropped.
    Raises ValueError when nothing is left.
    """
    n = len(t)
    touch = np.asarray(inside(t.observations), bool) | np.asarray(inside(t.next_observations), bool)
    if touch.shape != (n,):
        raise ValueError(f"`inside` must return a bool array of shape ({n},), got {touch.shape}")
    keep = np.zeros(n, bool)
    cut_last = []
    for s, e in zip(*_episode_bounds(t), strict=True):
        hits = np.flatnonzero(touch[s:e])
        stop = e if len(hits) == 0 else s + int(hits[0])
        if stop > s:
            keep[s:stop] = True
            if stop < e:
                cut_last.append(stop - 1)
    if not keep.any():
        raise ValueError(f"{t.source}: pruning {region_name} leaves no data "
                         f"(all {n} transitions are inside it or after an entry)")
    timeouts = t.timeouts.copy()
    timeouts[np.asarray(cut_last, np.int64)] = True
    out = Transitions(
        observations=t.observations, actions=t.actions, rewards=t.rewards,
        next_observations=t.next_observations, terminals=t.terminals, timeouts=timeouts,
        episode_ids=t.episode_ids, sim_states=t.sim_states, source=f"{t.source} pruned({region_name})",
    )
    return out.select(keep)


def subsample_episodes(t: Transitions, fraction: float, seed: int) -> Transitions:
    """Keep a seeded random `fraction` of the episodes, whole (at least one), in their order."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"Expect `fraction` in (0, 1], actually: {fraction}")
    starts, ends = _episode_bounds(t)
    n_episodes = len(starts)
    if n_episodes == 0:
        raise ValueError(f"{t.source}: cannot subsample an empty dataset")
    n_keep = max(1, int(round(fraction * n_episodes)))
    chosen = np.sort(np.random.default_rng(seed).choice(n_episodes, size=n_keep, replace=False))
    rows = np.concatenate([np.arange(starts[i], ends[i]) for i in chosen])
    sub = t.select(rows)
    return Transitions(
        observations=sub.observations, actions=sub.actions, rewards=sub.rewards,
        next_observations=sub.next_observations, terminals=sub.terminals, timeouts=sub.timeouts,
        episode_ids=sub.episode_ids, sim_states=sub.sim_states,
        source=f"{t.source} subsample({fraction}, seed {seed})",
    )
