"""End to end on a tiny maze: the loop runs, resumes exactly, and rejects bad configs early."""

import dataclasses
import json

import numpy as np
import pytest

from activerl.experiment.config import ExperimentConfig, make_config
from activerl.experiment.loop import run_experiment
from activerl.experiment.run_dir import RunDir, run_path, run_path_for, without_wall_clock
from activerl.progress import NullProgress

TINY = dict(epochs=2, steps_per_epoch=150, offline_steps=60, learner_steps_per_epoch=40, model_fit_steps=40,
            model_refit_steps=20, eval_episodes=2, num_samples=4000, train_chunk=20)
LEARNER = dict(hidden_dims=(32, 32), batch_size=32)
MODEL = dict(hidden=32, embed_dim=8, num_members=3, batch_size=32)


def tiny_config(method="active", **kw):
    return make_config("maze2d-medium-easy", method, "td3bc", seed=0, protocol="cpu",
                       learner_overrides=LEARNER, model_overrides=MODEL, **{**TINY, **kw})


comparable = without_wall_clock


@pytest.mark.parametrize("pool", [False, True])
def test_an_epochs_record_keeps_positions_and_candidates_only_where_the_task_has_them(tmp_path, pool):
    """write_epoch on the line task of tests/collect/fakes.py: no positions (`Task.positions` None),
    and its candidates' uncertainties, as the agent scores them, only where its rho-hat is small."""
    from activerl.collect import ActiveAgent, Collector
    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.experiment.loop import _Run, write_epoch
    from tests.collect.fakes import (
        LEARNER_STATE,
        MODEL_STATE,
        LineTask,
        agent_config,
        line_learner,
        line_model,
    )

    class SmallPoolLineTask(LineTask):
        def small_candidate_pool(self):
            return self.candidate_pool()

    task = SmallPoolLineTask() if pool else LineTask()
    saved = dict(save=lambda state, path: None)
    learner, model = dataclasses.replace(line_learner(), **saved), dataclasses.replace(line_model(), **saved)
    buffer = ReplayBuffer.from_transitions(task.offline_dataset(), extra_capacity=100)
    agent = ActiveAgent(agent_config(), learner, LEARNER_STATE, model, MODEL_STATE, buffer, seed=0)
    new, records = Collector(task, task.make_env(), agent).collect(30, first_episode_id=100)
    r = _Run(None, RunDir(tmp_path), tmp_path, task, learner, model, None, task.offline_dataset(), None)
    write_epoch(r, agent, {"epoch": 1, "env_steps": 30}, new, records, board=None)
    assert list(r.dir.load_trajectories()["length"]) == [rec.length for rec in records]
    with pytest.raises(FileNotFoundError, match="no collected positions for epoch 1"):
        r.dir.load_positions(1)
    kept = r.dir.load_candidate_uncertainty(1)
    if pool:  # the fake's state uncertainty is x itself
        np.testing.assert_array_equal(kept, task.candidate_pool().observations[:, 0])
    else:
        assert kept is None


class KillAt(NullProgress):
    """Raises when a phase whose description starts with `prefix` begins (a kill mid-epoch)."""

    def __init__(self, prefix):
        self.prefix = prefix

    def phase(self, description, total):
        if description.startswith(self.prefix):
            raise KeyboardInterrupt(description)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    root = tmp_path_factory.mktemp("straight")
    cfg = tiny_config()
    return cfg, root, run_experiment(cfg, root)


