"""The roundabout's records and figure: a tiny roundabout run keeps where its trajectories went and
every candidate's uncertainty after each epoch (under the model that scores the next epoch's
starts), and `activerl report` draws the paper's roundabout figure from the committed files."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.experiment.config import make_config
from activerl.experiment.run_dir import RunDir, run_path_for
from activerl.tasks import get_task
from activerl.tasks.roundabout import CANDIDATE_DRAWS
from activerl.tasks.roundabout_env import EGO_FEATURES, RING_POINTS, RING_RADII

# TD3+BC, not the family's CQL, and no offline training: what is tested is the records and the
# figure, and compiles take most of a tiny run's time.
TINY = dict(epochs=2, steps_per_epoch=60, offline_steps=0, learner_steps_per_epoch=10, model_fit_steps=0,
            model_refit_steps=10, eval_episodes=1, num_samples=150, train_chunk=10)
LEARNER = dict(hidden_dims=(16, 16), batch_size=16)
MODEL = dict(hidden=16, embed_dim=4, num_members=3, batch_size=16)
POOL = RING_POINTS * CANDIDATE_DRAWS


def tiny_roundabout(method: str):
    return make_config("roundabout", method, "td3bc", seed=0, protocol="cpu", learner_overrides=LEARNER,
                       model_overrides=MODEL, agent_overrides={"exploration.num_action_samples": 8}, **TINY)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from activerl.experiment.loop import run_experiment

    root = tmp_path_factory.mktemp("roundabout-runs")
    cfgs = {m: tiny_roundabout(m) for m in ("finetune", "active")}
    for cfg in cfgs.values():
        run_experiment(cfg, root)
    return root, {m: RunDir(run_path_for(root, cfg)) for m, cfg in cfgs.items()}


def test_the_positions_hook_gives_the_planar_position_where_a_task_has_one():
    obs = np.arange(3 * 42, dtype=np.float32).reshape(3, 42)
    np.testing.assert_array_equal(get_task("roundabout").positions(obs), obs[:, :2])
    maze = np.arange(12, dtype=np.float32).reshape(3, 4)
    np.testing.assert_array_equal(get_task("maze2d-medium-easy").positions(maze), maze[:, :2])
    assert get_task("hopper-medium-30").positions(np.zeros((3, 11))) is None
    assert get_task("maze2d-medium-easy").small_candidate_pool() is None


def test_a_roundabout_run_keeps_where_its_trajectories_went(runs):
    _, dirs = runs
    for run in dirs.values():
        t = run.load_trajectories()
        for epoch in (1, 2):
            full = run.load_collected(epoch)
            p = run.load_positions(epoch)
            starts = full.episode_starts()
            assert p.steps == len(full) == TINY["steps_per_epoch"] and p.starts.sum() == len(starts)
            np.testing.assert_array_equal(p.xy[p.starts], full.observations[starts, :2])
            mine = t["epoch"] == epoch
            ego = full.observations[starts, :EGO_FEATURES]  # not its neighbours: `start_features`
            np.testing.assert_array_equal(t["start_observation"][mine], ego)


def test_every_candidates_uncertainty_is_kept_under_the_model_that_scores_the_next_epochs_starts(runs):
    _, dirs = runs
    run = dirs["active"]
    kept = [run.load_candidate_uncertainty(e) for e in range(TINY["epochs"] + 1)]
    assert all(u.shape == (POOL,) and u.dtype == np.float32 and np.isfinite(u).all() for u in kept)
    assert run.load_candidate_uncertainty(TINY["epochs"] + 1) is None
    t = run.load_trajectories()
    for epoch in (1, 2):
        # an epoch's starts were scored by the model after the epoch before: each trajectory's
        # candidates' maximum is one of that record's values
        best = t["candidates_max_uncertainty"][t["epoch"] == epoch]
        assert np.isclose(best[:, None], kept[epoch - 1][None, :], rtol=1e-5).any(axis=1).all()
    assert not np.array_equal(kept[0], kept[1])  # the refit moved the model


def test_the_report_draws_the_roundabout_figure(runs):
    from activerl.report.build import build_report

    root, _ = runs
    report = build_report(root, root / "report").read_text()
    assert "### roundabout: where each method's collected trajectories went" in report
    assert "active's representation model, seed 0" in report
    assert (root / "report" / "roundabout-roundabout.png").stat().st_size > 10_000
    assert "Dataset evolution" not in report  # the maze figure is not drawn for the roundabout


def test_the_ring_points_lie_on_the_outer_lane_and_their_means_name_a_wrong_pool():
    from activerl.report.roundabout_plot import ring_point_means, ring_points_xy

    env = get_task("roundabout").make_env()
    xy = ring_points_xy(env.road.network)
    env.close()
    np.testing.assert_allclose(np.linalg.norm(xy, axis=1), RING_RADII[1], atol=1e-6)
    np.testing.assert_allclose(xy[0], [0.0, RING_RADII[1]], atol=1e-6)  # point 0: south (y points south)
    u = np.repeat(np.arange(RING_POINTS, dtype=np.float32), CANDIDATE_DRAWS)
    np.testing.assert_array_equal(ring_point_means(u, "run"), np.arange(RING_POINTS))
    with pytest.raises(ValueError, match=f"run: expect {POOL} candidate uncertainties"):
        ring_point_means(u[:10], "run")
