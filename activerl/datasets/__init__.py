"""The data layer: `Transitions`, `DataSpec`, the `ReplayBuffer`, Minari I/O, transforms and the
cache location. It imports nothing of activerl but the base modules; the generators that make
each task family's data live with their tasks (`activerl.tasks`)."""

from activerl.datasets.replay_buffer import Batch, BufferArrays, ReplayBuffer, sample_batch
from activerl.datasets.transitions import DataSpec, Transitions

__all__ = ["Batch", "BufferArrays", "DataSpec", "ReplayBuffer", "Transitions", "sample_batch"]
