"""Run a sweep's trials as Ray tasks: on this machine one single-threaded worker per core (a local
Ray, started and stopped here), or spread over a Ray cluster joined with `address`.

XLA uses a second core for almost nothing on 256-wide networks, so each worker is one process
with single-threaded XLA and BLAS, pinned to a core of its node that no other worker holds
(`claim_core`: a lock file per core in the node's temp directory, so this holds on a cluster's
nodes too, and two sweeps on one machine do not share a core; benchmarks/RESULTS.md,
"Throughput"). Trials that share an offline phase (task, learner, model and seed: the `_offline/`
cache) wait for one worker to train it; the cache entries are also locked across processes
(`loop.prepare_offline`), so two sweeps at once train each entry once. Finished trials are
skipped and unfinished ones resume from their last epoch checkpoint, so a killed sweep started
again goes on where it stopped; a failing trial is reported with its error and the others go on.

On a cluster every node must see the runs directory and the offline data cache
(`ACTIVERL_DATA_DIR`) at the same paths, on a filesystem they all mount: each worker checks this
at start, and the sweep stops with a message naming the node and the path it cannot see."""

from __future__ import annotations

import dataclasses
import fcntl
import os
import socket
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable
from pathlib import Path

from activerl.datasets.cache import DATA_DIR_ENV, data_dir
from activerl.experiment.config import ExperimentConfig
from activerl.experiment.grid import Trial
from activerl.experiment.run_dir import RunDir, run_path_for
from activerl.experiment.sweep import is_complete, twin_of
from activerl.machine import usable_cpus

