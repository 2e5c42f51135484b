"""`activerl sweep` on a local Ray (tiny configs): two trials sharing an offline phase give the
metrics of a plain run while a failing third is reported; a killed sweep started again resumes
its unfinished trial from its last epoch. The workers are not pinned here, so
that their floats are those of this (unpinned) test process: XLA's depend on the usable cores.

Pinning itself is checked on its own (`test_pin_process_pins_every_thread`)."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("ray")

from activerl.experiment.grid import Trial, load_grid  # noqa: E402
from activerl.experiment.loop import run_experiment  # noqa: E402
from activerl.experiment.ray_sweep import run_ray_sweep, shared_key  # noqa: E402
from activerl.experiment.run_dir import RunDir, run_path_for, without_wall_clock  # noqa: E402

pytestmark = pytest.mark.slow

TINY_GRID = """
seeds = [0]

[variants.tiny]
epochs = 2
steps_per_epoch = 150
offline_steps = 60
learner_steps_per_epoch = 40
model_fit_steps = 40
model_refit_steps = 20
eval_episodes = 2
num_samples = 4000
train_chunk = 20
learner_config = { hidden_dims = [32, 32], batch_size = 32 }
model_config = { hidden = 32, embed_dim = 8, num_members = 3, batch_size = 32 }

[[trials]]
tasks = ["maze2d-medium-easy"]
methods = ["finetune", "active"]
variants = ["tiny"]
"""


comparable = without_wall_clock


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    path = tmp_path_factory.mktemp("grid") / "tiny.toml"
    path.write_text(TINY_GRID)
    return path


def metrics_of(runs_dir, cfg):
    return comparable(RunDir(run_path_for(runs_dir, cfg)).read_metrics())


def test_trials_share_the_offline_phase_match_a_plain_run_and_a_failure_is_reported(grid, tmp_path):
    trials = list(load_grid(grid).trials)
    assert len(trials) == 2 and shared_key(trials[0].config) == shared_key(trials[1].config)
    # a third trial whose run directory was written by another config: it fails when it opens it
    bad = Trial(dataclasses.replace(trials[1].config, seed=1), ("tiny",))
    RunDir(run_path_for(tmp_path / "ray", bad.config)).write_config(
        dataclasses.replace(bad.config, eval_episodes=3).to_dict())
    outcome = run_ray_sweep([*trials, bad], tmp_path / "ray", workers=2, pin=False)
    assert sorted(outcome.finished) == sorted(t.label for t in trials)
    assert list(outcome.failed) == [bad.label] and "different config" in outcome.failed[bad.label]
    cache = tmp_path / "ray" / "maze2d-medium-easy" / "_offline"
    offline = [p for p in cache.glob("learner-*") if p.is_dir()]
    assert len(offline) == 2  # one per seed, each trained once, by its prepare job
    for t in trials:
        plain = run_experiment(t.config, tmp_path / "plain")
        assert metrics_of(tmp_path / "ray", t.config) == comparable(plain), t.label
    again = run_ray_sweep(trials, tmp_path / "ray", workers=2, pin=False)  # all done: Ray not started
    assert sorted(again.skipped) == sorted(t.label for t in trials) and not again.finished


def kill_tree(proc):
    """SIGKILL the driver and every process under it, and wait until all are gone. Ray's workers
    are not all in the driver's process group, and one left alive would finish the trial on its
    own before the second sweep looks at it."""
    import psutil

    try:
        tree = [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        tree = []
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    for p in tree:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    proc.wait()
    psutil.wait_procs(tree, timeout=30)


def test_killed_sweep_resumes(grid, tmp_path):
    trials = load_grid(grid).trials
    active = next(t for t in trials if t.config.method == "active")
    runs_dir = tmp_path / "runs"
    cmd = [sys.executable, "-m", "activerl.cli", "sweep", str(grid), "--runs-dir", str(runs_dir),
           "--workers", "1", "--methods", "active", "--no-progress", "--no-pin"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    metrics_path = RunDir(run_path_for(runs_dir, active.config)).metrics_path
    deadline = time.time() + 300
    try:
        while time.time() < deadline:  # kill once epoch 1 is written, before epoch 2
            if metrics_path.exists() and any(json.loads(line)["epoch"] == 1
                                             for line in metrics_path.read_text().splitlines() if line):
                break
            assert proc.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.2)
        else:
            pytest.fail("epoch 1 was not written in time")
    finally:
        kill_tree(proc)
    epochs = [json.loads(line)["epoch"] for line in metrics_path.read_text().splitlines() if line]
    assert epochs[-1] < active.config.epochs  # the kill left the trial unfinished
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "1 finished" in result.stdout
    machines = RunDir(run_path_for(runs_dir, active.config)).read_machines()
    assert [m["start_epoch"] for m in machines][-1] >= 1  # resumed, not started over
    plain = run_experiment(active.config, tmp_path / "plain")
    assert metrics_of(runs_dir, active.config) == comparable(plain)


def test_pin_process_pins_every_thread():
    import threading

    from activerl.experiment.ray_sweep import pin_process

    core = sorted(os.sched_getaffinity(0))[-1]
    before = os.sched_getaffinity(0)
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()  # a thread that exists before the pinning, as Ray's do
    try:
        pin_process(core)
        for tid in os.listdir("/proc/self/task"):
            assert os.sched_getaffinity(int(tid)) == {core}
    finally:
        stop.set()
        thread.join()
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), before)


def test_claim_core_gives_each_claimant_its_own_core_until_none_is_free(tmp_path):
    from activerl.experiment.ray_sweep import claim_core

    cores = sorted(os.sched_getaffinity(0))
    held = [claim_core(tmp_path) for _ in cores]
    assert sorted(c for c, _ in held) == cores  # one each, no core twice
    assert claim_core(tmp_path) is None  # every core held: the next worker runs unpinned
    core, lock = held[0]
    lock.close()  # a worker that ends frees its core
    again = claim_core(tmp_path)
    assert again is not None and again[0] == core
    for _, lock in [*held[1:], again]:
        lock.close()
