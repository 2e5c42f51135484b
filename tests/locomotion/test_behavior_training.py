"""The SAC behaviour-policy trainer: resuming equals not stopping; it stops at its target."""

from __future__ import annotations

import json

import numpy as np

from activerl.behavior.training import BehaviorTrainer, BehaviorTrainingConfig
from activerl.learners import sac

from .resume import run_straight_and_resumed


def _cfg(**overrides):
    return BehaviorTrainingConfig.for_env(
        "hopper", max_steps=400, warmup_steps=100, update_every=20, eval_every=100, eval_episodes=1,
        checkpoint_every=50, sac=sac.SACConfig(hidden_dims=(16, 16), batch_size=16), **overrides)


def test_resume_equals_uninterrupted(tmp_path):
    (straight, first, resumed), (log_a, log_b) = run_straight_and_resumed(_cfg(target_return=1e9), tmp_path)
    assert [x["eval_return_mean"] for x in log_a] == [x["eval_return_mean"] for x in log_b]
    assert [x["step"] for x in log_a] == [100, 200, 300][: len(log_a)] and len(log_a) >= 2
    # Each start records its XLA flags: a run resumed under other flags can be told apart.
    assert [s["step"] for s in resumed.driver["segments"]] == [0, first.driver["step"]]
    assert len(straight.driver["segments"]) == 1 and "xla_flags" in straight.driver["segments"][0]


def test_stops_at_target_and_saves_that_state(tmp_path):
    trainer = BehaviorTrainer(_cfg(target_return=-1e9), tmp_path / "run", print_fn=lambda s: None)
    d = trainer.run()
    assert d["done"] == "target" and d["step"] == 100
    assert (tmp_path / "run" / "at_target.msgpack").is_file()
    # A finished run resumes as finished.
    again = BehaviorTrainer(trainer.cfg, tmp_path / "run", resume=True, print_fn=lambda s: None)
    assert again.run()["done"] == "target"


def test_export_writes_the_policy_with_its_provenance(tmp_path):
    from activerl.cli import behavior
    from activerl.tasks.behavior_policy import BehaviorPolicy

    run = tmp_path / "run"
    BehaviorTrainer(_cfg(target_return=1e9), run, print_fn=lambda s: None).run(stop_at_step=200)
    rc = behavior.main(["export", "hopper", "--out", str(run), "--which", "best", "--eval-episodes", "1",
                        "--dest", str(tmp_path / "policies")])
    assert rc == 0
    info = json.loads((tmp_path / "policies" / "hopper-medium.json").read_text())
    assert info["env_steps"] in (100, 200) and info["state_file"] == "best.msgpack"
    assert [s["step"] for s in info["training_segments"]] == [0]
    policy = BehaviorPolicy.load(tmp_path / "policies" / "hopper-medium.json")
    assert policy.act(np.zeros((1, 11), np.float32)).shape == (1, 3)
