import pytest

from activerl.cli import main


def test_unknown_command_lists_the_known_ones(capsys):
    assert main(["fly"]) == 2
    err = capsys.readouterr().err
    assert "unknown command" in err and all(c in err for c in ("data", "run", "report", "demo"))


def test_run_rejects_bad_settings_before_any_work(capsys, tmp_path):
    assert main(["run", "--task", "maze2d-medium-easy", "--method", "telepathy", "--runs-dir",
                 str(tmp_path), "--no-progress"]) == 2
    assert "unknown method 'telepathy'" in capsys.readouterr().err
    assert main(["run", "--task", "maze2d-medium-easy", "--epsilon", "2", "--runs-dir", str(tmp_path)]) == 2
    assert "epsilon" in capsys.readouterr().err
    assert main(["run", "--task", "maze2d-medium-easy", "--termination", "never",
                 "--runs-dir", str(tmp_path)]) == 2
    assert "unknown termination 'never'" in capsys.readouterr().err
    assert main(["run", "--task", "maze2d-medium-easy", "--method", "finetune", "--start-at-rest", "True",
                 "--runs-dir", str(tmp_path)]) == 2
    assert "start_at_rest" in capsys.readouterr().err
    assert main(["run", "--task", "maze2d-nowhere", "--runs-dir", str(tmp_path)]) == 2
    assert "unknown task" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_report_on_an_empty_directory_is_a_clear_error(capsys, tmp_path):
    assert main(["report", str(tmp_path)]) == 2
    assert "no run directories" in capsys.readouterr().err


def test_help_lists_commands(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for name in ("data", "run", "report", "demo"):
        assert name in out


@pytest.mark.parametrize("command", ["run", "report", "demo"])
def test_command_help(command):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0


def test_run_passes_the_termination_rule_to_the_agent():
    from activerl.cli.run import RunArgs, configs_from_args

    (config,) = configs_from_args(RunArgs(task="maze2d-medium-easy", termination="uncertainty-unrewarded"))
    assert config.agent.termination == "uncertainty-unrewarded"
    (config,) = configs_from_args(RunArgs(task="maze2d-medium-easy", method="D+U", start_at_rest=True))
    assert config.agent.start_at_rest and config.agent.start == "random"
    (config,) = configs_from_args(RunArgs(task="maze2d-medium-easy", method="active", candidates="rho"))
    assert config.agent.candidates == "rho" and config.agent.start == "active"
    (config,) = configs_from_args(RunArgs(task="maze2d-medium-easy", method="active", rho_start_fraction=0.5))
    assert config.agent.rho_start_fraction == 0.5 and config.agent.start == "active"


def test_the_summary_names_whose_reference_returns_score_the_task():
    from activerl.cli.run import score_scale_name
    from activerl.tasks import get_task

    assert score_scale_name(get_task("maze2d-medium-easy")) == "our"
    assert score_scale_name(get_task("hopper-medium-30")) == "D4RL"


def test_run_sets_learner_and_model_fields_by_name():
    from activerl.cli.run import RunArgs, configs_from_args

    learner_set = ("critic_layer_norm=true", "alpha=1", "hidden_dims=64,64")
    (config,) = configs_from_args(RunArgs(task="maze2d-medium-easy", variant="ln", learner_set=learner_set,
                                          model_set=("num_members=3",)))
    assert config.learner_config.critic_layer_norm is True and config.learner_config.alpha == 1.0
    assert config.learner_config.hidden_dims == (64, 64)
    assert config.model_config.num_members == 3 and config.run_name.endswith("+ln")


@pytest.mark.parametrize("pair, message", [
    ("critic_layer_norm", "expect FIELD=VALUE"),
    ("critic_layer_nrom=true", "has no field 'critic_layer_nrom'"),
    ("critic_layer_norm=yes", "expect true or false, actually: 'yes'"),
    ("alpha=big", "expect float, actually: 'big'"),
    ("hidden_dims=wide", "expect integers separated by commas, actually: 'wide'"),
])
def test_run_rejects_a_bad_field_setting_by_name(capsys, tmp_path, pair, message):
    argv = ["run", "--task", "maze2d-medium-easy", "--learner-set", pair, "--runs-dir", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--learner-set" in err and message in err
    assert not any(tmp_path.iterdir())