# One thread per worker (measured: two single-threaded processes reach 1.4x one process, while
# XLA's own threads on the second core add almost nothing).
WORKER_ENV = {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
              "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class SharedStorageError(FileNotFoundError):
    """A worker cannot see the runs directory or the data cache the driver uses."""


@dataclasses.dataclass
class SweepOutcome:
    finished: list[str] = dataclasses.field(default_factory=list)  # run in this sweep, to the end
    skipped: list[str] = dataclasses.field(default_factory=list)  # complete before, or another's twin
    failed: dict[str, str] = dataclasses.field(default_factory=dict)  # label -> error


def shared_key(cfg: ExperimentConfig) -> tuple | None:
    """What a trial's offline phase depends on (None: it has none to share)."""
    from activerl.experiment.methods import get_method

    if not get_method(cfg.method).offline_data:
        return None
    return (cfg.task, cfg.learner, cfg.offline_key("learner"), cfg.model, cfg.offline_key("model"),
            cfg.agent.start.rule == "reach")


def pin_process(core: int) -> None:
    """Pin every thread of this process to `core` (sched_setaffinity(0) pins the calling thread
    only; Ray's threads exist already, and threads made later inherit their creator's mask)."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), {core})
        except (ProcessLookupError, PermissionError):  # a thread that ended meanwhile
            pass


def claim_core(lock_dir: str | os.PathLike | None = None):
    """(core, lock) for the first core this process may use whose lock file
    (`<lock_dir>/activerl-core-<k>.lock`, default the node's temp directory) no other process holds,
    the lock held until `lock` is closed or the process ends; None when every core is held."""
    lock_dir = Path(tempfile.gettempdir() if lock_dir is None else lock_dir)
    for core in sorted(os.sched_getaffinity(0)):
        lock = open(lock_dir / f"activerl-core-{core}.lock", "a")  # noqa: SIM115 (held for the process)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return core, lock
    return None


class TrialWorker:
    """A Ray actor: one process that runs trials one at a time (its jit caches kept between them).
    With `pin` it claims a free core of its node and pins itself there (unpinned if none is free)."""

    def __init__(self, pin: bool):
        self.core = self._lock = None
        if pin:
            claimed = claim_core()
            if claimed is not None:
                self.core, self._lock = claimed
                pin_process(self.core)
        self.host = socket.gethostname()

    def check_storage(self, tokens: dict[str, str]) -> str | None:
        for what, path in tokens.items():
            if not Path(path).is_file():
                return (f"node {self.host} cannot see the {what} ({Path(path).parent}: the sweep's "
                        f"token {Path(path).name} is missing there); on a Ray cluster the runs directory "
                        f"and {DATA_DIR_ENV} must be on a filesystem every node mounts, at the same path")
        return None

    def prepare(self, cfg_dict: dict, runs_dir: str) -> dict:
        from activerl.experiment.loop import prepare_offline

        t0 = time.time()
        prepare_offline(ExperimentConfig.from_dict(cfg_dict), runs_dir)
        return {"host": self.host, "seconds": time.time() - t0}

    def run(self, cfg_dict: dict, runs_dir: str) -> dict:
        from activerl.experiment.loop import run_experiment

        t0 = time.time()
        last = run_experiment(ExperimentConfig.from_dict(cfg_dict), runs_dir, resume=True)[-1]
        return {"host": self.host, "seconds": time.time() - t0, "epoch": last["epoch"],
                "score": last.get("score_mean")}


@dataclasses.dataclass
class _Job:
    kind: str  # "prepare" | "run"
    trial: Trial
    group: tuple | None

    @property
    def label(self) -> str:
        return self.trial.label if self.kind == "run" else f"offline phase of {self.trial.label}"


def _error_text(e: BaseException) -> str:
    cause = getattr(e, "cause", None)  # a RayTaskError carries the worker's exception
    if isinstance(cause, BaseException):
        return "".join(traceback.format_exception_only(type(cause), cause)).strip()
    return str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__


def _epoch(runs_dir: Path, cfg: ExperimentConfig) -> int | None:
    try:
        metrics = RunDir(run_path_for(runs_dir, cfg)).read_metrics()
    except (OSError, ValueError):
        return None
    return metrics[-1]["epoch"] if metrics else None


class _Display:
    """Trials done, running and failed, and each running trial's epoch (rich, or one line per event)."""

    def __init__(self, total: int, enabled: bool, log: Callable[[str], None]):
        self.total, self.enabled, self.log = total, enabled, log
        self.live = None
        if enabled:
            from rich.live import Live

            self.live = Live(self._render({}, 0, 0, 0), refresh_per_second=2, transient=False)
            self.live.start()

    def _render(self, running: dict, done: int, failed: int, skipped: int):
        from rich.table import Table

        t = Table(title=f"sweep: {done} done, {len(running)} running, {failed} failed, {skipped} skipped, "
                        f"{self.total - done - failed - skipped - len(running)} waiting, of {self.total}")
        t.add_column("running")
        t.add_column("epoch", justify="right")
        for label, epoch in running.items():
            t.add_row(label, "-" if epoch is None else str(epoch))
        return t

    def update(self, running: dict, done: int, failed: int, skipped: int) -> None:
        if self.live is not None:
            self.live.update(self._render(running, done, failed, skipped))

    def event(self, text: str) -> None:
        if self.live is not None:
            self.live.console.print(text)
        else:
            self.log(text)

    def close(self) -> None:
        if self.live is not None:
            self.live.stop()


def run_ray_sweep(trials: list[Trial], runs_dir: str | Path, workers: int | None = None,
                  address: str | None = None, pin: bool = True, progress: bool = False,
                  log: Callable[[str], None] = print) -> SweepOutcome:
    """Run every trial not yet complete on Ray; returns what finished, was skipped and failed."""
    import ray

    runs_dir = Path(runs_dir).resolve()
    runs_dir.mkdir(parents=True, exist_ok=True)
    outcome = SweepOutcome()
    pending: list[Trial] = []
    for t in trials:
        if is_complete(runs_dir, t.config):
            outcome.skipped.append(t.label)
            continue
        same = twin_of(runs_dir, t.config)
        if same is not None:
            outcome.skipped.append(t.label)
            log(f"same  {t.label} = {same.parent.name} seed {t.config.seed} (not run again)")
            continue
        pending.append(t)
    if not pending:
        return outcome

    env = {**WORKER_ENV, DATA_DIR_ENV: str(data_dir().resolve())}
    started_here = not ray.is_initialized()
    if started_here:
        # Ray's agents wait 30 s for each other by default; on a busy 2-core machine they start slower
        os.environ.setdefault("RAY_agent_register_timeout_ms", "180000")
        # Ray starts its workers at nice 15; ours are the sweep's whole work, and beside any other
        # job at nice 0 on their core they would get almost none of it
        os.environ.setdefault("RAY_worker_niceness", "0")
        if address is None:
            ray.init(num_cpus=workers or usable_cpus() or 1, include_dashboard=False, log_to_driver=False,
                     logging_level="WARNING", runtime_env={"env_vars": env})
        else:
            ray.init(address=address, log_to_driver=False, logging_level="WARNING",
                     runtime_env={"env_vars": env})
    token = f".sweep-{uuid.uuid4().hex}"
    tokens = {"runs directory": runs_dir / token, "offline data cache": data_dir().resolve() / token}
    display = None
    try:
        for path in tokens.values():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("a sweep's storage check; removed when the sweep ends\n")
        n = workers or int(ray.cluster_resources().get("CPU", 1))
        n = max(1, min(n, len(pending)))
        actor_cls = ray.remote(num_cpus=1)(TrialWorker)

        def new_actor(i: int):
            return actor_cls.options(runtime_env={"env_vars": env}).remote(pin)

        actors = [new_actor(i) for i in range(n)]
        for problem in ray.get([a.check_storage.remote({k: str(v) for k, v in tokens.items()})
                                for a in actors]):
            if problem is not None:
                raise SharedStorageError(problem)

        # shared offline phases first, one job per group; their trials wait for it
        groups: dict[tuple, list[Trial]] = {}
        ready: list[_Job] = []
        for t in pending:
            key = shared_key(t.config)
            if key is None:
                ready.append(_Job("run", t, None))
            else:
                if key not in groups:
                    ready.insert(sum(j.kind == "prepare" for j in ready), _Job("prepare", t, key))
                groups.setdefault(key, []).append(t)

        display = _Display(len(trials), progress, log)
        idle = list(range(n))
        running: dict = {}  # ObjectRef -> (actor index, job)
        done = 0
        while ready or running:
            while ready and idle:
                i, job = idle.pop(0), ready.pop(0)
                method = actors[i].prepare if job.kind == "prepare" else actors[i].run
                running[method.remote(job.trial.config.to_dict(), str(runs_dir))] = (i, job)
                if job.kind == "prepare":
                    display.event(f"start {job.label}")
            finished, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
            for ref in finished:
                i, job = running.pop(ref)
                try:
                    result = ray.get(ref)
                    error = None
                except ray.exceptions.RayActorError as e:  # the worker process died: start another
                    error = f"worker died: {_error_text(e)}"
                    actors[i] = new_actor(i)
                except Exception as e:  # a RayTaskError: the trial's own exception
                    error = _error_text(e)
                idle.append(i)
                if job.kind == "prepare":
                    members = groups.pop(job.group)
                    if error is None:
                        ready.extend(_Job("run", t, job.group) for t in members)
                    else:
                        for t in members:
                            outcome.failed[t.label] = f"its offline phase failed: {error}"
                        display.event(f"FAILED {job.label}: {error}")
                elif error is None:
                    done += 1
                    outcome.finished.append(job.label)
                    score = result["score"]
                    display.event(f"done  {job.label}: epoch {result['epoch']}, score "
                                  f"{'-' if score is None else f'{score:.1f}'}, {result['seconds']:.0f} s "
                                  f"on {result['host']}")
                else:
                    outcome.failed[job.label] = error
                    display.event(f"FAILED {job.label}: {error}")
            display.update({job.label: _epoch(runs_dir, job.trial.config) for _, job in running.values()
                            if job.kind == "run"} | {job.label: None for _, job in running.values()
                                                     if job.kind == "prepare"},
                           done, len(outcome.failed), len(outcome.skipped))
        return outcome
    finally:
        if display is not None:
            display.close()
        for path in tokens.values():
            path.unlink(missing_ok=True)
        if started_here:
            ray.shutdown()
