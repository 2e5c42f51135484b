"""The walking ant's SAC training (`activerl behavior train ant-walker`): it runs end to end, resumes
exactly, trains for its budget without a target, exports a policy the waypoint controller loads;
and the turn measure on a hand-made path."""

from __future__ import annotations

import json

import numpy as np
import pytest

from activerl.behavior.ant_walker import walker_metrics
from activerl.behavior.training import ANT_WALKER_STEPS, BehaviorTrainer, BehaviorTrainingConfig
from activerl.learners import sac

from .resume import run_straight_and_resumed


def _cfg(**overrides):
    return BehaviorTrainingConfig.for_env("ant-walker", **{
        "max_steps": 400, "horizon": 60, "warmup_steps": 100, "update_every": 20, "eval_every": 100,
        "eval_episodes": 1, "checkpoint_every": 50,
        "sac": sac.SACConfig(hidden_dims=(16, 16), batch_size=16), **overrides})


def _log(run):
    return [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]


def test_defaults_are_a_step_budget_without_a_target():
    cfg = BehaviorTrainingConfig.for_env("ant-walker")
    assert cfg.target_return is None and cfg.max_steps == ANT_WALKER_STEPS
    assert cfg.sac.hidden_dims == (256, 256) and cfg.horizon == 1000
    assert BehaviorTrainingConfig.for_env("hopper").target_return == 1500.0
    with pytest.raises(ValueError, match="unknown behaviour env 'ant'; known: .*ant-walker"):
        BehaviorTrainingConfig.for_env("ant")


def test_resume_equals_uninterrupted(tmp_path):
    _, (a, b) = run_straight_and_resumed(_cfg(), tmp_path)
    assert [x["step"] for x in a] == [x["step"] for x in b] == [100, 200, 300]
    assert [x["eval_return_mean"] for x in a] == [x["eval_return_mean"] for x in b]
    # The walking ant's measures are logged with each evaluation.
    for key in ("eval/speed_mean", "eval/healthy_share", "eval/turned_within_share", "eval/length_mean"):
        assert key in a[-1], key
    assert a[-1]["eval/speed_mean"] * a[-1]["eval/length_mean"] == pytest.approx(a[-1]["eval_return_mean"])


def test_trains_for_its_budget_and_exports_a_controller(tmp_path):
    from activerl.cli import behavior
    from activerl.tasks.ant_controller import AntWaypointController
    from activerl.tasks.antmaze_env import AntMazeEnv
    from activerl.tasks.behavior_policy import BehaviorPolicy

    run = tmp_path / "run"
    d = BehaviorTrainer(_cfg(), run, print_fn=lambda s: None).run()  # the shapes compiled above
    assert d["done"] == "max_steps" and d["step"] == 400 and not (run / "at_target.msgpack").exists()
    rc = behavior.main(["export", "ant-walker", "--out", str(run), "--eval-episodes", "2",
                        "--dest", str(tmp_path / "policies")])
    assert rc == 0
    info = json.loads((tmp_path / "policies" / "ant-walker.json").read_text())
    assert info["state_file"] == "best.msgpack" and info["env_steps"] in (100, 200, 300, 400)
    assert "--target-return" not in info["command"] and "--which best" in info["command"]
    assert "--horizon 60" in info["command"]
    for kind in ("deterministic", "sampled"):
        assert info["evaluation"][kind]["episodes"] == 2
        assert 0.0 <= info["evaluation"][kind]["healthy_share"] <= 1.0
    controller = AntWaypointController(BehaviorPolicy.load(tmp_path / "policies" / "ant-walker.json"))
    obs = AntMazeEnv("umaze").reset(seed=0)[0][None]
    assert controller.act(obs, [4.0, 0.0]).shape == (1, 8)


def test_turn_measure_on_a_hand_made_path():
    # Steps 0..99 walk east at 0.1 per step; the command turns north at step 100; the ant walks
    # east 10 more steps, then north. Heading over 5 steps: within 30 deg of north once its last
    # 5 steps are northward but for at most tan(30 deg) * 5 = 2.9 east steps: 3 east + 2 north is
    # atan(3/2) = 56 deg, 2 + 3 is 34 deg, 1 + 4 is 14 deg: at step 100 + 10 + 4.
    east, north = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    steps = [east] * 110 + [north] * 90
    xy = np.concatenate([np.zeros((1, 2)), 0.1 * np.cumsum(steps, axis=0)])[None]
    dirs = np.array([east] * 100 + [north] * 100)[None]
    rewards = (0.1 * np.array(steps) * dirs[0]).sum(-1)[None] / 0.1
    m = walker_metrics({"xy": xy, "directions": dirs, "rewards": rewards,
                        "lengths": np.array([200]), "terminated": np.array([False])})
    assert m["direction_changes"] == 1 and m["turn_steps_median"] == 14.0
    assert m["turned_within_share"] == 1.0 and m["healthy_share"] == 1.0
    assert m["steady_heading_error_deg"] == 0.0  # the second half of both blocks is on course
    assert m["speed_mean"] == pytest.approx((100 + 0 + 90) / 200)  # 10 steps east while told north
    # Never turning counts as not turned.
    m = walker_metrics({"xy": 0.1 * np.arange(201)[None, :, None] * east, "directions": dirs,
                        "rewards": rewards, "lengths": np.array([200]), "terminated": np.array([True])})
    assert m["turned_within_share"] == 0.0 and m["turn_steps_median"] is None and m["healthy_share"] == 0.0


def test_cli_trains_the_walker_and_resumes(tmp_path, capsys, monkeypatch):
    from activerl.cli import behavior

    # The CLI's config with the tiny networks and blocks above, compiled once (no CLI flags for them).
    for_env = BehaviorTrainingConfig.for_env
    monkeypatch.setattr(BehaviorTrainingConfig, "for_env", staticmethod(lambda env, **kw: for_env(
        env, sac=sac.SACConfig(hidden_dims=(16, 16), batch_size=16), update_every=20, **kw)))
    args = ["train", "ant-walker", "--out", str(tmp_path / "run"), "--max-steps", "400", "--horizon", "30",
            "--warmup-steps", "100", "--eval-every", "100"]
    assert behavior.main(args) == 0
    assert "to 400 steps" in capsys.readouterr().out
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["env"] == "ant-walker" and cfg["target_return"] is None and cfg["horizon"] == 30
    assert [x["step"] for x in _log(tmp_path / "run")] == [100, 200, 300, 400]
    assert behavior.main(args) == 2  # the run exists: --resume, or another --out
    assert behavior.main(args + ["--resume"]) == 0
    assert "already done (max_steps)" in capsys.readouterr().out
