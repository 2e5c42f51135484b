"""A behaviour trainer stopped and resumed ends where an uninterrupted one does: shared by the
locomotion and ant-walker training tests."""

from __future__ import annotations

import json

import numpy as np

from activerl.behavior.training import BehaviorTrainer

from ..learners.contract import leaves_equal


def run_straight_and_resumed(cfg, root, stop: int = 300, pause: int = 150):
    """Train `cfg` to `stop` in one go (root/a) and stopped at `pause` then resumed (root/b);
    asserts they end in the same SAC state and buffer; returns (straight, first, resumed) and the
    two logs' lines."""
    quiet = {"print_fn": lambda s: None}
    straight = BehaviorTrainer(cfg, root / "a", **quiet)
    straight.run(stop_at_step=stop)
    first = BehaviorTrainer(cfg, root / "b", **quiet)
    first.run(stop_at_step=pause)
    resumed = BehaviorTrainer(cfg, root / "b", resume=True, **quiet)
    assert resumed.driver["step"] == first.driver["step"] > pause
    resumed.run(stop_at_step=stop)
    assert resumed.driver["step"] == straight.driver["step"]
    assert int(resumed.state.step) == int(straight.state.step) > 0
    assert leaves_equal(resumed.state, straight.state), "resuming changed the SAC state"
    n = straight.buffer.size
    assert resumed.buffer.size == n
    np.testing.assert_array_equal(resumed.buffer.observations[:n], straight.buffer.observations[:n])
    np.testing.assert_array_equal(resumed.buffer.actions[:n], straight.buffer.actions[:n])
    logs = [[json.loads(x) for x in (root / d / "log.jsonl").read_text().splitlines()] for d in ("a", "b")]
    return (straight, first, resumed), logs
