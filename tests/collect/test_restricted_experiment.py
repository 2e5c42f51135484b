"""End to end on a tiny maze: the `restricted` method (reach start) builds its goal policy and
clusters once, caches them, and still spends exactly the budget."""

import json

import numpy as np
import pytest

from activerl.experiment import loop
from activerl.experiment.run_dir import RunDir, run_path_for
from activerl.progress import NullProgress
from tests.experiment.test_loop import tiny_config


@pytest.fixture(scope="module")
def restricted(tmp_path_factory):
    root = tmp_path_factory.mktemp("restricted")
    # a short travel cap, so the tiny budget also reaches the exploration phase
    cfg = tiny_config("restricted", agent_overrides={"start.reach_max_steps": 30})
    return cfg, root, loop.run_experiment(cfg, root)


def test_restricted_run_spends_the_budget_with_travel(restricted):
    cfg, root, metrics = restricted
    assert cfg.agent.start.rule == "reach" and cfg.agent.start.reach_max_steps == 30
    assert [m["env_steps"] for m in metrics] == [0, 150, 300]
    run = RunDir(run_path_for(root, cfg))
    travelled = 0
    for epoch in (1, 2):
        t = run.load_collected(epoch)
        records = json.loads((run.collected_dir / f"epoch_{epoch:03d}.json").read_text())["trajectories"]
        assert len(t) == sum(r["length"] for r in records) == cfg.steps_per_epoch
        for r in records:
            assert 0 <= r["travel_steps"] <= 30 and r["travel_target"] is not None
            assert r["travel_cluster"] is not None and r["travel_reached"] in (True, False)
        travelled += sum(r["travel_steps"] for r in records)
        assert metrics[epoch]["travel_fraction"] == pytest.approx(
            sum(r["travel_steps"] for r in records) / cfg.steps_per_epoch)
        starts = t.episode_starts()
        started = [r["start_observation"][:2] for r in records]
        assert np.allclose(t.observations[starts, :2], started, atol=1e-6)
    assert travelled > 0


def test_goal_policy_and_clusters_are_cached_and_reused(restricted, monkeypatch):
    cfg, root, _ = restricted
    offline_dir = root / cfg.task / "_offline"
    assert len(list(offline_dir.glob("goal-td3bc-*/goal_policy.json"))) == 1
    assert len(list(offline_dir.glob("clusters-louvain-*/clusters.npz"))) == 1
    goal_cfg, _ = loop.reach_configs(cfg, loop.get_task(cfg.task, num_samples=cfg.num_samples))
    assert goal_cfg.goal == "xy" and goal_cfg.train_steps == cfg.offline_steps
    assert goal_cfg.learner.hidden_dims == cfg.learner_config.hidden_dims

    def rebuilt(*args, **kwargs):
        raise AssertionError("the cached artefact was rebuilt")

    monkeypatch.setattr(loop, "train_goal_policy", rebuilt)
    monkeypatch.setattr(loop, "cluster_states", rebuilt)
    task = loop.get_task(cfg.task, num_samples=cfg.num_samples)
    offline = task.offline_dataset()
    goal_policy, clusters = loop.reach_phase(cfg, task, offline, loop._spec_for(task, offline), root,
                                             NullProgress())
    assert clusters.num_clusters >= 2 and len(clusters.labels) == min(len(offline), 20_000)
    action = goal_policy.action(offline.observations[0], offline.observations[100])
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)
