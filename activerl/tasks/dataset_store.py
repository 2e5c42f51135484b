"""How a task keeps its generated datasets: Minari ids, load-or-generate, metadata checks.

Every family stores its data the same way (maze2d's layout): a dataset id
`activerl/<name>[-n<N>-s<S>]-v0` (the suffix only for a non-default size or seed), written once
by `minari_io.write_minari` with a `metadata` dict saying how it was made, and read back only if
that metadata still matches what the task would generate now; otherwise the error names the
field and the directory to delete.

Minari stores one HDF5 group per episode, so reading a dataset of many short episodes is slow
(hopper-random: ~45k episodes of ~20 steps, several minutes at ~7 ms per episode here). Next to
Minari's files, `activerl-flat.npz` keeps the same arrays flat; it is used only when its arrays
match the SHA-256 that `activerl.json` records for the Minari data, and rebuilt otherwise.

Two processes that need the same missing dataset (two sweeps on tasks of one maze) take turns on
a lock file under `<root>/.locks`: the first generates and writes it, the second then reads it
rather than generating it again.
"""

from __future__ import annotations

import fcntl
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.transitions import FIELDS, Transitions
from activerl.files import atomic_write_with

FLAT_CACHE = "activerl-flat.npz"


def size_seed_suffix(num_samples: int, default_samples: int, seed: int) -> str:
    """"" for the default size and seed 0, else "-n<N>-s<S>" (part of the dataset id)."""
    return "" if num_samples == default_samples and seed == 0 else f"-n{num_samples}-s{seed}"


def check_metadata(dataset_id: str, root: Path, expected: dict, task_name: str) -> None:
    """Fail, naming the field and the directory to delete, if a stored dataset was made otherwise."""
    meta = minari_io.read_sidecar(dataset_id, root)["metadata"]
    path = minari_io.dataset_path(dataset_id, root) / minari_io.SIDECAR
    for key, value in expected.items():
        if meta.get(key) != value:
            raise ValueError(f"{path}: field `metadata.{key}` is {meta.get(key)!r}, task {task_name} "
                             f"expects {value!r}; delete {path.parent} to regenerate")


def load_or_generate(dataset_id: str, root: Path, metadata: dict, task_name: str,
                     generate: Callable[[], Transitions],
                     write: Callable[[Transitions, str, dict], None]) -> Transitions:
    """The stored dataset if its metadata matches; else `generate()`, `write(t, id, metadata)`, t."""
    with _dataset_lock(dataset_id, root):
        if minari_io.dataset_exists(dataset_id, root):
            check_metadata(dataset_id, root, metadata, task_name)
            return read_dataset(dataset_id, root)
        t = generate()
        write(t, dataset_id, metadata)
        _write_flat(t, dataset_id, root)
        return t


@contextmanager
def _dataset_lock(dataset_id: str, root: Path) -> Iterator[None]:
    """Hold an exclusive lock on this dataset id (released when the process ends, even if killed)."""
    lock = Path(root) / ".locks" / (dataset_id.replace("/", "__") + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def read_dataset(dataset_id: str, root: Path) -> Transitions:
    """The dataset's arrays, from the flat cache when it matches the Minari data's digest."""
    flat = minari_io.dataset_path(dataset_id, root) / FLAT_CACHE
    digest = minari_io.read_sidecar(dataset_id, root)["sha256"]
    if flat.is_file():
        try:
            with np.load(flat) as z:
                arrays = {k: z[k] for k in z.files}
            t = Transitions(**arrays, source=str(flat))
            if minari_io.transitions_digest(t) == digest:
                return t
        except (OSError, ValueError, TypeError, KeyError):
            pass  # damaged or stale: rebuilt from the Minari data below
    t = minari_io.read_minari(dataset_id, root)
    _write_flat(t, dataset_id, root)
    return t


def _write_flat(t: Transitions, dataset_id: str, root: Path) -> None:
    arrays = {f: getattr(t, f) for f in (*FIELDS, "episode_ids")}
    if t.sim_states is not None:
        arrays["sim_states"] = t.sim_states
    atomic_write_with(minari_io.dataset_path(dataset_id, root) / FLAT_CACHE, lambda p: np.savez(p, **arrays))
