"""Evaluation episodes: returns as before, and each episode's goal outcome where the env has one."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from activerl.experiment.evaluation import Episodes, evaluate, evaluate_episodes
from activerl.tasks.registry import get_task


@dataclasses.dataclass(frozen=True)
class ConstantPolicy:
    """A learner stand-in whose deterministic action is `action` everywhere."""

    action: tuple

    def act(self, state, obs, key, deterministic):
        return jnp.broadcast_to(jnp.asarray(self.action, jnp.float32), (obs.shape[0], len(self.action)))


def test_pushing_into_the_goal_corner_reaches_the_goal_but_ends_outside_the_radius():
    # maze2d-medium's goal cell is the maze's bottom-right corner, centre (2.5, -2.5). Pushing
    # (+1, -1) from the cells above it slides along the wall through the goal radius into the
    # cell's corner (2.9, -2.9), 0.57 from the goal: the trap behind our collapsed epochs.
    task = get_task("maze2d-medium", num_samples=1000)
    episodes = evaluate_episodes(task, ConstantPolicy((1.0, -1.0)), None, n_episodes=30, seed=0)
    assert episodes.reached_goal.any() and not episodes.ended_at_goal.any()
    np.testing.assert_array_equal(episodes.reached_goal, episodes.returns > 0)
    summary = episodes.outcome_summary()
    assert summary["goal_ended_fraction"] == 0.0
    assert summary["goal_reached_fraction"] == episodes.reached_goal.mean() > 0
    returns = evaluate(task, ConstantPolicy((1.0, -1.0)), None, 30, seed=0)
    np.testing.assert_array_equal(returns, episodes.returns)


def test_no_goal_outcome_without_a_success_signal():
    assert Episodes(np.zeros(3), None, None).outcome_summary() == {}


def test_go1_evaluations_record_falls_and_distance_from_the_last_step():
    from activerl.tasks.go1_env import ACTION_BOUND, NU

    task = get_task("go1-hard")
    assert task.episode_fields == ("fell", "distance")
    standing = evaluate_episodes(task, ConstantPolicy((0.0,) * NU), None, n_episodes=2, seed=0)
    collapsing = evaluate_episodes(task, ConstantPolicy((ACTION_BOUND,) * NU), None, n_episodes=2, seed=0)
    # the home pose stands the 20 s out where it spawned; every joint at its bound folds the legs
    stood, folded = standing.outcome_summary(), collapsing.outcome_summary()
    assert stood["eval_fell"] == 0.0 and stood["eval_distance"] < 0.1
    assert folded["eval_fell"] == 1.0 and (collapsing.returns < standing.returns).all()
    assert set(collapsing.last_info) == {"fell", "distance"}
    assert np.isfinite(collapsing.last_info["distance"]).all()
