"""Named compute protocols: how much compute a run spends, on top of its family's preset
(`experiment.presets`, the paper's X, Y and epochs).

`paper` is the appendix. `cpu` keeps the paper's interaction budget (X = 5000 per epoch and the
family's epochs) and cuts compute instead (offline steps, Y, model refits), because the budget of
interactions is what the method is about. `online` is for the zero-dataset methods (`online-td3`,
`online-active`): no offline phase (0 offline steps and model fits), the paper's 300k environment
steps in epochs of X = 1000, and fewer evaluation episodes, since it evaluates 300 times. Those
methods set Y themselves from their updates per transition (1 and 5: Y = 1000 and 5000); its Y
below is for a method that does not (TD3's one update per transition). Its learner trains while it
collects, after every 50 steps: the paper updates after every step, and training only after each
1,000 left TD3 from scratch near 0 on two seeds where every-step updates learned on both (every 50
on one of them: RESULTS.md, "Maze2d: Table 3's update loop"); 50 keeps the Python round trips per
update small."""

from __future__ import annotations

import dataclasses
import types


@dataclasses.dataclass(frozen=True)
class Protocol:
    name: str
    offline_steps: int  # gradient steps of the offline phase
    model_fit_steps: int  # uncertainty-model steps in the offline phase
    model_refit_steps: int  # uncertainty-model steps after each epoch
    refit_recent_fraction: float  # share of each refit batch drawn from the newest epoch
    eval_episodes: int  # evaluation episodes from rho per epoch
    # Y per learner when the protocol cuts the family's (None: the family preset's Y)
    learner_steps_per_epoch: types.MappingProxyType | None = None
    steps_per_epoch: int | None = None  # X when it differs from the family's (None: the family's)
    epochs: int | None = None  # E for every task when it differs from the family's (None: the family's)
    update_every: int | None = None  # train after every this many collected steps (None: after X)


PROTOCOLS = {
    "paper": Protocol(
        name="paper", offline_steps=1_000_000,
        model_fit_steps=50_000,  # the paper is silent; chosen
        model_refit_steps=10_000,  # the paper is silent; chosen
        refit_recent_fraction=0.5, eval_episodes=50,
    ),
    "cpu": Protocol(
        name="cpu", offline_steps=100_000, model_fit_steps=10_000, model_refit_steps=2000,
        refit_recent_fraction=0.5, eval_episodes=20,
        learner_steps_per_epoch=types.MappingProxyType({"td3bc": 5000, "iql": 10_000, "cql": 5000,
                                                        "bc": 5000, "bppo": 5000}),
    ),
    "online": Protocol(
        name="online", offline_steps=0, model_fit_steps=0,
        model_refit_steps=400,  # the paper is silent; the cpu protocol's 0.4 refits per step
        refit_recent_fraction=0.5, eval_episodes=5,
        learner_steps_per_epoch=types.MappingProxyType({"td3bc": 1000}), steps_per_epoch=1000, epochs=300,
        update_every=50,
    ),
}


def get_protocol(name: str) -> Protocol:
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; known: {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]
