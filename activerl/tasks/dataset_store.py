"""How a task keeps its generated datasets: Minari ids, load-or-generate, metadata checks.

Every family stores its data the same way (maze2d's layout): a dataset id
`activerl/<name>[-n<N>-s<S>]-v0` (`dataset_ids`; the suffix only for a non-default size or seed), written once
by `minari_io.write_minari` with a `metadata` dict saying how it was made, and read back only if
that metadata still matches what the task would generate now.

A stored dataset that cannot be used (made by other settings, or a Minari file or `activerl.json`
that is corrupt, truncated or changed: `minari_io` checks the sizes and SHA-256s recorded when
it was written) raises one `minari_io.DataFileError` (a ValueError) naming the file, what is wrong
and the command that makes it again, `activerl data make <task> --force`.

Minari stores one HDF5 group per episode, so reading a dataset of many short episodes is slow
(hopper-random: ~45k episodes of ~20 steps, several minutes at ~7 ms per episode here). Next to
Minari's files, `activerl-flat.npz` keeps the same arrays flat; it is used only when its arrays
match the SHA-256 that `activerl.json` records for the Minari data. A flat cache that cannot be
read or does not match is only a cache: it is rebuilt from the Minari data, with a warning on
the `activerl.tasks.dataset_store` logger, and never stops a run.

A subsample of a full dataset (`load_or_subsample`, the paper's `-30` tasks) is stored as a
dataset of its own, its metadata the full one's and how it was derived. A generated dataset is
checked for the row layout its task expects (`check_row_layout`), and written with its
generation's record (`write_generated`): the episodes' outcomes, kept beside the checked metadata
fields, and the shards it was made from removed once it is stored.

Two processes that need the same missing dataset (two sweeps on tasks of one maze) take turns on
a lock file under `<root>/.locks`: the first generates and writes it, the second then reads it
rather than generating it again.
"""

from __future__ import annotations

import logging
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from activerl.datasets import minari_io
from activerl.datasets.cache import minari_root
from activerl.datasets.minari_io import DataFileError
from activerl.datasets.transforms import subsample_episodes
from activerl.datasets.transitions import FIELDS, Transitions
from activerl.files import atomic_write_with, file_lock

if TYPE_CHECKING:
    import gymnasium as gym

    from activerl.tasks.base import ReferenceReturns

FLAT_CACHE = "activerl-flat.npz"
_log = logging.getLogger(__name__)


def size_seed_suffix(num_samples: int, default_samples: int, seed: int) -> str:
    """"" for the default size and seed 0, else "-n<N>-s<S>" (part of the dataset id)."""
    return "" if num_samples == default_samples and seed == 0 else f"-n{num_samples}-s{seed}"


def dataset_ids(stem: str, num_samples: int, default_samples: int, seed: int,
                derived: str | None = None) -> tuple[str, str]:
    """(the full dataset's id, the id of the data the task starts from): `activerl/<stem><suffix>-v0`,
    and for data derived from it (`derived`: "30" for the 30% subsample, a pruned region's name)
    `activerl/<stem>-<derived><suffix>-v0`, else the full id again (suffix: `size_seed_suffix`)."""
    suffix = size_seed_suffix(num_samples, default_samples, seed)
    full = f"activerl/{stem}{suffix}-v0"
    return full, full if derived is None else f"activerl/{stem}-{derived}{suffix}-v0"


def checked_num_samples(num_samples: int | None, default_samples: int) -> int:
    """A task's dataset size: `num_samples` (`default_samples` if None), a ValueError if not positive."""
    n = default_samples if num_samples is None else int(num_samples)
    if n <= 0:
        raise ValueError(f"Expect `num_samples` to be positive, actually: {num_samples}")
    return n


def make_command(task_name: str, dataset_id: str, root: Path) -> str:
    """The remedy for an unusable dataset: the `activerl data make` command that deletes and makes
    it again (with the size and seed its id carries, and ACTIVERL_DATA_DIR if `root` is not the
    default store); a root outside any data directory gets the directory to delete instead."""
    directory = minari_io.dataset_path(dataset_id, root)
    command = f"activerl data make {task_name}"
    suffix = re.search(r"-n(\d+)-s(\d+)-v\d+$", dataset_id)
    if suffix:
        command += f" --num-samples {suffix[1]} --seed {suffix[2]}"
    root = Path(root)
    if root != minari_root():
        if root.name != "minari":
            return f"delete {directory} and generate it again"
        command = f"ACTIVERL_DATA_DIR={root.parent} {command}"
    return f"run `{command} --force` to delete {directory} and generate it again"


