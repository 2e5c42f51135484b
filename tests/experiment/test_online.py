"""The zero-dataset variant (`online-td3`, `online-active`): presets of the same loop that start
from an empty buffer, a random-init policy and an untrained model."""

import json

import numpy as np
import pytest

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.experiment.config import ExperimentConfig, make_config
from activerl.experiment.loop import run_experiment
from activerl.experiment.run_dir import RunDir, run_path
from activerl.learners.protocol import get_learner

from .test_loop import LEARNER, MODEL, KillAt, comparable

TINY = dict(epochs=2, steps_per_epoch=150, learner_steps_per_epoch=40, model_refit_steps=20, eval_episodes=2,
            num_samples=4000, train_chunk=20)


def online_config(method, **kw):
    return make_config("maze2d-medium-easy", method, "td3bc", seed=0, protocol="online",
                       learner_overrides=LEARNER, model_overrides=MODEL, **{**TINY, **kw})


@pytest.fixture(scope="module", params=["online-active", "online-td3"])
def online_run(request, tmp_path_factory):
    root = tmp_path_factory.mktemp(request.param)
    cfg = online_config(request.param)
    return cfg, root, run_experiment(cfg, root)


def test_presets_are_td3_without_offline_statistics_and_keep_the_update_ratio():
    for method, ratio in (("online-td3", 1), ("online-active", 5)):
        cfg = make_config("maze2d-medium-easy", method, protocol="online")
        assert cfg.offline_steps == cfg.model_fit_steps == 0
        assert cfg.learner_config.bc_weight == 0.0 and cfg.learner_config.normalize_obs is False
        assert cfg.learner_steps_per_epoch == ratio * cfg.steps_per_epoch == ratio * 1000
        assert cfg.epochs * cfg.steps_per_epoch == 300_000  # the paper's budget
        assert cfg.update_every == 50  # trains while collecting, as the paper's loop does
        assert make_config("maze2d-medium-easy", method, protocol="online",
                           steps_per_epoch=200).learner_steps_per_epoch == ratio * 200
    td3 = make_config("maze2d-medium-easy", "online-td3", protocol="online").agent
    assert (td3.start.rule, td3.exploration.rule, td3.termination.rule) == ("rho", "policy", "horizon")
    assert td3.termination.max_trajectory_steps is None
    active = make_config("maze2d-medium-easy", "online-active", protocol="online").agent
    assert (active.start.rule, active.exploration.rule, active.termination.rule) == \
        ("active", "uncertainty", "uncertainty")


def test_starts_from_scratch_and_spends_the_budget_exactly(online_run):
    cfg, root, metrics = online_run
    assert [m["epoch"] for m in metrics] == [0, 1, 2]
    assert [m["env_steps"] for m in metrics] == [0, 150, 300]
    # epoch 0 is the untrained policy: nothing was trained or cached offline
    assert metrics[0]["learner_metrics"] == {} and np.isfinite(metrics[0]["score_mean"])
    assert not (root / cfg.task / "_offline").exists()
    run = RunDir(run_path(root, cfg.task, cfg.learner, cfg.method, cfg.seed))
    assert ExperimentConfig.from_dict(json.loads(run.config_path.read_text())) == cfg
    # the buffer holds only collected data, and the learner only the epochs' updates (no fine-tuning)
    checkpoint = run.latest_checkpoint()
    buffer = ReplayBuffer.load(checkpoint / "buffer.npz")
    assert buffer.size == metrics[-1]["env_steps"] == metrics[-1]["buffer_size"]
    assert metrics[1]["buffer_size"] == cfg.steps_per_epoch
    collected = [run.load_collected(e) for e in (1, 2)]
    assert np.array_equal(buffer.observations[: buffer.size],
                          np.concatenate([t.observations for t in collected]))
    state = get_learner(cfg.learner).load(checkpoint / "learner.msgpack")
    # the updates ran while collecting (every 50 steps), Y of them an epoch
    assert int(state.step) == cfg.epochs * cfg.learner_steps_per_epoch and int(state.finetune_steps) == 0
    assert all(m["learner_metrics"] for m in metrics[1:])
    dim = state.spec.obs_dim
    assert state.spec.obs_mean == (0.0,) * dim and state.spec.obs_std == (1.0,) * dim  # identity stats
    for epoch in (1, 2):
        records = json.loads((run.collected_dir / f"epoch_{epoch:03d}.json").read_text())["trajectories"]
        assert sum(r["length"] for r in records) == cfg.steps_per_epoch == len(collected[epoch - 1])
    first = json.loads((run.collected_dir / "epoch_001.json").read_text())["trajectories"]
    # nothing is known before the first collection: no uncertainty stop in epoch 1
    assert metrics[1]["threshold"] is None  # -inf, written as null
    assert "known" not in metrics[1]["stop_reasons"] and all(r["stop_reason"] != "known" for r in first)
    if cfg.method == "online-td3":  # rho resets, full-horizon episodes
        assert all(r["candidates_max_uncertainty"] is None for r in first)
        assert set(metrics[1]["stop_reasons"]) | set(metrics[2]["stop_reasons"]) <= {"horizon", "terminal",
                                                                                      "budget"}
    else:  # active starts among the task's candidate states
        assert all(r["candidates_max_uncertainty"] is not None for r in first)
        assert np.isfinite(metrics[2]["threshold"])