def test_metrics_budget_and_files(straight):
    cfg, root, metrics = straight
    assert [m["epoch"] for m in metrics] == [0, 1, 2]
    assert [m["env_steps"] for m in metrics] == [0, 150, 300]
    for m in metrics[1:]:
        assert np.isfinite(m["score_mean"]) and len(m["scores"]) == cfg.eval_episodes
        assert m["new_uncertainty_after_refit"] < m["new_uncertainty_before_refit"]
    run = RunDir(run_path(root, cfg.task, cfg.learner, cfg.method, cfg.seed))
    assert ExperimentConfig.from_dict(json.loads(run.config_path.read_text())) == cfg
    [start] = run.read_machines()  # one start; the offline learner was trained by this process
    assert start["start_epoch"] == 0 and start["machine"]["cpu"] == start["offline_learner_machine"]["cpu"]
    assert start["offline_train_s"] > 0  # the offline phase's time, though its cache is not committed
    for epoch in (1, 2):
        t = run.load_collected(epoch)
        assert len(t) == cfg.steps_per_epoch
        assert (t.terminals | t.timeouts)[-1]
        records = json.loads((run.collected_dir / f"epoch_{epoch:03d}.json").read_text())["trajectories"]
        assert sum(r["length"] for r in records) == cfg.steps_per_epoch
    assert (run.latest_checkpoint() / "buffer.npz").is_file()
    # only the reach start rule (method `restricted`) builds a goal policy and clusters
    assert not list((root / cfg.task / "_offline").glob("goal-*")) and "travel_fraction" not in metrics[1]


def test_resume_after_a_kill_mid_epoch_equals_an_uninterrupted_run(straight, tmp_path):
    cfg, _, expected = straight
    with pytest.raises(KeyboardInterrupt):
        run_experiment(cfg, tmp_path, progress=KillAt("epoch 2/2: refitting"))
    run = RunDir(run_path(tmp_path, cfg.task, cfg.learner, cfg.method, cfg.seed))
    assert [m["epoch"] for m in run.read_metrics()] == [0, 1]
    resumed = run_experiment(cfg, tmp_path, resume=True)
    assert comparable(resumed) == comparable(expected)
    assert [line["start_epoch"] for line in run.read_machines()] == [0, 1]  # the resume is recorded
    # no collected transition lost or duplicated: the buffer holds offline + exactly the budget
    from activerl.datasets.replay_buffer import ReplayBuffer

    buffer = ReplayBuffer.load(run.latest_checkpoint() / "buffer.npz")
    assert buffer.size == resumed[-1]["buffer_size"] == resumed[1]["buffer_size"] + cfg.steps_per_epoch


def test_existing_run_needs_resume_and_the_same_config(straight):
    cfg, root, _ = straight
    with pytest.raises(FileExistsError, match="--resume"):
        run_experiment(cfg, root)
    other = tiny_config(eval_episodes=3)
    with pytest.raises(ValueError, match="eval_episodes"):
        run_experiment(other, root, resume=True)


def test_a_run_directory_has_one_writer(straight):
    cfg, root, _ = straight
    from activerl.experiment.loop import RUN_LOCK
    from activerl.files import LockBusyError, file_lock

    with file_lock(run_path_for(root, cfg) / RUN_LOCK):  # as a live process writing it would
        with pytest.raises(LockBusyError, match="another process"):
            run_experiment(cfg, root, resume=True)
    assert run_experiment(cfg, root, resume=True) == straight[2]  # free again: finished, read back


def test_tensorboard_event_files(straight, tmp_path):
    cfg = tiny_config(epochs=1)
    run_experiment(cfg, tmp_path, tensorboard=True)
    board = run_path(tmp_path, cfg.task, cfg.learner, cfg.method, cfg.seed) / "tensorboard"
    assert any(p.name.startswith("events.out.tfevents") and p.stat().st_size > 0 for p in board.iterdir())


def test_offline_method_evaluates_the_shared_offline_policy(straight, tmp_path):
    cfg, root, metrics = straight
    offline = run_experiment(tiny_config("offline"), root)  # reuses the cached offline phase
    assert len(offline) == 1 and comparable(offline)[0] == comparable(metrics)[0]


def test_a_variant_has_its_own_directory_and_shares_the_offline_phase(straight):
    cfg, root, metrics = straight
    variant = tiny_config("offline", variant="online0.5", learner_online_fraction=0.5)
    assert variant.run_name == "td3bc-offline+online0.5"
    lines = run_experiment(variant, root)
    run = RunDir(run_path(root, cfg.task, cfg.learner, "offline", cfg.seed, variant="online0.5"))
    assert run.root.parent.name == "td3bc-offline+online0.5" and run.metrics_path.is_file()
    assert comparable(lines)[0] == comparable(metrics)[0]  # no second offline phase


