"""One refit of the agent's state after a collection: the single epoch path that the experiment loop
and the ask/tell agent both take.

    refit(learner, model, state, new, plan):
        new transitions -> the buffer (marked recent)
        learner: `plan.learner_steps` updates on the buffer (a share of each batch from the collected
                 rows when `learner_online_fraction` > 0)
        model:   `plan.model_steps` refit steps on the buffer (a share of each batch from `new`)
        -> the next AgentState (the threshold is the caller's: `ActiveAgent.fit_threshold`)

Note: the learner trains before the model refits, the order of every committed run. Training is
chunked (one compile per chunk size) so a progress display can advance between chunks; each chunk's
key is `fold_in(key, i)`, so the chunk size does not change what a refit computes beyond the
compiled programs it runs.
"""

from __future__ import annotations

import dataclasses
import typing

import jax

from activerl.datasets.replay_buffer import BufferArrays, ReplayBuffer
from activerl.datasets.transitions import Transitions
from activerl.learners.training import mean_metrics
from activerl.progress import NullProgress


@dataclasses.dataclass(frozen=True)
class AgentState:
    """What the agent acts on: the learner's and the uncertainty model's states, the buffer it has
    (offline data plus everything collected) and the early-stop threshold fitted on it."""

    learner_state: typing.Any
    model_state: typing.Any
    buffer: ReplayBuffer
    threshold: float = float("-inf")


@dataclasses.dataclass(frozen=True)
class RefitPlan:
    learner_steps: int  # learner updates after the collection
    model_steps: int  # uncertainty-model refit steps after the collection
    learner_key: jax.Array
    model_key: jax.Array
    # The learner's batches: this share from the rows at and after `online_start` (the collected data).
    learner_online_fraction: float = 0.0
    online_start: int = 0
    # The model's batches: this share from the newest collection (None: the model config's own).
    model_recent_fraction: float | None = None
    chunk: int = 5000  # gradient steps per jitted call
    # `new` already went into the buffer while it was collected (`collect.collector.Interleave`):
    # it is only marked recent here
    new_in_buffer: bool = False


def _chunks(total: int, chunk: int) -> list[int]:
    return [chunk] * (total // chunk) + ([total % chunk] if total % chunk else [])


def train_in_chunks(train_fn, state, arrays: BufferArrays, n_steps: int, key, chunk: int, progress=None):
    """`train_fn(state, arrays, n, key)` in chunks of `chunk` steps (one compile per chunk size);
    returns the state and the mean of each metric over the last chunk."""
    progress = progress or NullProgress()
    if n_steps > 0 and int(arrays.size) == 0:  # sampling below size 0 would silently read padding
        raise ValueError(f"cannot train {n_steps} steps on an empty buffer")
    last = {}
    for i, n in enumerate(_chunks(n_steps, chunk)):
        state, metrics = train_fn(state, arrays, n, jax.random.fold_in(key, i))
        last = mean_metrics(metrics)
        progress.advance(n)
    return state, last


class TrainWhileCollecting:
    """`collect.collector.Interleave`'s `train` for the experiment loop: the epoch's `total` learner
    updates spread over its collection of `budget` steps. Each call adds the rows to the agent's
    buffer and brings the updates done to floor(total * collected / budget); while the buffer holds
    less than a batch they wait (the paper's loop starts updating once it can sample one), and the
    last call does what is left, so the epoch trains exactly `total`."""

    def __init__(self, learner, agent, total: int, budget: int, key: jax.Array, batch_size: int,
                 online_start: int = 0, online_fraction: float = 0.0, chunk: int = 5000):
        self.learner, self.agent, self.total, self.budget, self.key = learner, agent, total, budget, key
        self.batch_size, self.online_start, self.online_fraction = batch_size, online_start, online_fraction
        self.chunk = chunk
        self.done, self.calls = 0, 0
        self.metrics: dict = {}  # of the last updates (the epoch line's learner metrics)

    def __call__(self, rows: Transitions, collected: int) -> None:
        buffer = self.agent.buffer
        buffer.add(rows, mark_recent=False)  # the refit marks the whole collection recent
        due = self.total * collected // self.budget - self.done
        if due <= 0 or (buffer.size < self.batch_size and collected < self.budget):
            return
        view = buffer.arrays(recent_start=self.online_start, recent_fraction=self.online_fraction)
        learner_state, metrics = train_in_chunks(self.learner.train, self.agent.learner_state, view, due,
                                                 jax.random.fold_in(self.key, self.calls), self.chunk)
        self.agent.state = dataclasses.replace(self.agent.state, learner_state=learner_state)
        self.done, self.calls = self.done + due, self.calls + 1
        self.metrics = metrics or self.metrics


def refit(learner, model, state: AgentState, new: Transitions, plan: RefitPlan, state_uncertainty=None,
          progress=None, label: str = "refit") -> tuple[AgentState, dict]:
    """Add `new` to the buffer, train the learner, refit the model; returns the next state and the
    statistics (learner and model metrics; with `state_uncertainty(model_state, obs)`, the mean
    uncertainty of the new states before and after the refit)."""
    progress = progress or NullProgress()
    buffer = state.buffer
    if plan.new_in_buffer:
        buffer.mark_recent(buffer.size - len(new))
    elif len(new):
        buffer.add(new, mark_recent=True)
    stats: dict = {"new_transitions": len(new)}
    learner_state, model_state = state.learner_state, state.model_state
    if buffer.size == 0:  # an agent without offline data that has observed nothing: nothing to fit
        return state, stats

    # --- Learner: "recent" = everything collected so far (the rows after the offline data) ---
    view = buffer.arrays(recent_start=plan.online_start, recent_fraction=plan.learner_online_fraction)
    progress.phase(f"{label}: training", plan.learner_steps)
    learner_state, stats["learner_metrics"] = train_in_chunks(
        learner.train, learner_state, view, plan.learner_steps, plan.learner_key, plan.chunk, progress)

    # --- Model: "recent" = this collection ---
    if state_uncertainty is not None and len(new):
        stats["new_uncertainty_before"] = state_uncertainty(model_state, new.observations)
    if plan.model_recent_fraction is not None:
        model_state = model_state.replace(config=dataclasses.replace(
            model_state.config, recent_fraction=plan.model_recent_fraction))
    progress.phase(f"{label}: refitting the uncertainty model", plan.model_steps)
    model_state, stats["model_metrics"] = train_in_chunks(
        model.fit, model_state, buffer.arrays(), plan.model_steps, plan.model_key, plan.chunk, progress)
    if state_uncertainty is not None and len(new):
        stats["new_uncertainty_after"] = state_uncertainty(model_state, new.observations)
    return dataclasses.replace(state, learner_state=learner_state, model_state=model_state), stats
