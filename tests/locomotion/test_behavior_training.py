"""The SAC behaviour-policy trainer: resuming equals not stopping; it stops at its target."""

from __future__ import annotations

import json

import numpy as np

from activerl.datasets.behavior_training import BehaviorTrainer, BehaviorTrainingConfig
from activerl.learners import sac

from ..learners.contract import leaves_equal


def _cfg(**overrides):
    return BehaviorTrainingConfig.for_env(
        "hopper", max_steps=400, warmup_steps=100, update_every=20, eval_every=100, eval_episodes=1,
        checkpoint_every=50, sac=sac.SACConfig(hidden_dims=(16, 16), batch_size=16), **overrides)


def test_resume_equals_uninterrupted(tmp_path):
    cfg = _cfg(target_return=1e9)
    straight = BehaviorTrainer(cfg, tmp_path / "a", print_fn=lambda s: None)
    straight.run(stop_at_step=300)
    first = BehaviorTrainer(cfg, tmp_path / "b", print_fn=lambda s: None)
    first.run(stop_at_step=150)
    resumed = BehaviorTrainer(cfg, tmp_path / "b", resume=True, print_fn=lambda s: None)
    assert resumed.driver["step"] == first.driver["step"] > 150
    resumed.run(stop_at_step=300)
    assert resumed.driver["step"] == straight.driver["step"]
    assert int(resumed.state.step) == int(straight.state.step) > 0
    assert leaves_equal(resumed.state, straight.state), "resuming changed the SAC state"
    np.testing.assert_array_equal(resumed.buffer.actions[: resumed.buffer.size],
                                  straight.buffer.actions[: straight.buffer.size])
    log_a = [json.loads(x) for x in (tmp_path / "a" / "log.jsonl").read_text().splitlines()]
    log_b = [json.loads(x) for x in (tmp_path / "b" / "log.jsonl").read_text().splitlines()]
    assert [x["eval_return_mean"] for x in log_a] == [x["eval_return_mean"] for x in log_b]
    assert [x["step"] for x in log_a] == [100, 200, 300][: len(log_a)] and len(log_a) >= 2


def test_stops_at_target_and_saves_that_state(tmp_path):
    trainer = BehaviorTrainer(_cfg(target_return=-1e9), tmp_path / "run", print_fn=lambda s: None)
    d = trainer.run()
    assert d["done"] == "target" and d["step"] == 100
    assert (tmp_path / "run" / "at_target.msgpack").is_file()
    # A finished run resumes as finished.
    again = BehaviorTrainer(trainer.cfg, tmp_path / "run", resume=True, print_fn=lambda s: None)
    assert again.run()["done"] == "target"
