"""Committed runs' config.json files (schema 1: a flat agent) load through the versioned reader,
keep their cache and behaviour keys, and a schema-2 config round-trips."""

import json
from pathlib import Path

import pytest

from activerl.experiment.config import SCHEMA_VERSION, ExperimentConfig, make_config

RUNS = Path(__file__).resolve().parents[2] / "benchmarks" / "runs"
# (run, behaviour key, offline learner key, offline model key), computed by the code before the
# agent became a tree: resume, `same_as` and the offline cache rely on these staying put.
PINNED = [
    ("maze2d/maze2d-large-hard/td3bc-active+y25k-untilreward/seed0", "6bab2c90e4", "06cb1dc110",
     "9f651cf7d7"),
    ("locomotion/hopper-medium-30/td3bc-finetune+ln/seed0", "1198834127", "97e70f8559", "7ae0b58dec"),
    ("maze2d/maze2d-medium-easy/td3bc-restricted+y25k-noterm-gated/seed0", "fa7ab838f4", "f526bc6272",
     "0caf5259df"),
]


def committed_configs():
    return sorted(p for p in RUNS.rglob("config.json") if "task" in json.loads(p.read_text()))


@pytest.mark.parametrize("run, behaviour, learner, model", PINNED)
def test_committed_schema1_configs_keep_their_keys(run, behaviour, learner, model):
    d = json.loads((RUNS / run / "config.json").read_text())
    assert "schema_version" not in d  # written before the tree
    cfg = ExperimentConfig.from_dict(d)
    keys = (cfg.behaviour_key(), cfg.offline_key("learner"), cfg.offline_key("model"))
    assert keys == (behaviour, learner, model)


def test_every_committed_config_loads_and_round_trips():
    paths = committed_configs()
    assert len(paths) > 100
    for path in paths:
        cfg = ExperimentConfig.from_dict(json.loads(path.read_text()), source=str(path))
        again = ExperimentConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
        assert again == cfg and again.behaviour_key() == cfg.behaviour_key(), path


def test_reward_stop_extension_reads_the_schema1_termination_names():
    d = json.loads((RUNS / PINNED[0][0] / "config.json").read_text())
    assert d["agent"]["termination"] == "uncertainty-until-reward"
    agent = ExperimentConfig.from_dict(d).agent
    assert agent.termination.rule == "uncertainty" and agent.extensions.reward_stop == "not-after-reward"
    assert agent.legacy_dict()["termination"] == "uncertainty-until-reward"


def test_schema_errors_name_the_source_and_the_field():
    d = make_config("maze2d-medium-easy", "active").to_dict()
    assert d["schema_version"] == SCHEMA_VERSION
    with pytest.raises(ValueError, match="run.json: unknown `schema_version` 9"):
        ExperimentConfig.from_dict({**d, "schema_version": 9}, source="run.json")
    with pytest.raises(ValueError, match=r"run.json: unknown field\(s\) \['colour'\]"):
        ExperimentConfig.from_dict({**d, "colour": "red"}, source="run.json")
    bad_agent = {**d, "agent": {**d["agent"], "exploration": {**d["agent"]["exploration"], "epsilon": 3.0}}}
    with pytest.raises(ValueError, match="run.json: Expect `ExplorationConfig.epsilon` in"):
        ExperimentConfig.from_dict(bad_agent, source="run.json")


def test_a_family_preset_sets_its_learners_fields_under_the_method_and_the_user(monkeypatch):
    import dataclasses
    import types

    from activerl.experiment import presets

    maze = presets.FAMILY_PRESETS["maze2d"]
    tuned = dataclasses.replace(maze, learner_config=types.MappingProxyType({"alpha": 1.5, "tau": 0.01}))
    monkeypatch.setitem(presets.FAMILY_PRESETS, "maze2d", tuned)
    cfg = make_config("maze2d-medium-easy", "active", learner_overrides={"tau": 0.02})
    assert (cfg.learner_config.alpha, cfg.learner_config.tau) == (1.5, 0.02)  # the user's wins
    other = make_config("maze2d-medium-easy", "active", learner="iql")  # not the family's learner
    assert other.learner_config.tau == type(other.learner_config)().tau


def test_the_roundabout_runs_iql_at_its_sparse_reward_settings_with_the_policys_own_samples():
    cfg = make_config("roundabout", "active")
    assert cfg.learner == "iql" and cfg.epochs == 8
    lc = cfg.learner_config
    assert (lc.expectile, lc.temperature, lc.hidden_dims, lc.reward_shift) == (0.9, 10.0, (128, 128), 0.0)
    assert cfg.agent.exploration.noise_scale == 0.0  # a stochastic actor explores with its samples


def test_the_go1_family_runs_bppo_with_its_samples_and_a_512_wide_ensemble():
    cfg = make_config("go1-hard", "active")
    assert cfg.learner == "bppo" and cfg.epochs == 8 and cfg.model_config.hidden == 512
    assert (cfg.agent.exploration.epsilon, cfg.agent.exploration.noise_scale) == (0.3, 0.0)
    assert cfg.learner_steps_per_epoch == 5000  # the cpu protocol's Y
