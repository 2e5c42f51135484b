"""Datasets: generators, Minari I/O, transforms, `Transitions` and the `ReplayBuffer`."""

from activerl.datasets.replay_buffer import Batch, BufferArrays, ReplayBuffer, sample_batch
from activerl.datasets.transitions import DataSpec, Transitions

__all__ = ["Batch", "BufferArrays", "DataSpec", "ReplayBuffer", "Transitions", "sample_batch"]
