"""Flat `Transitions` <-> Minari datasets on disk.

This is the one place that maps Minari's fields to activerl's:

| Minari (per episode, T steps)      | activerl (flat rows)                                   |
|------------------------------------|--------------------------------------------------------|
| observations [T + 1]               | observations = obs[:T], next_observations = obs[1:]    |
| actions [T], rewards [T]           | actions, rewards                                       |
| terminations [T]                   | terminals (cuts bootstrapping)                         |
| truncations [T]                    | timeouts (ends the episode only)                       |
| infos/qpos, infos/qvel [T + 1]     | sim_states = concat(qpos, qvel)[:T]                    |
| infos/episode_id [T + 1]           | episode_ids (the source dataset's ids, kept on derive) |

The last row of infos/qpos and infos/qvel (the state after the final step) is NaN: `Transitions`
carry the simulator state at `observations` only. Minari clients (d3rlpy's included) never
read it.

Writing goes to a temporary directory under the same root, then one `os.replace` moves the
dataset into place, so an interrupted write leaves nothing behind. Next to Minari's `data/`
directory, `activerl.json` records how the data was made, a SHA-256 of the arrays and, under
`files`, the size and SHA-256 of each file Minari wrote. Both are checked on every read: a
changed, truncated or damaged file raises one `DataFileError` naming the file, never a raw h5py
error, and is never silently used. The file check costs one pass of SHA-256: 0.4 s for the 219 MB
HDF5 file of a 2M-transition maze2d-medium dataset (2 shared cores), where loading and checking its
flat cache takes 0.8 s and writing it 28 s. Datasets written before `files` existed are checked by
their arrays' digest alone, whenever their HDF5 file is read.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import uuid
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import h5py
import numpy as np

from activerl.datasets.transitions import Transitions
from activerl.files import atomic_write_json

SIDECAR = "activerl.json"
FORMAT_VERSION = 1  # `files` was added later, optional: readers of version 1 ignore it
_H5_ERRORS = (OSError, KeyError, ValueError, TypeError, RuntimeError, IndexError)  # h5py on a damaged file


class DataFileError(ValueError):
    """A stored dataset file that cannot be used: corrupt, truncated, changed since it was written,
    or made by other settings. `path` names the file, `problem` what is wrong with it, and `remedy`
    how to make it again: this module says which directory to delete; `activerl.tasks.dataset_store`
    names the `activerl data make` command of the task the dataset belongs to."""

    def __init__(self, path: str | os.PathLike, problem: str, remedy: str = ""):
        super().__init__(str(path), problem, remedy)  # all three, so the error pickles
        self.path, self.problem, self.remedy = Path(path), problem, remedy

    def __str__(self) -> str:
        return f"{self.path}: {self.problem}" + (f"; {self.remedy}" if self.remedy else "")

    def with_remedy(self, remedy: str) -> DataFileError:
        return DataFileError(self.path, self.problem, remedy)


def _delete_to_regenerate(dataset_id: str, root: str | os.PathLike) -> str:
    return f"delete {dataset_path(dataset_id, root)} and generate it again"


def dataset_path(dataset_id: str, root: str | os.PathLike) -> Path:
    """Minari's layout: `<root>/<namespace>/<name>-vN/` (the id's slashes become directories)."""
    return Path(root) / dataset_id


def dataset_exists(dataset_id: str, root: str | os.PathLike) -> bool:
    return (dataset_path(dataset_id, root) / SIDECAR).is_file()


def file_digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _file_records(directory: Path) -> dict[str, dict]:
    """{relative path: {"bytes", "sha256"}} of every file under `directory` (Minari's files)."""
    return {p.relative_to(directory).as_posix(): {"bytes": p.stat().st_size, "sha256": file_digest(p)}
            for p in sorted(directory.rglob("*")) if p.is_file()}


def verify_files(dataset_id: str, root: str | os.PathLike, sidecar: dict) -> None:
    """Check each file that `sidecar["files"]` records for its size and SHA-256 (DataFileError)."""
    directory = dataset_path(dataset_id, root)
    files = sidecar.get("files", {})
    if not isinstance(files, dict) or not all(isinstance(r, dict) and {"bytes", "sha256"} <= r.keys()
                                              for r in files.values()):
        raise DataFileError(directory / SIDECAR, "field `files` is not {path: {bytes, sha256}}",
                            _delete_to_regenerate(dataset_id, root))
    for rel, record in files.items():
        path = directory / rel
        if not path.is_file():
            raise DataFileError(path, "is missing", _delete_to_regenerate(dataset_id, root))
        size = path.stat().st_size
        if size != record["bytes"]:
            raise DataFileError(path, f"has {size} bytes where {SIDECAR} records {record['bytes']} "
                                      f"(truncated or changed)", _delete_to_regenerate(dataset_id, root))
        if file_digest(path) != record["sha256"]:
            raise DataFileError(path, f"its SHA-256 differs from `files.{rel}.sha256` in {SIDECAR} "
                                      f"(corrupt or changed since it was written)",
                                _delete_to_regenerate(dataset_id, root))


def transitions_digest(t: Transitions) -> str:
    """SHA-256 over every array of `t` (dtype, shape and bytes), field by field."""
    h = hashlib.sha256()
    arrays = [t.observations, t.actions, t.rewards, t.next_observations, t.terminals, t.timeouts,
              t.episode_ids]
    if t.sim_states is not None:
        arrays.append(t.sim_states)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _episodes(t: Transitions) -> list[tuple[int, int]]:
    ids = t.episode_ids
    change = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    starts = np.concatenate([[0], change]).astype(np.int64)
    ends = np.concatenate([change, [len(ids)]]).astype(np.int64)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _check_episode(t: Transitions, s: int, e: int, mid_episode_terminals: bool = False) -> None:
    ep = int(t.episode_ids[s])
    if not np.array_equal(t.next_observations[s:e - 1], t.observations[s + 1:e]):
        differs = np.any(t.next_observations[s:e - 1] != t.observations[s + 1:e], axis=1)
        bad = s + int(np.flatnonzero(differs)[0])
        raise ValueError(f"{t.source}: episode {ep} is not a chain: `next_observations[{bad}]` differs "
                         f"from `observations[{bad + 1}]`; Minari stores T+1 observations per episode")
    ends = t.terminals[s:e] | t.timeouts[s:e]
    if not ends[-1]:
        raise ValueError(f"{t.source}: episode {ep} (rows {s}..{e - 1}) does not end with `terminals` "
                         f"or `timeouts`; close it before writing")
    inner = t.timeouts[s:e - 1] if mid_episode_terminals else ends[:-1]
    if inner.any():
        bad = s + int(np.flatnonzero(inner)[0])
        raise ValueError(f"{t.source}: row {bad} ends episode {ep} (`terminals`/`timeouts`) but "
                         f"`episode_ids` continues it")


@contextlib.contextmanager
def _minari_path(path: Path):
    """Point Minari at `path` for the duration (it reads MINARI_DATASETS_PATH on every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def write_minari(t: Transitions, dataset_id: str, root: str | os.PathLike, *,
                 observation_space: gym.Space, action_space: gym.Space, nq: int | None = None,
                 env_spec: gym.envs.registration.EnvSpec | None = None,
                 metadata: dict[str, Any] | None = None, description: str = "",
                 ref_min_score: float | None = None, ref_max_score: float | None = None,
                 overwrite: bool = False, mid_episode_terminals: bool = False) -> Path:
    """Write `t` as the Minari dataset `dataset_id` under `root`; returns its directory.

    mid_episode_terminals: terminals may mark rows inside an episode (D4RL's antmaze stream: the
    goal rows are relabelled terminal and the ant walks on); timeouts still only end one.
    nq: how many leading columns of `sim_states` are qpos (required when `sim_states` is set).
    metadata: JSON-able facts about how the data was made, stored in `activerl.json`.
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    root = Path(root)
    final = dataset_path(dataset_id, root)
    if final.exists() and not overwrite:
        raise FileExistsError(f"dataset {dataset_id!r} already exists at {final}; pass overwrite=True")
    if len(t) == 0:
        raise ValueError(f"{t.source}: refusing to write an empty dataset as {dataset_id!r}")
    if t.sim_states is not None and (nq is None or not 0 < nq < t.sim_states.shape[1]):
        raise ValueError(f"write_minari({dataset_id!r}): `nq` must split sim_states of width "
                         f"{t.sim_states.shape[1]} into qpos and qvel, got {nq}")
    buffers = []
    for k, (s, e) in enumerate(_episodes(t)):
        _check_episode(t, s, e, mid_episode_terminals)
        obs = np.concatenate([t.observations[s:e], t.next_observations[e - 1:e]])
        ids = np.full(e - s + 1, t.episode_ids[s], np.int64)
        infos: dict[str, np.ndarray] = {"episode_id": ids}
        if t.sim_states is not None:
            pad = np.full((1, t.sim_states.shape[1]), np.nan)
            sim = np.concatenate([t.sim_states[s:e], pad])
            infos["qpos"], infos["qvel"] = sim[:, :nq], sim[:, nq:]
        buffers.append(EpisodeBuffer(
            id=k, observations=obs, actions=t.actions[s:e], rewards=t.rewards[s:e],
            terminations=t.terminals[s:e], truncations=t.timeouts[s:e], infos=infos))

    root.mkdir(parents=True, exist_ok=True)
    tmp_root = root / f".tmp-{uuid.uuid4().hex}"
    try:
        with _minari_path(tmp_root), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Minari warns about every optional field left out
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=buffers, env=env_spec,
                observation_space=observation_space, action_space=action_space,
                algorithm_name="activerl", author="activerl", author_email="none",
                code_permalink="activerl", description=description or dataset_id,
                ref_min_score=ref_min_score, ref_max_score=ref_max_score)
        staged = dataset_path(dataset_id, tmp_root)
        files = _file_records(staged)
        atomic_write_json(staged / SIDECAR, {
            "format_version": FORMAT_VERSION,
            "dataset_id": dataset_id,
            "num_transitions": len(t),
            "num_episodes": len(buffers),
            "obs_dim": t.obs_dim,
            "act_dim": t.act_dim,
            "nq": nq,
            "has_sim_states": t.sim_states is not None,
            "sha256": transitions_digest(t),
            "files": files,
            "metadata": metadata or {},
        })
        _copy_namespace_metadata(dataset_id, tmp_root, root)
        final.parent.mkdir(parents=True, exist_ok=True)
        old = None
        if final.exists():
            old = final.with_name(f".old-{uuid.uuid4().hex}-{final.name}")
            os.replace(final, old)
        os.replace(staged, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return final


def _copy_namespace_metadata(dataset_id: str, tmp_root: Path, root: Path) -> None:
    """Minari keeps a `namespace_metadata.json` per namespace directory; carry it over once."""
    parts = dataset_id.split("/")[:-1]
    for depth in range(1, len(parts) + 1):
        rel = Path(*parts[:depth]) / "namespace_metadata.json"
        src, dst = tmp_root / rel, root / rel
        if src.is_file() and not dst.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(dst, json.loads(src.read_text()))


def read_sidecar(dataset_id: str, root: str | os.PathLike) -> dict:
    path = dataset_path(dataset_id, root) / SIDECAR
    if not path.is_file():
        raise FileNotFoundError(f"no dataset {dataset_id!r}: {path} is missing")
    remedy = _delete_to_regenerate(dataset_id, root)
    try:
        meta = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataFileError(path, f"is not valid JSON ({e})", remedy) from e
    if not isinstance(meta, dict):
        raise DataFileError(path, f"holds a {type(meta).__name__}, not a JSON object", remedy)
    for key in ("format_version", "num_transitions", "sha256", "nq", "has_sim_states"):
        if key not in meta:
            raise DataFileError(path, f"field `{key}` is missing", remedy)
    if meta["format_version"] != FORMAT_VERSION:
        raise DataFileError(path, f"field `format_version` is {meta['format_version']}, this activerl "
                                  f"reads {FORMAT_VERSION}", remedy)
    return meta


def read_minari(dataset_id: str, root: str | os.PathLike, verify: bool = True) -> Transitions:
    """Load a dataset written by `write_minari` as flat Transitions.

    verify: first check the files against the sizes and SHA-256s `activerl.json` records, and the
    arrays read against its `sha256` (off only to see what a structural check says of a changed
    file). Any damage raises `DataFileError` naming the file.
    """
    meta = read_sidecar(dataset_id, root)
    remedy = _delete_to_regenerate(dataset_id, root)
    h5_path = dataset_path(dataset_id, root) / "data" / "main_data.hdf5"
    if not h5_path.is_file():
        raise DataFileError(h5_path, "is missing", remedy)
    if verify:
        verify_files(dataset_id, root, meta)
    try:
        parts = _read_episodes(h5_path, meta["has_sim_states"])
    except DataFileError as e:
        raise e.with_remedy(remedy) from e
    except _H5_ERRORS as e:
        raise DataFileError(h5_path, f"cannot be read (corrupt or truncated?): {type(e).__name__}: {e}",
                            remedy) from e
    if not parts["obs"]:
        raise DataFileError(h5_path, "holds no episodes", remedy)
    t = Transitions(
        observations=np.concatenate(parts["obs"]).astype(np.float32, copy=False),
        actions=np.concatenate(parts["actions"]).astype(np.float32, copy=False),
        rewards=np.concatenate(parts["rewards"]).astype(np.float32, copy=False),
        next_observations=np.concatenate(parts["next_obs"]).astype(np.float32, copy=False),
        terminals=np.concatenate(parts["terminals"]).astype(bool, copy=False),
        timeouts=np.concatenate(parts["timeouts"]).astype(bool, copy=False),
        episode_ids=np.concatenate(parts["episode_ids"]).astype(np.int64, copy=False),
        sim_states=np.concatenate(parts["sim"]).astype(np.float64, copy=False) if parts["sim"] else None,
        source=str(h5_path),
    )
    if len(t) != meta["num_transitions"]:
        raise DataFileError(h5_path, f"holds {len(t)} transitions but {SIDECAR} field `num_transitions` "
                                     f"says {meta['num_transitions']}", remedy)
    if verify and transitions_digest(t) != meta["sha256"]:
        raise DataFileError(h5_path, f"arrays do not match the `sha256` recorded in {SIDECAR} "
                                     f"(file changed or corrupt)", remedy)
    return t


def _read_episodes(h5_path: Path, has_sim_states: bool) -> dict[str, list[np.ndarray]]:
    """Each episode's rows of Minari's HDF5 file, field by field (the module docstring's table)."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in
                                          ("obs", "next_obs", "actions", "rewards", "terminals",
                                           "timeouts", "episode_ids", "sim")}
    with h5py.File(h5_path, "r") as f:
        names = sorted((k for k in f.keys() if k.startswith("episode_")), key=lambda k: int(k[8:]))
        for name in names:
            g = f[name]
            where = f"`{name}`"
            obs = _field(g, "observations", where)
            actions = _field(g, "actions", where)
            n = len(actions)
            if len(obs) != n + 1:
                raise DataFileError(h5_path, f"{where}/observations has {len(obs)} rows, expected {n + 1} "
                                             f"(actions has {n})")
            ep = {"rewards": _field(g, "rewards", where), "terminals": _field(g, "terminations", where),
                  "timeouts": _field(g, "truncations", where),
                  "episode_ids": _field(g, "infos/episode_id", where)[:n]}
            for key, arr in ep.items():
                if len(arr) < n or (key != "episode_ids" and len(arr) != n):
                    raise DataFileError(h5_path, f"{where}: field `{key}` has {len(arr)} rows, expected {n}")
            parts["obs"].append(obs[:-1])
            parts["next_obs"].append(obs[1:])
            parts["actions"].append(actions)
            for key, arr in ep.items():
                parts[key].append(arr)
            if has_sim_states:
                qpos = _field(g, "infos/qpos", where)
                qvel = _field(g, "infos/qvel", where)
                if len(qpos) != n + 1 or len(qvel) != n + 1:
                    raise DataFileError(h5_path, f"{where}: `infos/qpos` / `infos/qvel` have {len(qpos)} / "
                                                 f"{len(qvel)} rows, expected {n + 1}")
                parts["sim"].append(np.concatenate([qpos[:-1], qvel[:-1]], axis=1))
    return parts


def _field(group: h5py.Group, key: str, where: str) -> np.ndarray:
    if key not in group:
        raise DataFileError(group.file.filename, f"{where}: field `{key}` is missing")
    return group[key][()]