def test_resume_without_offline_data_equals_an_uninterrupted_run(online_run, tmp_path):
    cfg, _, expected = online_run
    if cfg.method != "online-active":
        pytest.skip("one from-scratch method is enough")
    with pytest.raises(KeyboardInterrupt):
        run_experiment(cfg, tmp_path, progress=KillAt("epoch 2/2: refitting"))
    assert comparable(run_experiment(cfg, tmp_path, resume=True)) == comparable(expected)


@pytest.mark.parametrize("method, kw, match", [
    ("online-td3", dict(protocol="cpu"), "offline_steps"),
    ("online-active", dict(model_fit_steps=10), "model_fit_steps"),
    ("online-active", dict(learner_steps_per_epoch=0), "learner_steps_per_epoch"),
    ("online-active", dict(learner_overrides={**LEARNER, "normalize_obs": True}), "normalize_obs"),
    ("online-active", dict(agent_overrides={"start.rule": "reach"}), "agent.start.rule"),
    ("online-td3", dict(learner="iql", learner_overrides={}), "learner"),
])
def test_configs_that_make_no_sense_are_rejected(method, kw, match):
    args = dict(task="maze2d-medium-easy", method=method, learner="td3bc", seed=0, protocol="online",
                learner_overrides=LEARNER, model_overrides=MODEL, **TINY)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        make_config(**args)


def test_offline_keys_of_existing_configs_are_unchanged():
    """Keys computed before `TD3BCConfig.bc_weight` and `critic_layer_norm` existed: cached
    offline phases stay found."""
    from activerl.experiment.loop import reach_configs
    from activerl.tasks import get_task

    cfg = make_config("maze2d-medium-easy", "active", "td3bc", seed=0, protocol="cpu")
    assert (cfg.offline_key("learner"), cfg.offline_key("model")) == ("f526bc6272", "0caf5259df")
    goal, clusters = reach_configs(cfg, get_task(cfg.task))
    assert (cfg.artefact_key(goal), cfg.artefact_key(clusters)) == ("746d1bd406", "8414ec069e")
    # a config.json written before the field existed loads with the default and the same key
    old = cfg.to_dict()
    del old["learner_config"]["params"]["bc_weight"]
    del old["learner_config"]["params"]["critic_layer_norm"]
    assert ExperimentConfig.from_dict(old) == cfg
    for change in ({"bc_weight": 0.5}, {"critic_layer_norm": True}):
        other = make_config("maze2d-medium-easy", "active", "td3bc", seed=0, protocol="cpu",
                            learner_overrides=change)
        assert other.offline_key("learner") != cfg.offline_key("learner")