def check_metadata(dataset_id: str, root: Path, expected: dict, task_name: str) -> None:
    """Fail with a DataFileError naming the field and the command that makes the dataset again, if
    the stored dataset was made otherwise."""
    meta = minari_io.read_sidecar(dataset_id, root)["metadata"]
    path = minari_io.dataset_path(dataset_id, root) / minari_io.SIDECAR
    for key, value in expected.items():
        if meta.get(key) != value:
            raise DataFileError(path, f"field `metadata.{key}` is {meta.get(key)!r}, task {task_name} "
                                      f"expects {value!r}", make_command(task_name, dataset_id, root))


def load_or_generate(dataset_id: str, root: Path, metadata: dict, task_name: str,
                     generate: Callable[[], Transitions],
                     write: Callable[[Transitions, str, dict], None]) -> Transitions:
    """The stored dataset if its metadata matches; else `generate()`, `write(t, id, metadata)`, t.

    A stored dataset that is damaged or made otherwise raises DataFileError (module docstring)."""
    with _dataset_lock(dataset_id, root):
        if minari_io.dataset_exists(dataset_id, root):
            try:
                check_metadata(dataset_id, root, metadata, task_name)
                return read_dataset(dataset_id, root)
            except DataFileError as e:
                raise e.with_remedy(make_command(task_name, dataset_id, root)) from e
        t = generate()
        write(t, dataset_id, metadata)
        _write_flat(t, dataset_id, root)
        return t


class ShardGeneratedData:
    """`full_dataset` for a task whose own generator makes its data in shards (antmaze, roundabout,
    Go1): the stored dataset, or on first use a generation by `workers` processes (a stopped one
    resumes from its shards), written and kept. The task supplies `full_dataset_id`, `data_root`,
    `name`, `_generator_metadata()`, `_run_generator(progress, workers) -> (rows, summary)` and
    `_write(rows, dataset_id, metadata)`; `_checked` may refuse rows of the wrong layout."""

    # per instance once set (a task instance keeps its loaded data)
    _full: Transitions | None = None
    _summary: dict | None = None  # the last generation's outcome tally, stored beside its data

    def _checked(self, t: Transitions, dataset_id: str) -> Transitions:
        return t

    def _generate(self, progress: bool, workers: int) -> Transitions:
        from activerl.progress import progress_for

        with progress_for(self.name, progress) as p:
            t, self._summary = self._run_generator(p, workers)
        return t

    def full_dataset(self, progress: bool = True, workers: int = 1) -> Transitions:
        """The generated data (generated on first use by `workers` processes, and written)."""
        if self._full is None:
            t = load_or_generate(self.full_dataset_id, self.data_root, self._generator_metadata(), self.name,
                                 lambda: self._generate(progress, workers), self._write)
            self._full = self._checked(t, self.full_dataset_id)
        return self._full


def load_or_subsample(dataset_id: str, root: Path, metadata: dict, task_name: str, full_dataset_id: str,
                      full: Callable[[], Transitions], fraction: float, seed: int,
                      write: Callable[[Transitions, str, dict], None]) -> Transitions:
    """`load_or_generate` for a subsample of the full data (`full()`, stored as `full_dataset_id`
    with `metadata`): a seeded `fraction` of its episodes, whole (`subsample_episodes`), stored
    with the full data's metadata and how it was derived."""
    meta = {**metadata, "subsample_fraction": fraction, "subsample_seed": seed,
            "derived_from": full_dataset_id}
    return load_or_generate(dataset_id, root, meta, task_name,
                            lambda: subsample_episodes(full(), fraction, seed=seed), write)


