"""Atomic writes: the file appears whole or not at all, whoever else writes it meanwhile."""

from __future__ import annotations

import numpy as np
import pytest

from activerl.files import LockBusyError, atomic_write_bytes, atomic_write_with, file_lock


def test_two_writers_of_one_file_do_not_collide(tmp_path):
    # The inner write runs while the outer one's temporary file exists: with one shared temporary
    # name the inner rename would take the outer's file away and the outer rename would fail.
    path = tmp_path / "data.npz"

    def outer(tmp):
        np.savez(tmp, x=np.arange(3))
        atomic_write_with(path, lambda inner_tmp: np.savez(inner_tmp, x=np.arange(5)))

    atomic_write_with(path, outer)
    with np.load(path) as z:
        np.testing.assert_array_equal(z["x"], np.arange(3))  # the last complete write wins
    assert [p.name for p in tmp_path.iterdir()] == ["data.npz"]


def test_failed_write_leaves_no_file(tmp_path):
    path = tmp_path / "figure.png"

    def fail(tmp):
        tmp.write_bytes(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write_with(path, fail)
    assert not list(tmp_path.iterdir())
    atomic_write_bytes(path, b"whole")
    assert path.read_bytes() == b"whole" and len(list(tmp_path.iterdir())) == 1


def test_a_held_lock_is_refused_without_waiting_by_another_process(tmp_path):
    import subprocess
    import sys

    lock = tmp_path / "run" / ".lock"
    holder = ("import sys, time; from activerl.files import file_lock\n"
              "with file_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", holder, str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(LockBusyError, match="in use here"):
            with file_lock(lock, wait=False, busy="in use here"):
                pass
    finally:
        proc.kill()
        proc.wait()
    with file_lock(lock, wait=False):  # released when its holder died
        pass
