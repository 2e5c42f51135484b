"""The goal-conditioned travel policy of the restricted-start variant ("reach" start rule).

Paper: appendix "Fixed initial state distribution". Sub-trajectories of length 32 are sampled
from the offline data, the last state of each is its goal, the reward is 1 at the goal state,
the discount 0.99, and the policy is trained with TD3+BC. One window of L transitions, rows
i .. i + L - 1 of one episode, becomes L relabelled rows:

| field             | row t of the window                                    |
|-------------------|--------------------------------------------------------|
| observations      | [s_t, g], g = goal_fn(next_observations[i + L - 1])    |
| next_observations | [s_t+1, g]                                             |
| rewards           | 1.0 on the last row (its next state is the goal), else 0 |
| terminals         | True on the last row only (reaching the goal ends the task, so Q = 0.99^steps) |
| timeouts          | False                                                  |
| episode_ids       | the window's index                                     |

A window never crosses an episode boundary (an episode id change or a terminal / timeout
flag), so a pruned episode's cut is never bridged.

The goal function maps observations to goal space: "state" = the whole observation, "xy" =
its first two coordinates (the position in maze2d, whose observation is [x, y, vx, vy]); the
experiment loop picks "xy" for maze tasks, because a travel target is a place, not a velocity.

Note: the paper trains a transformer; here the project's MLP TD3+BC learns on [state, goal]
observations (the current state as the only context).
Note: training goals are at most L steps away, while a travel target can be further; the
policy has to extrapolate, and the agent's `reach_max_steps` bounds what a failed travel costs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.files import atomic_write_json, read_json
from activerl.learners import checkpoint, td3bc
from activerl.learners.td3bc import TD3BCConfig, TD3BCState

GOAL_FUNCTIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "state": lambda obs: obs,
    "xy": lambda obs: obs[..., :2],
}


def goal_function(name: str) -> Callable[[np.ndarray], np.ndarray]:
    if name not in GOAL_FUNCTIONS:
        raise ValueError(f"unknown goal function {name!r}; known: {', '.join(GOAL_FUNCTIONS)}")
    return GOAL_FUNCTIONS[name]


@dataclasses.dataclass(frozen=True)
class GoalPolicyConfig:
    # Goal space: "state" (the whole observation) or "xy" (its first two coordinates).
    goal: str = "state"
    # L: transitions per sub-trajectory; the goal is the state after the last (the paper: 32).
    subtrajectory_length: int = 32
    # Windows drawn (with replacement) from the offline data; the relabelled set has L rows each.
    num_subtrajectories: int = 20_000
    # TD3+BC gradient steps on the relabelled set.
    train_steps: int = 100_000
    # The learner's own knobs; its discount 0.99 is the paper's.
    learner: TD3BCConfig = TD3BCConfig()

    def validate(self) -> None:
        goal_function(self.goal)
        for name in ("subtrajectory_length", "num_subtrajectories", "train_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"Expect `GoalPolicyConfig.{name}` >= 1, actually: {getattr(self, name)}")


def window_starts(t: Transitions, length: int) -> np.ndarray:
    """First rows of every window of `length` transitions that stays inside one episode."""
    n = len(t)
    if n < length:
        return np.zeros(0, np.int64)
    ends = t.terminals | t.timeouts
    new_segment = np.ones(n, bool)  # row i begins a segment: a new episode id, or after an end flag
    new_segment[1:] = (t.episode_ids[1:] != t.episode_ids[:-1]) | ends[:-1]
    segment = np.cumsum(new_segment)
    first = np.arange(n - length + 1)
    return first[segment[first] == segment[first + length - 1]]


def relabel_with_goals(t: Transitions, length: int, num: int, goal_fn: Callable[[np.ndarray], np.ndarray],
                       seed: int) -> Transitions:
    """`num` seeded windows of `length` transitions, relabelled towards their last state (see the
    module docstring for the layout)."""
    if length < 1 or num < 1:
        raise ValueError(f"Expect `length` >= 1 and `num` >= 1, actually: {length} and {num}")
    starts = window_starts(t, length)
    if len(starts) == 0:
        raise ValueError(f"{t.source}: no episode segment holds a sub-trajectory of {length} transitions; "
                         "lower `subtrajectory_length`")
    starts = np.random.default_rng(seed).choice(starts, size=num)
    rows = (starts[:, None] + np.arange(length)[None]).ravel()  # [num * L], window-major
    goals = goal_fn(t.next_observations[starts + length - 1])  # [num, goal_dim]
    goals = np.repeat(goals, length, axis=0).astype(np.float32)
    last = np.tile(np.arange(length) == length - 1, num)
    return Transitions(
        observations=np.concatenate([t.observations[rows], goals], axis=1),
        actions=t.actions[rows],
        rewards=last.astype(np.float32),
        next_observations=np.concatenate([t.next_observations[rows], goals], axis=1),
        terminals=last,
        timeouts=np.zeros(len(rows), bool),
        episode_ids=np.repeat(np.arange(num, dtype=np.int64), length),
        source=f"{t.source} relabelled(goals, L={length})",
    )


class GoalPolicy:
    """A TD3+BC state over [state, goal] observations, with its goal function."""

    STATE_FILE, INFO_FILE = "goal_policy.msgpack", "goal_policy.json"

    def __init__(self, state: TD3BCState, goal: str):
        self.state, self.goal = state, goal
        self._goal_fn = goal_function(goal)

    def goal_of(self, observations: np.ndarray) -> np.ndarray:
        return np.asarray(self._goal_fn(np.asarray(observations, np.float32)))

    def action(self, obs: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The action towards `target` (an observation) from `obs`: [act_dim]."""
        x = np.concatenate([np.asarray(obs, np.float32), self.goal_of(target)])[None]
        return np.asarray(td3bc.act(self.state, x)[0], np.float32)

    def save(self, directory: str | Path) -> None:
        """Into `directory`; the info file is written last and marks the save complete."""
        directory = Path(directory)
        checkpoint.save(self.state, directory / self.STATE_FILE)
        atomic_write_json(directory / self.INFO_FILE, {"goal": self.goal})

    @classmethod
    def is_saved(cls, directory: str | Path) -> bool:
        return (Path(directory) / cls.INFO_FILE).is_file()

    @classmethod
    def load(cls, directory: str | Path) -> GoalPolicy:
        directory = Path(directory)
        info = read_json(directory / cls.INFO_FILE)
        if "goal" not in info:
            raise ValueError(f"{directory / cls.INFO_FILE}: missing field `goal`")
        return cls(checkpoint.load(directory / cls.STATE_FILE), info["goal"])