def check_row_layout(t: Transitions, dataset_id: str, root: Path, task_name: str, obs_dim: int, sim_dim: int,
                     observer: str, obs_layout: str, sim_layout: str | None = None) -> Transitions:
    """`t` if each row holds (obs_dim,) observations and (sim_dim,) simulator states, else a ValueError
    naming the dataset, the shapes it holds, what `observer` (the task or its env) expects
    (`obs_layout`, and `sim_layout` where given: what the values are) and the command that makes it
    again."""
    obs, sims = np.shape(t.observations), None if t.sim_states is None else np.shape(t.sim_states)
    if obs[1:] != (obs_dim,) or sims is None or sims[1:] != (sim_dim,):
        states = f"({sim_dim},)" + ("" if sim_layout is None else f" = {sim_layout}")
        raise ValueError(f"{dataset_id} under {root}: observations {obs[1:]} and simulator states "
                         f"{None if sims is None else sims[1:]} per row, but {observer} observes "
                         f"({obs_dim},) = {obs_layout} with {states} states; regenerate it "
                         f"(`activerl data make {task_name} --force`)")
    return t


def write_generated(t: Transitions, dataset_id: str, root: Path, env: gym.Env, nq: int, metadata: dict,
                    description: str, reference: ReferenceReturns | None, episodes_run: dict | None = None,
                    shard_dir: Path | None = None, mid_episode_terminals: bool = False) -> None:
    """Write `t` as `dataset_id` (`minari_io.write_minari`, overwriting) with `env`'s spaces and spec,
    `reference`'s returns as Minari's reference scores (None: not measured yet), and the generation's
    `episodes_run` (its episodes' outcomes) beside `metadata`'s fields: a record, not a setting, so
    never checked on load. Then removes `shard_dir`: the shards are not needed once it is stored."""
    if episodes_run:
        metadata = {**metadata, "episodes_run": episodes_run}
    minari_io.write_minari(
        t, dataset_id, root, observation_space=env.observation_space, action_space=env.action_space, nq=nq,
        env_spec=env.env_spec(), metadata=metadata, description=description,
        ref_min_score=None if reference is None else reference.random,
        ref_max_score=None if reference is None else reference.expert, overwrite=True,
        mid_episode_terminals=mid_episode_terminals)
    if shard_dir is not None:
        shutil.rmtree(shard_dir, ignore_errors=True)


def _dataset_lock(dataset_id: str, root: Path):
    """An exclusive lock on this dataset id, so one process generates it while others wait."""
    return file_lock(Path(root) / ".locks" / (dataset_id.replace("/", "__") + ".lock"))


def read_dataset(dataset_id: str, root: Path) -> Transitions:
    """The dataset's arrays, from the flat cache when it matches the Minari data's digest.

    The Minari files are checked against `activerl.json` either way (DataFileError naming the
    file); a flat cache that cannot be read or does not match is rebuilt from them, logged.
    """
    sidecar = minari_io.read_sidecar(dataset_id, root)
    flat = minari_io.dataset_path(dataset_id, root) / FLAT_CACHE
    if flat.is_file():
        t, problem = _read_flat(flat, sidecar["sha256"])
        if t is not None:
            minari_io.verify_files(dataset_id, root, sidecar)  # not read, but what Minari users load
            return t
        _log.warning("%s %s; rebuilding it from the Minari data", flat, problem)
    t = minari_io.read_minari(dataset_id, root)
    _write_flat(t, dataset_id, root)
    return t


def _read_flat(flat: Path, sha256: str) -> tuple[Transitions | None, str]:
    """(the cache's Transitions, "") if it reads and its arrays match `sha256`, else (None, why not)."""
    try:
        with np.load(flat) as z:
            arrays = {k: z[k] for k in z.files}
        t = Transitions(**arrays, source=str(flat))
    # A damaged zip raises from anywhere in zipfile, zlib or numpy's header parser (BadZipFile,
    # EOFError, ValueError, ...): for a cache, each means the same, rebuild it.
    except Exception as e:
        return None, f"cannot be read ({type(e).__name__}: {e})"
    if minari_io.transitions_digest(t) != sha256:
        return None, f"does not match the `sha256` in {minari_io.SIDECAR}"
    return t, ""


def _write_flat(t: Transitions, dataset_id: str, root: Path) -> None:
    arrays = {f: getattr(t, f) for f in (*FIELDS, "episode_ids")}
    if t.sim_states is not None:
        arrays["sim_states"] = t.sim_states
    atomic_write_with(minari_io.dataset_path(dataset_id, root) / FLAT_CACHE, lambda p: np.savez(p, **arrays))
