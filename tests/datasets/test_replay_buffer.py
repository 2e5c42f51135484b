import jax
import numpy as np
import pytest

from activerl.datasets.replay_buffer import ReplayBuffer, sample_batch
from activerl.datasets.transitions import Transitions


def rows(start, n):
    obs = np.arange(start, start + n, dtype=np.float32)[:, None]
    z = np.zeros(n)
    return Transitions(obs, np.zeros((n, 1), np.float32), z.astype(np.float32), obs + 1, z.astype(bool),
                       z.astype(bool), np.arange(n))


def test_add_grows_and_marks_the_newest_rows():
    buf = ReplayBuffer.from_transitions(rows(0, 100), extra_capacity=50)
    assert (buf.size, buf.capacity, buf.recent_start) == (100, 150, 0)
    buf.add(rows(100, 30))
    assert (buf.size, buf.recent_start) == (130, 100)
    with pytest.raises(ValueError, match="capacity"):
        buf.add(rows(0, 21))
    arrays = buf.arrays()
    assert arrays.capacity == 150 and int(arrays.size) == 130


def test_uniform_sampling_never_reads_padding():
    buf = ReplayBuffer.from_transitions(rows(0, 10), extra_capacity=1000)
    batch = sample_batch(buf.arrays(), jax.random.PRNGKey(0), 4096)
    assert batch.observations.max() < 10


@pytest.mark.parametrize("fraction", [0.0, 0.25, 0.5, 1.0])
def test_traced_and_static_mixtures_draw_the_asked_share_of_recent_rows(fraction):
    buf = ReplayBuffer.from_transitions(rows(0, 1000), extra_capacity=10)
    buf.add(rows(1000, 10))  # the newest 10 rows are 1% of the buffer
    key = jax.random.PRNGKey(1)
    traced = sample_batch(buf.arrays(recent_fraction=fraction), key, 8192)
    static = sample_batch(buf.arrays(), key, 8192, recent_fraction=fraction)
    for batch in (traced, static):
        share = float((np.asarray(batch.observations[:, 0]) >= 1000).mean())
        assert share == pytest.approx(fraction + (1 - fraction) * 0.0099, abs=0.02)


def test_recent_start_can_be_set_for_a_view():
    buf = ReplayBuffer.from_transitions(rows(0, 100), extra_capacity=100)
    buf.add(rows(100, 50))
    buf.add(rows(150, 50))
    view = buf.arrays(recent_start=100, recent_fraction=1.0)  # all collected rows, not just the last add
    obs = np.asarray(sample_batch(view, jax.random.PRNGKey(2), 4096).observations[:, 0])
    assert obs.min() >= 100 and (obs < 150).any() and (obs >= 150).any()
    with pytest.raises(ValueError, match="recent_fraction"):
        buf.arrays(recent_fraction=1.5)


def test_save_load_round_trip(tmp_path):
    buf = ReplayBuffer.from_transitions(rows(0, 20), extra_capacity=5)
    buf.add(rows(20, 3))
    buf.save(tmp_path / "b.npz")
    back = ReplayBuffer.load(tmp_path / "b.npz")
    assert (back.size, back.capacity, back.recent_start) == (23, 25, 20)
    assert np.array_equal(back.observations[:23], buf.observations[:23])
