"""Atomic file writes and pytree (de)serialisation shared by every saved object.

Nothing on disk is ever half-written: data goes to a temporary file next to `path` and is moved
into place with `os.replace`, which is atomic on POSIX file systems. The temporary name is unique
to each write, so two processes writing the same file (two sweeps making one shared dataset) do
not move each other's half-written file; the last complete write wins.
"""

from __future__ import annotations

import fcntl
import json
import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import flax.serialization
import jax
import numpy as np


def _temporary_name(path: Path) -> Path:
    """`<name>.<pid>-<random>.tmp<suffix>`: the suffix kept so np.savez does not append its own."""
    return path.with_name(f"{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    atomic_write_with(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def atomic_write_with(path: str | os.PathLike, write: Callable[[Path], None]) -> None:
    """Let `write(tmp_path)` produce the file (e.g. np.savez, savefig), then move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_name(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class LockBusyError(RuntimeError):
    """A `file_lock(..., wait=False)` found the lock held by another process."""


@contextmanager
def file_lock(path: str | os.PathLike, wait: bool = True, busy: str = "") -> Iterator[None]:
    """Hold an exclusive lock on the file `path` (created if missing) across processes; it is
    released when the block ends or the process dies, even if killed. Blocks until it is free,
    or with `wait=False` raises `LockBusyError` (saying `busy`) if another process holds it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise LockBusyError(busy or f"{path} is locked by another process") from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def read_json(path: str | os.PathLike) -> Any:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"expected a JSON file at {path}, found none")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON: {e}") from e


def read_jsonl(path: str | os.PathLike) -> list[Any]:
    """The JSON values of a .jsonl file, one per non-empty line ([] if there is no file)."""
    path = Path(path)
    if not path.exists():
        return []
    values = []
    for i, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: line {i} is not valid JSON: {e}") from e
    return values


def save_pytree(path: str | os.PathLike, tree: Any) -> None:
    """Serialise a pytree's arrays (msgpack). Static fields are not stored: rebuild a template."""
    host = jax.tree_util.tree_map(np.asarray, flax.serialization.to_state_dict(tree))
    atomic_write_bytes(path, flax.serialization.msgpack_serialize(host))


def load_pytree(path: str | os.PathLike, template: Any) -> Any:
    """Restore into `template` (an object of the same structure, e.g. made by `init`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        raw = flax.serialization.msgpack_restore(path.read_bytes())
        return flax.serialization.from_state_dict(template, raw)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"checkpoint {path} does not match the expected structure: {e}") from e