def train_goal_policy(offline: Transitions, config: GoalPolicyConfig, key: jax.Array,
                      action_low, action_high, chunk: int | None = None,
                      on_chunk: Callable[[int, dict], None] | None = None) -> GoalPolicy:
    """Relabel `offline`, then train TD3+BC `config.train_steps` steps, in jitted calls of `chunk`
    steps (default: all at once); `on_chunk(steps, stacked_metrics)` follows each call."""
    config.validate()
    relabel_key, init_key, train_key = jax.random.split(key, 3)
    seed = int(jax.random.randint(relabel_key, (), 0, 2**31 - 1))
    data = relabel_with_goals(offline, config.subtrajectory_length, config.num_subtrajectories,
                              goal_function(config.goal), seed)
    spec = dataclasses.replace(
        DataSpec.from_transitions(data),
        action_low=tuple(float(x) for x in np.broadcast_to(action_low, (data.act_dim,))),
        action_high=tuple(float(x) for x in np.broadcast_to(action_high, (data.act_dim,))))
    state = td3bc.init(init_key, spec, config.learner)
    arrays = ReplayBuffer.from_transitions(data).arrays()
    chunk = config.train_steps if chunk is None else chunk
    done, i = 0, 0
    while done < config.train_steps:
        n = min(chunk, config.train_steps - done)
        state, metrics = td3bc.train(state, arrays, n, jax.random.fold_in(train_key, i))
        done, i = done + n, i + 1
        if on_chunk is not None:
            on_chunk(n, metrics)
    return GoalPolicy(state, config.goal)
