"""The goal-relabelled dataset and the goal-conditioned travel policy ("reach" start rule)."""

import numpy as np
import pytest

from activerl.collect.goal_policy import (
    GoalPolicy,
    GoalPolicyConfig,
    goal_function,
    relabel_with_goals,
    train_goal_policy,
    window_starts,
)
from activerl.datasets.transitions import Transitions
from activerl.learners.td3bc import TD3BCConfig


def stream(lengths, cut_at=()):
    """Episodes of the given lengths; obs = [episode, t, x]. `cut_at` rows get a time-out flag
    without an episode-id change (a pruned episode's cut)."""
    ep = np.concatenate([np.full(n, i) for i, n in enumerate(lengths)])
    t = np.concatenate([np.arange(n) for n in lengths])
    rng = np.random.default_rng(0)
    obs = np.stack([ep, t, rng.normal(size=len(ep))], 1).astype(np.float32)
    nxt = np.stack([ep, t + 1, rng.normal(size=len(ep))], 1).astype(np.float32)
    nxt[:-1, 2] = np.where(ep[1:] == ep[:-1], obs[1:, 2], nxt[:-1, 2])  # continuity inside episodes
    timeouts = np.zeros(len(ep), bool)
    timeouts[np.cumsum(lengths) - 1] = True
    timeouts[list(cut_at)] = True
    n = len(ep)
    return Transitions(obs, rng.uniform(-1, 1, (n, 2)).astype(np.float32), np.zeros(n, np.float32), nxt,
                       np.zeros(n, bool), timeouts, ep.astype(np.int64))


def test_windows_never_cross_an_episode_or_a_cut():
    t = stream([10, 30, 40], cut_at=[10 + 14])  # episode 1 is cut after its 15th transition
    starts = window_starts(t, 16)
    # segments: [0, 10) too short, [10, 25) too short, [25, 40) too short, [40, 80) fits 25 windows
    assert np.array_equal(starts, np.arange(40, 80 - 16 + 1))
    assert np.array_equal(window_starts(t, 15), np.concatenate([[10, 25], np.arange(40, 66)]))


def test_relabelled_goals_rewards_and_layout():
    t = stream([50, 7, 64, 33])
    L, num = 8, 300
    r = relabel_with_goals(t, L, num, goal_function("state"), seed=3)
    assert len(r) == L * num and r.obs_dim == 2 * t.obs_dim
    obs, goal = r.observations[:, :3].reshape(num, L, 3), r.observations[:, 3:].reshape(num, L, 3)
    nxt = r.next_observations[:, :3].reshape(num, L, 3)
    # one episode per window, consecutive steps, the next state of a row is the next row's state
    assert np.all(obs[:, :, 0] == obs[:, :1, 0])
    assert np.all(np.diff(obs[:, :, 1], axis=1) == 1)
    assert np.array_equal(nxt[:, :-1], obs[:, 1:])
    # the goal is the window's last state, the same on every row (also in next_observations)
    assert np.array_equal(goal, np.broadcast_to(nxt[:, -1:], goal.shape))
    assert np.array_equal(r.next_observations[:, 3:], r.observations[:, 3:])
    # reward 1 and terminal exactly at the goal step, nothing else
    last = np.tile(np.arange(L) == L - 1, num)
    assert np.array_equal(r.rewards, last.astype(np.float32)) and np.array_equal(r.terminals, last)
    assert not r.timeouts.any()
    assert np.array_equal(r.episode_ids, np.repeat(np.arange(num), L))
    # actions are the dataset's actions of those rows
    rows = (obs[:, :, 0].astype(int), obs[:, :, 1].astype(int))
    starts = np.concatenate([[0], np.cumsum([50, 7, 64, 33])])[:-1]
    assert np.array_equal(r.actions.reshape(num, L, 2), t.actions[starts[rows[0]] + rows[1]])
    assert 1 not in set(obs[:, 0, 0].astype(int))  # episode 1 (7 transitions) is shorter than L


def test_relabelling_is_seeded_and_the_goal_function_is_a_parameter():
    t = stream([40, 40])
    a, b = (relabel_with_goals(t, 5, 50, goal_function("state"), seed=1) for _ in range(2))
    c = relabel_with_goals(t, 5, 50, goal_function("state"), seed=2)
    assert np.array_equal(a.observations, b.observations)
    assert not np.array_equal(a.observations, c.observations)
    xy = relabel_with_goals(t, 5, 50, goal_function("xy"), seed=1)
    assert xy.obs_dim == 3 + 2
    assert np.array_equal(xy.observations[:, 3:], a.observations[:, 3:5])


def test_bad_relabel_inputs_are_named():
    with pytest.raises(ValueError, match="subtrajectory_length"):
        relabel_with_goals(stream([5, 6]), 10, 3, goal_function("state"), seed=0)
    with pytest.raises(ValueError, match="unknown goal function 'polar'"):
        GoalPolicyConfig(goal="polar").validate()
    with pytest.raises(ValueError, match="subtrajectory_length"):
        GoalPolicyConfig(subtrajectory_length=0).validate()


def test_goal_policy_acts_within_bounds_and_reloads(tmp_path):
    t = stream([60] * 20)
    cfg = GoalPolicyConfig(goal="xy", subtrajectory_length=8, num_subtrajectories=200, train_steps=50,
                           learner=TD3BCConfig(hidden_dims=(32, 32), batch_size=32))
    import jax

    policy = train_goal_policy(t, cfg, jax.random.PRNGKey(0), action_low=-0.5, action_high=0.5, chunk=25)
    obs, target = t.observations[3], t.observations[40]
    a = policy.action(obs, target)
    assert a.shape == (2,) and np.all(np.abs(a) <= 0.5) and np.all(np.isfinite(a))
    assert policy.goal_of(target).shape == (2,)
    policy.save(tmp_path / "goal")
    assert GoalPolicy.is_saved(tmp_path / "goal")
    again = GoalPolicy.load(tmp_path / "goal")
    assert again.goal == "xy" and np.array_equal(again.action(obs, target), a)
