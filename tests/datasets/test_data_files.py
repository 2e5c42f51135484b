"""Damaged dataset files: one DataFileError naming the file and the command; a damaged cache is rebuilt."""

from __future__ import annotations

import json
import logging
import pickle
import shutil

import numpy as np
import pytest

from activerl.cli import main
from activerl.datasets import minari_io
from activerl.datasets.minari_io import DataFileError
from activerl.tasks import get_task
from activerl.tasks.dataset_store import FLAT_CACHE

TASK, N = "maze2d-umaze", 2000
COMMAND = f"activerl data make {TASK} --num-samples {N} --seed 0 --force"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A data directory holding the tiny dataset of TASK, made once: (directory, its digest)."""
    root = tmp_path_factory.mktemp("pristine")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ACTIVERL_DATA_DIR", str(root))
        t = get_task(TASK, num_samples=N).offline_dataset(progress=False)
    return root, minari_io.transitions_digest(t)


@pytest.fixture()
def store(pristine, tmp_path, monkeypatch):
    """A fresh copy of the pristine data directory, as ACTIVERL_DATA_DIR; returns the dataset dir."""
    shutil.copytree(pristine[0], tmp_path / "data")
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path / "data"))
    task = get_task(TASK, num_samples=N)
    return minari_io.dataset_path(task.dataset_id, task.data_root)


def _load():
    return get_task(TASK, num_samples=N).offline_dataset(progress=False)


def _flip(path, start_fraction: float, n: int) -> None:
    data = bytearray(path.read_bytes())
    start = int(len(data) * start_fraction)
    for i in range(start, min(start + n, len(data))):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _assert_names(e: DataFileError, path) -> None:
    assert isinstance(e, ValueError)
    assert e.path == path and str(e).startswith(f"{path}: ")
    assert f"`{COMMAND}`" in str(e) and "\n" not in str(e)


H5 = "data/main_data.hdf5"


@pytest.mark.parametrize("damage", ["flip 4 KB at 0%", "flip 4 KB at 50%", "flip 64 KB at 30%",
                                    "truncate to 60%"])
def test_damaged_minari_file_is_named_with_the_command(store, damage):
    h5 = store / H5
    if damage.startswith("flip"):
        _, size, _, _, at = damage.split()
        _flip(h5, int(at[:-1]) / 100, int(size) * 1024)
    else:
        h5.write_bytes(h5.read_bytes()[: int(0.6 * h5.stat().st_size)])
    with pytest.raises(DataFileError) as info:
        _load()  # the flat cache is intact: the Minari file is checked all the same
    _assert_names(info.value, h5)
    (store / FLAT_CACHE).unlink()
    with pytest.raises(DataFileError) as info:
        _load()
    _assert_names(info.value, h5)


@pytest.mark.parametrize("at", [0.0, 0.3, 0.6])
def test_damaged_minari_file_without_recorded_checksums_is_named(store, at):
    # Datasets written before `files` existed: what h5py raises (KeyError, OSError, ...) or the
    # arrays' digest catches becomes the same one error.
    sidecar = store / minari_io.SIDECAR
    meta = json.loads(sidecar.read_text())
    del meta["files"]
    sidecar.write_text(json.dumps(meta))
    (store / FLAT_CACHE).unlink()
    _flip(store / H5, at, 64 * 1024)
    with pytest.raises(DataFileError) as info:
        _load()
    _assert_names(info.value, store / H5)


def test_damaged_sidecar_is_named(store):
    sidecar = store / minari_io.SIDECAR
    sidecar.write_bytes(sidecar.read_bytes()[:100])
    with pytest.raises(DataFileError, match="is not valid JSON") as info:
        _load()
    _assert_names(info.value, sidecar)


def test_missing_minari_metadata_file_is_named(store):
    (store / "data" / "metadata.json").unlink()
    with pytest.raises(DataFileError, match="is missing") as info:
        _load()
    _assert_names(info.value, store / "data" / "metadata.json")


@pytest.mark.parametrize("damage", ["flip 4 KB", "truncate", "not a zip", "changed array"])
def test_damaged_flat_cache_is_rebuilt(store, pristine, damage, caplog):
    flat = store / FLAT_CACHE
    if damage == "flip 4 KB":
        _flip(flat, 0.5, 4096)
    elif damage == "truncate":
        flat.write_bytes(flat.read_bytes()[: flat.stat().st_size // 2])
    elif damage == "not a zip":
        flat.write_bytes(b"\0" * 1000)
    else:  # a valid file whose arrays differ: only the digest sees it
        with np.load(flat) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["actions"][7, 0] += 0.25
        np.savez(flat, **arrays)
    with caplog.at_level(logging.WARNING, logger="activerl.tasks.dataset_store"):
        t = _load()
    assert minari_io.transitions_digest(t) == pristine[1]
    assert t.source.endswith("main_data.hdf5")  # read from the Minari file, not the cache
    assert [r.getMessage() for r in caplog.records if str(flat) in r.getMessage() and "rebuilding" in
            r.getMessage()]
    again = _load()  # the rebuilt cache is used
    assert again.source == str(flat) and minari_io.transitions_digest(again) == pristine[1]


def test_cli_prints_one_line_and_the_command_repairs(store, capsys):
    _flip(store / H5, 0.5, 4096)
    assert main(["data", "make", TASK, "--num-samples", str(N)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(store / H5) in err and COMMAND in err
    assert main(COMMAND.split()[1:]) == 0
    assert minari_io.transitions_digest(_load()) == minari_io.transitions_digest(
        minari_io.read_minari(get_task(TASK, num_samples=N).dataset_id, store.parents[1]))


def test_error_keeps_its_fields_through_pickle(tmp_path):
    e = DataFileError(tmp_path / "x.hdf5", "is truncated", "run `activerl data make T --force`")
    back = pickle.loads(pickle.dumps(e))
    assert str(back) == str(e) and back.path == e.path and isinstance(back, ValueError)