def test_every_metric_shares_the_offline_model_and_scores_with_its_own(straight):
    from activerl.experiment.loop import _spec_for, offline_phase
    from activerl.tasks import get_task
    from activerl.uncertainty import get_uncertainty_model

    cfg, root, _ = straight
    var = tiny_config("active-var")
    assert var.model_config.metric == "var" and var.offline_key("model") == cfg.offline_key("model")
    smaller = dataclasses.replace(cfg, model_config=dataclasses.replace(cfg.model_config, embed_dim=4))
    assert smaller.offline_key("model") != cfg.offline_key("model")  # the fit's own fields still count
    cached = sorted((root / cfg.task / "_offline").iterdir())
    task = get_task(var.task, num_samples=var.num_samples, seed=var.dataset_seed)
    offline = task.offline_dataset()
    _, _, model_state, _ = offline_phase(var, task, offline, _spec_for(task, offline), root, NullProgress())
    assert sorted((root / cfg.task / "_offline").iterdir()) == cached  # nothing fitted again
    assert model_state.config == var.model_config
    model, obs = get_uncertainty_model(var.model), np.asarray(offline.observations[:64])
    as_max = model.state_uncertainty(model_state.replace(config=cfg.model_config), obs)
    assert not np.allclose(model.state_uncertainty(model_state, obs), as_max)


@pytest.mark.parametrize("bad, match", [
    (dict(method="telepathy"), "unknown method"),
    (dict(variant="../escape"), "variant"),
    (dict(variant="a b"), "variant"),
    (dict(steps_per_epoch=0), "steps_per_epoch"),
    (dict(epochs=-1), "epochs"),
])
def test_bad_configs_fail_before_any_work(bad, match):
    method = bad.pop("method", "active")
    with pytest.raises(ValueError, match=match):
        tiny_config(method, **bad)


def test_epsilon_outside_unit_interval_is_rejected():
    with pytest.raises(ValueError, match="epsilon"):
        make_config("maze2d-medium-easy", "active", agent_overrides={"exploration.epsilon": 1.2}, **TINY)


def test_sweep_skips_finished_runs_and_respects_its_time_budget(straight, tmp_path):
    from activerl.experiment.sweep import is_complete, run_sweep

    cfg, root, _ = straight
    assert is_complete(root, cfg)
    assert not is_complete(tmp_path, cfg)
    lines = []
    assert run_sweep([cfg], root, log=lines.append) == 0
    assert run_sweep([cfg], root, dry_run=True, log=lines.append) == 0 and lines[-1].startswith("done")
    assert run_sweep([cfg], tmp_path, time_budget_min=-1, log=lines.append) == 0
    assert "time budget" in lines[-1] and not any(tmp_path.iterdir())


def test_a_run_under_a_second_name_is_not_run_again(straight, tmp_path):
    import shutil

    from activerl.collect.config import NO_EARLY_STOP
    from activerl.experiment.sweep import find_same_run, is_complete, run_sweep
    from activerl.report.runs import find_runs

    cfg, shared_root, metrics = straight
    root = shutil.copytree(shared_root, tmp_path / "runs")
    # Which configs make the same run: the names do not count, every behaviour field does.
    assert tiny_config("active-max").behaviour_key() == cfg.behaviour_key()
    assert tiny_config("I+P", agent_overrides=NO_EARLY_STOP).behaviour_key() \
        == tiny_config("finetune").behaviour_key()
    assert tiny_config("I+P").behaviour_key() != tiny_config("finetune").behaviour_key()
    assert tiny_config("active", epochs=3).behaviour_key() != cfg.behaviour_key()
    assert tiny_config("active-min").behaviour_key() != cfg.behaviour_key()
    # D+U starts at a random candidate: neither A+U's most uncertain one nor I+U's reset from rho
    assert tiny_config("D+U").agent.start.rule == "random"
    assert len({tiny_config(m).behaviour_key() for m in ("D+U", "A+U", "I+U")}) == 3

    alias = tiny_config("active-max")
    assert not is_complete(root, alias) and find_same_run(root, alias) == run_path_for(root, cfg)
    lines = []
    assert run_sweep([alias], root, dry_run=True, log=lines.append) == 0 and lines[-1].startswith("same")
    assert not run_path_for(root, alias).exists()  # a dry run writes nothing
    assert run_sweep([alias], root, log=lines.append) == 0  # nothing trained
    assert is_complete(root, alias) and not (run_path_for(root, alias) / "metrics.jsonl").exists()
    [record] = [r for r in find_runs(root) if r.method == "active-max"]
    assert record.metrics == tuple(metrics) and record.path == run_path_for(root, cfg)
    assert find_same_run(root, tiny_config("active-min")) is None


