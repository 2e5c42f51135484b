import pytest

from activerl.cli import main


def test_unknown_command_lists_the_known_ones(capsys):
    assert main(["fly"]) == 2
    err = capsys.readouterr().err
    assert "unknown command" in err and all(c in err for c in ("data", "run", "report", "demo"))


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--method", "telepathy"], "unknown method 'telepathy'"),
        (["--agent.exploration.epsilon", "2"], "epsilon"),
        (["--agent.termination.rule", "never"], "'never'"),
        (["--method", "finetune", "--agent.extensions.start-at-rest"], "start_at_rest"),
        (["--seeds", "-1"], "--seeds"),
        (["--epochs", "0"], "epochs"),
        (["--steps-per-epoch", "-5"], "steps_per_epoch"),
        (["--refit-recent-fraction", "1.5"], "refit_recent_fraction"),
        (["--learner-online-fraction", "-0.1"], "learner_online_fraction"),
        (["--agent.termination.threshold-percentile", "100"], "threshold_percentile"),
        (["--agent.termination.threshold-percentile", "0"], "threshold_percentile"),
        (["--variant", "../escape"], "variant"),
        (["--dataset-seed", "-2"], "dataset_seed"),
        (["--learner-config.batch-size", "0"], "batch_size"),
        (["--model-config.num-members", "1"], "num_members"),
        (["--learner-config.critic-layer-nrom"], "critic-layer-nrom"),
    ],
)
def test_run_rejects_bad_settings_before_any_work(capsys, tmp_path, flags, message):
    argv = ["run", "--task", "maze2d-medium-easy", *flags, "--runs-dir", str(tmp_path), "--no-progress"]
    assert _status(argv) == 2
    captured = capsys.readouterr()
    assert message in " ".join((captured.err + captured.out).split()) and "Traceback" not in captured.err
    assert not any(tmp_path.iterdir())


def _status(argv: list[str]) -> int:
    """The exit status of `activerl ARGV`: returned, or raised by tyro's own parser errors."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def test_run_without_a_task_or_with_an_unknown_one_says_so(capsys, tmp_path):
    assert main(["run", "--runs-dir", str(tmp_path)]) == 2
    assert "--task" in capsys.readouterr().err
    assert main(["run", "--task", "maze2d-nowhere", "--runs-dir", str(tmp_path)]) == 2
    assert "unknown task" in capsys.readouterr().err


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


def test_run_flags_reach_every_field_of_the_tree():
    from activerl.cli.run import parse

    argv = (
        "--task maze2d-medium-easy --method D+U --seeds 3 --agent.extensions.start-at-rest "
        "--agent.start.num-candidates 7 --agent.exploration.num-action-samples 9 "
        "--agent.exploration.rule random "
        "--agent.extensions.reward-stop not-on-reward --dataset-seed 2 --learner-config.critic-layer-norm "
        "--learner-config.hidden-dims 64 64 --model-config.num-members 3 --variant ln"
    )
    (config,), options = parse(argv.split())
    agent = config.agent
    assert agent.start.rule == "random" and agent.extensions.start_at_rest and agent.start.num_candidates == 7
    assert agent.exploration.rule == "random" and agent.exploration.num_action_samples == 9
    assert agent.extensions.reward_stop == "not-on-reward" and config.dataset_seed == 2 and config.seed == 3
    assert config.learner_config.critic_layer_norm is True and config.learner_config.hidden_dims == (64, 64)
    assert config.model_config.num_members == 3 and config.run_name == "td3bc-D+U+ln"
    assert options.seeds == (3,)


def test_run_builds_family_preset_then_method_preset_then_flags():
    from activerl.cli.run import parse
    from activerl.experiment.config import make_config

    (maze,), _ = parse(["--task", "maze2d-large-hard"])
    assert maze == make_config("maze2d-large-hard", "active")  # no flag: the presets alone
    assert (
        maze.learner,
        maze.epochs,
        maze.agent.exploration.epsilon,
        maze.agent.exploration.noise_scale,
    ) == ("td3bc", 16, 0.5, 0.3)
    (hopper,), _ = parse(["--task", "hopper-medium-30", "--method", "finetune"])
    assert (hopper.epochs, hopper.agent.exploration.epsilon, hopper.agent.exploration.noise_scale) == (
        10,
        0.25,
        0.1,
    )
    assert hopper.agent.start.rule == "rho" and hopper.agent.termination.rule == "horizon"  # the method's
    (iql,), _ = parse(["--task", "maze2d-medium-easy", "--learner", "iql"])
    assert (iql.agent.exploration.epsilon, iql.agent.exploration.noise_scale) == (
        0.3,
        0.0,
    )  # stochastic actor
    (flag,), _ = parse(
        [
            "--task",
            "hopper-medium-30",
            "--method",
            "finetune",
            "--agent.exploration.epsilon",
            "0.4",
            "--agent.termination.rule",
            "uncertainty",
        ]
    )
    assert (
        flag.agent.exploration.epsilon == 0.4 and flag.agent.termination.rule == "uncertainty"
    )  # flags last


def test_run_help_is_the_fields_comments(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--task", "hopper-medium-30", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--agent.exploration.epsilon" in out and "epsilon: probability of taking the most uncertain" in out
    assert "--learner-config.critic-layer-norm" in out and "(default: 0.25)" in out


def test_the_summary_names_whose_reference_returns_score_the_task():
    from activerl.cli.run import score_scale_name
    from activerl.tasks import get_task

    assert score_scale_name(get_task("maze2d-medium-easy")) == "our"
    assert score_scale_name(get_task("hopper-medium-30")) == "D4RL"
