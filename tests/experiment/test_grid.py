"""Grid files: the trials a TOML grid makes, and errors that name the file and the key at fault."""

import pytest

from activerl.collect.config import NO_EARLY_STOP
from activerl.experiment.config import make_config
from activerl.experiment.grid import load_grid, parse_grid, select

GRID = """
runs_dir = "runs/x"
seeds = [0, 1]

[variants.y25k-noterm]
learner_steps_per_epoch = 25000
agent = { "termination.rule" = "horizon", "termination.max_trajectory_steps" = "none" }
learner_config = { critic_layer_norm = true, hidden_dims = [64, 64] }

[[trials]]
name = "main"
tasks = ["maze2d-medium-easy"]
methods = ["finetune", "active"]
variants = ["", "y25k-noterm"]

[[trials]]
name = "bc"
tasks = ["maze2d-medium-easy"]
learner = "bc"
methods = ["offline"]
seeds = [3]
"""


def test_trials_equal_make_config(tmp_path):
    path = tmp_path / "grid.toml"
    path.write_text(GRID)
    grid = load_grid(path)
    assert grid.runs_dir == "runs/x"
    labels = [t.label for t in grid.trials]
    assert len(labels) == 2 * 2 * 2 + 1 and len(set(labels)) == len(labels)
    by_label = {t.label: t.config for t in grid.trials}
    want = make_config("maze2d-medium-easy", "active", seed=1, variant="y25k-noterm",
                       learner_steps_per_epoch=25000, agent_overrides=dict(NO_EARLY_STOP),
                       learner_overrides={"critic_layer_norm": True, "hidden_dims": (64, 64)})
    assert by_label["maze2d-medium-easy td3bc-active+y25k-noterm seed 1"] == want
    assert want.agent.termination.max_trajectory_steps is None  # "none" is TOML's missing null
    finetune = make_config("maze2d-medium-easy", "finetune")
    assert by_label["maze2d-medium-easy td3bc-finetune seed 0"] == finetune
    assert by_label["maze2d-medium-easy bc-offline seed 3"].learner == "bc"
    assert [t.label for t in select(grid, blocks=["bc"])] == ["maze2d-medium-easy bc-offline seed 3"]
    assert len(select(grid, methods=["active"], seeds=[0])) == 2


@pytest.mark.parametrize("doc, message", [
    ({"trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["active"], "seeds": [0], "epoch": 3}]},
     "unknown key(s) ['epoch']"),
    ({"trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["active"]}]}, "missing `seeds`"),
    ({"seeds": [0], "trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["active"], "variants": ["y"]}]},
     "variant 'y' is not defined"),
    ({"seeds": [0], "trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["nonsense"]}]},
     "method nonsense"),
    ({"seeds": [0], "variants": {"v": {"seed": 3}},
      "trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["active"], "variants": ["v"]}]},
     "variants.v.seed is set by the trial block"),
    ({"seeds": [0], "trials": []}, "at least one [[trials]] block"),
    ({"seeds": [0], "trial": []}, "unknown key(s) ['trial']"),
])
def test_errors_name_the_key(doc, message):
    with pytest.raises(ValueError, match="grid.toml") as e:
        parse_grid(doc, "grid.toml")
    assert message in str(e.value)


def test_same_run_two_configs_is_an_error():
    block = {"tasks": ["maze2d-medium-easy"], "methods": ["active"], "variants": ["a"]}
    doc = {"seeds": [0], "variants": {"a": {"epochs": 3}},
           "trials": [{"name": "one", **block}, {"name": "two", **block, "protocol": "paper"}]}
    with pytest.raises(ValueError, match="also made by block 'one' with another config"):
        parse_grid(doc, "g.toml")


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("seeds = [0,\n")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_grid(bad)
    with pytest.raises(FileNotFoundError, match="no grid file"):
        load_grid(tmp_path / "missing.toml")


def test_the_presets_variant_can_be_overridden():
    doc = {"seeds": [0], "variants": {"": {"eval_episodes": 7}, "v": {"epochs": 3}},
           "trials": [{"tasks": ["maze2d-medium-easy"], "methods": ["active"], "variants": ["", "v"]}]}
    by_variant = {t.config.variant: t.config for t in parse_grid(doc).trials}
    assert by_variant[""].eval_episodes == 7
    assert by_variant["v"].eval_episodes == make_config("maze2d-medium-easy", "active").eval_episodes


def test_a_run_in_two_blocks_belongs_to_both_and_prefixes_pick_blocks():
    block = {"tasks": ["maze2d-medium-easy"], "methods": ["active"]}
    doc = {"seeds": [0], "trials": [{"name": "table-main", **block},
                                    {"name": "ablations", **block, "methods": ["active", "I+U"]}]}
    grid = parse_grid(doc, "g.toml")
    assert {t.label: t.blocks for t in grid.trials} == {
        "maze2d-medium-easy td3bc-active seed 0": ("table-main", "ablations"),
        "maze2d-medium-easy td3bc-I+U seed 0": ("ablations",)}
    assert [t.config.method for t in select(grid, blocks=["table"])] == ["active"]
    assert len(select(grid, blocks=["ablations"])) == 2
    with pytest.raises(ValueError, match="no block named 'tab'"):
        select(grid, blocks=["tab"])


@pytest.mark.parametrize("name", ["maze2d", "locomotion", "roundabout", "antmaze", "go1", "sweep_throughput"])
def test_every_committed_grid_builds_its_trials(name):
    """A preset or protocol change that breaks a table's grid shows here, not mid-sweep."""
    from pathlib import Path

    grid = load_grid(Path(__file__).parents[2] / "benchmarks" / "grids" / f"{name}.toml")
    assert grid.trials and len({t.label for t in grid.trials}) == len(grid.trials)