def test_a_cached_offline_phase_refuses_other_data_under_the_same_key(straight):
    """The _offline/ key is the config's alone: a dataset made again (same id, other rows) must not
    silently reuse the learner and model trained on the old rows."""
    from activerl.experiment.loop import _spec_for, offline_phase
    from activerl.tasks import get_task

    cfg, root, _ = straight
    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    offline = task.offline_dataset()
    offline_phase(cfg, task, offline, _spec_for(task, offline), root, NullProgress())  # same data: loads
    changed = dataclasses.replace(offline, rewards=offline.rewards + 1.0)
    with pytest.raises(ValueError, match=r"learner-td3bc-.*trained on other data.*delete"):
        offline_phase(cfg, task, changed, _spec_for(task, changed), root, NullProgress())


def test_bppo_fine_tuning_variants_share_one_offline_bc_phase(tmp_path):
    """BPPO's offline phase is BC alone while offline_steps <= bc_steps: configs that differ only in
    PPO fields share its cache entry, and the loaded state carries the run's own config."""
    from activerl.experiment.loop import _spec_for, offline_phase
    from activerl.tasks import get_task

    def bppo_config(**ppo):
        return make_config("maze2d-medium-easy", "finetune", "bppo", seed=0, protocol="cpu",
                           learner_overrides={**LEARNER, "bc_steps": 1000, **ppo}, model_overrides=MODEL,
                           **TINY)

    first, second = bppo_config(), bppo_config(k_steps=7, restart_decay=True, clip_ratio=0.1)
    assert first.offline_key("learner") == second.offline_key("learner")
    assert bppo_config(actor_lr=3e-4).offline_key("learner") != first.offline_key("learner")  # BC reads it
    longer = dataclasses.replace(first, offline_steps=2000)  # past bc_steps: PPO ran offline too
    assert (dataclasses.replace(second, offline_steps=2000).offline_key("learner")
            != longer.offline_key("learner"))
    task = get_task(first.task, num_samples=first.num_samples, seed=first.dataset_seed)
    offline = task.offline_dataset()
    spec = _spec_for(task, offline)
    state1, eval1, _, _ = offline_phase(first, task, offline, spec, tmp_path, NullProgress())
    state2, eval2, _, _ = offline_phase(second, task, offline, spec, tmp_path, NullProgress())
    assert len(list((tmp_path / first.task / "_offline").glob("learner-*[!k]"))) == 1  # trained once
    assert eval1["scores"] == eval2["scores"]  # the one BC policy
    assert state1.config == first.learner_config and state2.config == second.learner_config


def test_every_learner_field_keys_the_offline_phase():
    # The cached offline state carries its config: a run with another fine-tuning setting must not
    # share it, or it would fine-tune with the cached setting.
    base = make_config("maze2d-medium-easy", "finetune")
    no_decay = make_config("maze2d-medium-easy", "finetune", learner_overrides={"finetune_alpha_factor": 1.0})
    other_alpha = make_config("maze2d-medium-easy", "finetune", learner_overrides={"alpha": 3.0})
    assert no_decay.offline_key("learner") != base.offline_key("learner")
    assert other_alpha.offline_key("learner") != base.offline_key("learner")
    assert base.offline_key("learner") == "f526bc6272"  # the key the committed runs were cached under
