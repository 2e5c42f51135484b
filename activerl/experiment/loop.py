"""Algorithm 2 of the paper's appendix as one loop; every method is a preset of it.

    offline phase (cached, shared by every method with the same task, learner and seed):
        train the learner N_offline steps and fit the uncertainty model on the offline data;
        for the "reach" start rule (method `restricted`) also train the goal-conditioned travel
        policy and cluster the offline states
    for epoch = 1..E:
        collect exactly X transitions with the active agent mu = (I, pi, beta)
        append them to the buffer
        train the learner Y more steps on the augmented data (TD3+BC: BC weight decays)
        refit the uncertainty model (a share of each batch from the newest data)
        evaluate from rho, log one metrics line, checkpoint

Methods without offline data (`online-td3`, `online-active`, the paper's zero-dataset variant)
replace the offline phase with `scratch_phase`: the learner and the model stay at their random
init, epoch 0 evaluates that untrained policy, nothing is cached, and the buffer starts empty
(it holds only collected data). The first epoch therefore collects with the random policy and
the untrained model, and its early-stop threshold is -inf ("nothing is known": no uncertainty
stop); all training comes after that collection, so nothing samples an empty buffer. There is
no fine-tuning schedule either (nothing was pre-trained). The paper's online loop updates after
every transition; collecting X transitions and then training Y = ratio * X steps approximates it
with the same updates per transition, the policy acting X steps between refreshes.

All randomness of epoch e derives from (seed, e), so a run resumed from the checkpoint of epoch
e - 1 computes exactly what an uninterrupted run does.

`run_experiment` is four named phases: `open_run` (the run directory, new or resumed, and the
data), `start_state` (the offline phase or the checkpoint: the agent's state), `run_epoch`
(threshold, collection, `collect.refit.refit`, evaluation) and `write_epoch` (records, checkpoint).
"""

from __future__ import annotations

import collections
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

from activerl.collect.agent import ActiveAgent
from activerl.collect.collector import Collector, Interleave
from activerl.collect.dataset_actions import DatasetActions
from activerl.collect.goal_policy import GoalPolicy, GoalPolicyConfig, train_goal_policy
from activerl.collect.refit import AgentState, RefitPlan, TrainWhileCollecting, refit, train_in_chunks
from activerl.collect.start_clusters import StartClusterConfig, StartClusters, cluster_states
from activerl.datasets.minari_io import transitions_digest
from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.experiment.config import ExperimentConfig
from activerl.experiment.evaluation import Episodes, evaluate_episodes
from activerl.experiment.methods import get_method
from activerl.experiment.run_dir import (
    MAX_CANDIDATES_KEPT,
    OFFLINE_DATA_FILE,
    OFFLINE_MACHINE_FILE,
    RunDir,
    check_offline_data,
    offline_path,
    run_path_for,
    without_wall_clock,
)
from activerl.files import atomic_write_json, file_lock, read_json
from activerl.learners.protocol import get_learner
from activerl.learners.td3bc import TD3BCConfig
from activerl.learners.training import mean_metrics
from activerl.machine import machine_record
from activerl.progress import NullProgress
from activerl.tasks import get_task
from activerl.uncertainty.protocol import get_uncertainty_model

# Purposes folded into the per-(seed, epoch) key, so no two uses share random numbers.
_LEARNER_INIT, _LEARNER_TRAIN, _MODEL_INIT, _MODEL_FIT, _GOAL_POLICY, _CLUSTERS = range(6)


def _key(seed: int, epoch: int, purpose: int) -> jax.Array:
    return jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), epoch), purpose)


def _scores(task, episodes: Episodes) -> dict:
    returns = episodes.returns
    ours = task.normalized_score(returns)
    out = {"return_mean": float(returns.mean()), "return_std": float(returns.std()),
           "score_mean": float(ours.mean()), "score_std": float(ours.std()),
           "scores": [float(x) for x in ours]}
    if task.d4rl_reference_returns is not None:
        d4rl = task.normalized_score(returns, reference="d4rl")
        out.update(score_d4rl_mean=float(d4rl.mean()), score_d4rl_std=float(d4rl.std()))
    return {**out, **episodes.outcome_summary()}


def _spec_for(task, offline: Transitions) -> DataSpec:
    env = task.make_env()
    low, high = env.action_space.low, env.action_space.high
    env.close()
    if len(offline) == 0:  # no offline data: nothing to standardise with (see `without_statistics`)
        return DataSpec.without_statistics(offline.obs_dim, offline.act_dim, low, high)
    spec = DataSpec.from_transitions(offline)
    return dataclasses.replace(spec, action_low=tuple(float(x) for x in low),
                               action_high=tuple(float(x) for x in high))


def no_offline_data(task) -> Transitions:
    """Zero transitions with the environment's observation, action and simulator-state sizes."""
    env = task.make_env()
    env.reset(seed=0)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    sim_dim = len(env.sim_state())
    env.close()
    z = np.zeros
    return Transitions(z((0, obs_dim), np.float32), z((0, act_dim), np.float32), z(0, np.float32),
                       z((0, obs_dim), np.float32), z(0, bool), z(0, bool), z(0, np.int64),
                       sim_states=z((0, sim_dim), np.float64), source=f"<{task.name}: no offline data>")


def scratch_phase(cfg: ExperimentConfig, task, spec: DataSpec, evaluate_now: bool, progress) -> tuple:
    """The offline phase of a method without offline data: the learner and the model at their
    random init and, if `evaluate_now`, the evaluation of that untrained policy. Nothing is
    trained, so nothing is cached."""
    learner, model = get_learner(cfg.learner), get_uncertainty_model(cfg.model)
    learner_state = learner.init(_key(cfg.seed, 0, _LEARNER_INIT), spec, cfg.learner_config)
    model_state = model.init(_key(cfg.seed, 0, _MODEL_INIT), spec, cfg.model_config)
    evaluation = None
    if evaluate_now:
        progress.phase("from scratch: evaluating the random-init policy", 1)
        episodes = evaluate_episodes(task, learner, learner_state, cfg.eval_episodes, eval_seed(cfg.seed, 0))
        evaluation = {**_scores(task, episodes), "learner_metrics": {}}
    return learner_state, evaluation, model_state


def _lock_for(entry: Path) -> Path:
    """The lock file of a shared `_offline/` entry: trials of a sweep running at once on several
    processes or nodes train the entry once."""
    return entry.parent / f"{entry.name}.lock"


def offline_phase(cfg: ExperimentConfig, task, offline: Transitions, spec: DataSpec, runs_root: Path,
                  progress) -> tuple:
    """Offline learner, its evaluation, the offline uncertainty model, and the machine record of
    what trained the learner (None for a cache made before machines were recorded), from the
    shared cache or trained now and cached."""
    learner, model = get_learner(cfg.learner), get_uncertainty_model(cfg.model)
    arrays = None
    data = {"sha256": transitions_digest(offline), "rows": len(offline)}

    ldir = offline_path(runs_root, cfg.task, "learner", cfg.learner, cfg.offline_key("learner"))
    with file_lock(_lock_for(ldir)):  # one process trains a shared entry, the others wait and load it
        if (ldir / "evaluation.json").is_file():
            check_offline_data(ldir, data["sha256"])
            learner_state = learner.load(ldir / "learner.msgpack")
            if learner.offline_view is not None:  # shared across fields the phase never read
                learner_state = learner_state.replace(config=cfg.learner_config)
            evaluation = read_json(ldir / "evaluation.json")
        else:
            arrays = ReplayBuffer.from_transitions(offline).arrays()
            learner_state = learner.init(_key(cfg.seed, 0, _LEARNER_INIT), spec, cfg.learner_config)
            progress.phase("offline: training the learner", cfg.offline_steps)
            t0 = time.time()
            learner_state, train_metrics = train_in_chunks(
                learner.train, learner_state, arrays, cfg.offline_steps, _key(cfg.seed, 0, _LEARNER_TRAIN),
                cfg.train_chunk, progress)
            train_time = time.time() - t0
            progress.phase("offline: evaluating", 1)
            episodes = evaluate_episodes(task, learner, learner_state, cfg.eval_episodes,
                                         eval_seed(cfg.seed, 0))
            evaluation = {**_scores(task, episodes), "learner_metrics": train_metrics,
                          "wall_train_s": train_time}
            learner.save(learner_state, ldir / "learner.msgpack")
            atomic_write_json(ldir / OFFLINE_MACHINE_FILE, machine_record())
            atomic_write_json(ldir / OFFLINE_DATA_FILE, data)
            atomic_write_json(ldir / "evaluation.json", evaluation)  # last: it marks the phase complete

    mdir = offline_path(runs_root, cfg.task, "model", cfg.model, cfg.offline_key("model"))
    with file_lock(_lock_for(mdir)):
        if (mdir / "model.msgpack").is_file():
            check_offline_data(mdir, data["sha256"])
            # the entry may have been fitted for another metric (see ExperimentConfig.offline_key)
            model_state = model.load(mdir / "model.msgpack").replace(config=cfg.model_config)
        else:
            arrays = arrays if arrays is not None else ReplayBuffer.from_transitions(offline).arrays()
            model_state = model.init(_key(cfg.seed, 0, _MODEL_INIT), spec, cfg.model_config)
            progress.phase(f"offline: fitting the {cfg.model} model", cfg.model_fit_steps)
            model_state, _ = train_in_chunks(model.fit, model_state, arrays, cfg.model_fit_steps,
                                              _key(cfg.seed, 0, _MODEL_FIT), cfg.train_chunk, progress)
            atomic_write_json(mdir / OFFLINE_DATA_FILE, data)
            model.save(model_state, mdir / "model.msgpack")  # last: it marks the entry complete
    machine_file = ldir / OFFLINE_MACHINE_FILE
    learner_machine = read_json(machine_file) if machine_file.is_file() else None
    return learner_state, evaluation, model_state, learner_machine


def prepare_offline(cfg: ExperimentConfig, runs_root: str | Path, progress=None) -> None:
    """The shared offline artefacts of `cfg` (offline learner and model; the "reach" start's goal
    policy and clusters), from the cache or trained and cached now, without touching its run
    directory: a sweep trains them once, before the trials that share them start."""
    if not get_method(cfg.method).offline_data:
        return  # nothing shared: the scratch phase is each run's own
    progress = progress or NullProgress()
    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    offline = task.offline_dataset()
    spec = _spec_for(task, offline)
    offline_phase(cfg, task, offline, spec, Path(runs_root), progress)
    if cfg.agent.start.rule == "reach":
        reach_phase(cfg, task, offline, spec, Path(runs_root), progress)


def reach_configs(cfg: ExperimentConfig, task) -> tuple[GoalPolicyConfig, StartClusterConfig]:
    """How the experiment sizes the "reach" artefacts: the goal policy (TD3+BC, whatever the
    experiment's learner) gets the offline learner's gradient steps, hidden sizes and batch size;
    maze goals are (x, y) positions, other tasks' the whole observation; the clusters take the
    defaults of `StartClusterConfig`."""
    sizes = {k: getattr(cfg.learner_config, k) for k in ("hidden_dims", "batch_size")
             if hasattr(cfg.learner_config, k)}
    goal = GoalPolicyConfig(goal="xy" if task.family == "maze2d" else "state",
                            train_steps=max(cfg.offline_steps, 1), learner=TD3BCConfig(**sizes))
    return goal, StartClusterConfig()


def reach_phase(cfg: ExperimentConfig, task, offline: Transitions, spec: DataSpec, runs_root: Path,
                progress) -> tuple[GoalPolicy, StartClusters]:
    """The goal policy and the start clusters of the "reach" start rule, from the shared cache or
    built now and cached (under _offline/, beside the offline learner)."""
    goal_cfg, cluster_cfg = reach_configs(cfg, task)
    gdir = offline_path(runs_root, cfg.task, "goal", "td3bc", cfg.artefact_key(goal_cfg))
    with file_lock(_lock_for(gdir)):
        if GoalPolicy.is_saved(gdir):
            goal_policy = GoalPolicy.load(gdir)
        else:
            progress.phase("offline: training the goal policy", goal_cfg.train_steps)
            last = {}

            def on_chunk(n, metrics):
                last.update(mean_metrics(metrics))
                progress.advance(n)

            t0 = time.time()
            goal_policy = train_goal_policy(offline, goal_cfg, _key(cfg.seed, 0, _GOAL_POLICY),
                                            spec.action_low, spec.action_high, chunk=cfg.train_chunk,
                                            on_chunk=on_chunk)
            atomic_write_json(gdir / "training.json", {"config": dataclasses.asdict(goal_cfg),
                                                       "metrics": last, "wall_train_s": time.time() - t0})
            goal_policy.save(gdir)  # its info file, written last, marks the cache entry complete

    cdir = offline_path(runs_root, cfg.task, "clusters", "louvain", cfg.artefact_key(cluster_cfg))
    with file_lock(_lock_for(cdir)):
        if (cdir / "clusters.npz").is_file():
            clusters = StartClusters.load(cdir / "clusters.npz")
        else:
            progress.phase("offline: clustering the offline states", 1)
            seed = int(np.random.SeedSequence([cfg.seed, _CLUSTERS]).generate_state(1)[0])
            t0 = time.time()
            clusters = cluster_states(offline.observations, cluster_cfg, seed)
            atomic_write_json(cdir / "clusters.json", {"config": dataclasses.asdict(cluster_cfg),
                                                       "seed": seed, "num_clusters": clusters.num_clusters,
                                                       "wall_s": time.time() - t0})
            clusters.save(cdir / "clusters.npz")
            progress.advance(1)
    return goal_policy, clusters


def eval_seed(seed: int, epoch: int) -> int:
    """The seed of epoch `epoch`'s evaluation (epoch 0: the offline policy's)."""
    return 1_000_003 * (seed + 1) + epoch


def _save_uncertainty_grid(run: RunDir, epoch: int, task, model, model_state) -> None:
    """For maze tasks, the state-uncertainty grid the next epoch's agent will use (figures)."""
    if not hasattr(task, "layout"):
        return
    from activerl.uncertainty.grid import uncertainty_grid

    _, _, u = uncertainty_grid(task.layout, model, model_state, resolution=GRID_RESOLUTION)
    run.save_uncertainty_grid(epoch, u, GRID_RESOLUTION)


GRID_RESOLUTION = 8  # pixels per maze cell in the saved per-epoch uncertainty grids


def _save_candidate_uncertainty(r: _Run, agent: ActiveAgent, epoch: int) -> None:
    """For a task whose rho-hat is a small fixed pool (the roundabout's ring points), every
    candidate's uncertainty under the agent's model, scored as the agent scores starts (figures)."""
    pool = r.task.small_candidate_pool()
    if pool is None:
        return
    if len(pool) > MAX_CANDIDATES_KEPT:
        raise ValueError(f"task {r.task.name!r}: small_candidate_pool() has {len(pool)} rows; the run "
                         f"summary keeps at most {MAX_CANDIDATES_KEPT} (return None for a larger rho-hat)")
    r.dir.save_candidate_uncertainty(epoch, agent.state_uncertainties(pool.observations))


def _collection_summary(new: Transitions, records) -> dict:
    reasons = collections.Counter(r.stop_reason for r in records)
    return {
        "trajectories": len(records),
        "trajectory_length_mean": float(np.mean([r.length for r in records])),
        "stop_reasons": dict(sorted(reasons.items())),
        "explored_fraction": float(sum(r.explored_steps for r in records) / max(len(new), 1)),
        "start_uncertainty_mean": float(np.nanmean([r.start_uncertainty for r in records])),
        "collected_reward_sum": float(new.rewards.sum()),
        "collected_rewarding_fraction": float((new.rewards > 0).mean()),
        **_travel_summary(new, records),
    }


def _travel_summary(new: Transitions, records) -> dict:
    """Start rule "reach" only: how much of the budget went to travel, and how often it arrived."""
    travelled = [r for r in records if r.travel_target is not None]
    if not travelled:
        return {}
    return {"travel_fraction": float(sum(r.travel_steps for r in travelled) / max(len(new), 1)),
            "travel_steps_mean": float(np.mean([r.travel_steps for r in travelled])),
            "travel_reached_fraction": float(np.mean([bool(r.travel_reached) for r in travelled]))}


@dataclasses.dataclass(frozen=True)
class _Run:
    """What every phase of one run reads."""

    cfg: ExperimentConfig
    dir: RunDir
    runs_root: Path
    task: object
    learner: object
    model: object
    method: object
    offline: Transitions
    spec: DataSpec


def open_run(cfg: ExperimentConfig, runs_root: str | Path, resume: bool) -> _Run:
    """Phase 1: the run directory (a new one, or the one to resume, written by the same config)
    and the task's offline data."""
    runs_root = Path(runs_root)
    run = RunDir(run_path_for(runs_root, cfg))
    if run.config_path.exists():
        if not resume:
            raise FileExistsError(f"{run.root} already holds a run; pass --resume to continue it, "
                                  "or choose another runs directory")
        stored = ExperimentConfig.from_dict(run.read_config(), source=str(run.config_path))
        if stored != cfg:
            was, now = stored.flat_dict(), cfg.flat_dict()
            diff = ", ".join(f"{k}: {was.get(k)!r} -> {now.get(k)!r}" for k in sorted(set(was) | set(now))
                             if was.get(k) != now.get(k))
            raise ValueError(f"{run.config_path} was written by a different config ({diff}); "
                             "resume with the same settings or use another runs directory")
    run.write_config(cfg.to_dict())
    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    method = get_method(cfg.method)
    offline = task.offline_dataset() if method.offline_data else no_offline_data(task)
    return _Run(cfg, run, runs_root, task, get_learner(cfg.learner), get_uncertainty_model(cfg.model), method,
                offline, _spec_for(task, offline))


def start_state(r: _Run, resume: bool, progress) -> tuple[AgentState, int, int]:
    """Phase 2: the agent's state at the first epoch to run, from the last checkpoint or from the
    offline phase (which also writes the epoch-0 metrics line); returns (state, epochs done, env steps)."""
    cfg = r.cfg
    checkpoint = r.dir.latest_checkpoint() if resume else None
    if r.method.offline_data:
        learner_state, offline_eval, model_state, learner_machine = offline_phase(
            cfg, r.task, r.offline, r.spec, r.runs_root, progress)
    else:
        learner_state, offline_eval, model_state = scratch_phase(cfg, r.task, r.spec, checkpoint is None,
                                                                 progress)
        learner_machine = None  # no offline phase
    if checkpoint is not None:
        learner_state = r.learner.load(checkpoint / "learner.msgpack")
        model_state = r.model.load(checkpoint / "model.msgpack")
        buffer = ReplayBuffer.load(checkpoint / "buffer.npz")
        saved = read_json(checkpoint / "state.json")
        start_epoch, env_steps = int(saved["epoch"]), int(saved["env_steps"])
        r.dir.truncate_metrics(start_epoch)
    else:
        buffer = ReplayBuffer.from_transitions(r.offline, extra_capacity=cfg.total_budget)
        start_epoch, env_steps = 0, 0
        r.dir.write_metrics([{"epoch": 0, "env_steps": 0, **without_wall_clock([offline_eval])[0]}])
        _save_uncertainty_grid(r.dir, 0, r.task, r.model, model_state)
    offline_train_s = offline_eval.get("wall_train_s") if r.method.offline_data else None
    r.dir.record_start(start_epoch, machine_record(), learner_machine, offline_train_s)
    progress.status(epoch=start_epoch, env_steps=env_steps,
                    score=f"{r.dir.read_metrics()[-1]['score_mean']:.1f}")
    return AgentState(learner_state, model_state, buffer), start_epoch, env_steps


def make_agent(r: _Run, state: AgentState, progress) -> ActiveAgent:
    goal_policy = clusters = dataset_actions = None
    if r.cfg.agent.start.rule == "reach":
        goal_policy, clusters = reach_phase(r.cfg, r.task, r.offline, r.spec, r.runs_root, progress)
    if r.cfg.agent.exploration.rule == "dataset":
        dataset_actions = DatasetActions(r.offline, r.spec)
    return ActiveAgent(r.cfg.agent, r.learner, state.learner_state, r.model, state.model_state, state.buffer,
                       seed=r.cfg.seed, action_low=r.spec.action_low, action_high=r.spec.action_high,
                       goal_policy=goal_policy, clusters=clusters, dataset_actions=dataset_actions)


def run_epoch(r: _Run, agent: ActiveAgent, collector: Collector, epoch: int, env_steps: int,
              progress) -> tuple[dict, Transitions, list]:
    """Phase 3, one epoch: the threshold, collect exactly X, refit (`collect.refit`, the ask/tell
    agent's path too), evaluate; returns the metrics line, the new transitions and their records."""
    cfg, t0 = r.cfg, time.time()
    # Note: the threshold is fitted here, after the epoch's reseed, not at the end of the previous
    # refit as `ActiveAgent.refit` does: the committed runs drew its sample from this epoch's stream.
    agent.reseed(cfg.seed, epoch)
    threshold = agent.fit_threshold()

    if epoch == 1 and r.method.offline_data:  # (before any update, so also before interleaved ones)
        agent.state = dataclasses.replace(agent.state, learner_state=r.learner.begin_finetune(
            agent.learner_state, cfg.epochs * cfg.learner_steps_per_epoch))
    learner_key = _key(cfg.seed, epoch, _LEARNER_TRAIN)
    trainer = interleave = None
    if cfg.update_every is not None:  # the epoch's Y updates while collecting, not after
        trainer = TrainWhileCollecting(r.learner, agent, cfg.learner_steps_per_epoch, cfg.steps_per_epoch,
                                       learner_key, cfg.learner_config.batch_size, len(r.offline),
                                       cfg.learner_online_fraction, cfg.train_chunk)
        interleave = Interleave(cfg.update_every, trainer)

    progress.phase(f"epoch {epoch}/{cfg.epochs}: collecting", 1)
    buffer = agent.buffer
    first_id = int(buffer.episode_ids[: buffer.size].max()) + 1 if buffer.size else 0
    new, records = collector.collect(cfg.steps_per_epoch, first_episode_id=first_id, interleave=interleave)
    progress.advance(1)
    t_collect = time.time() - t0

    plan = RefitPlan(learner_steps=cfg.learner_steps_per_epoch if trainer is None else 0,
                     model_steps=cfg.model_refit_steps, learner_key=learner_key,
                     model_key=_key(cfg.seed, epoch, _MODEL_FIT),
                     learner_online_fraction=cfg.learner_online_fraction, online_start=len(r.offline),
                     model_recent_fraction=cfg.refit_recent_fraction, chunk=cfg.train_chunk,
                     new_in_buffer=trainer is not None)
    agent.state, stats = refit(r.learner, r.model, agent.state, new, plan,
                               state_uncertainty=agent.mean_state_uncertainty, progress=progress,
                               label=f"epoch {epoch}/{cfg.epochs}")
    if trainer is not None:
        stats["learner_metrics"] = trainer.metrics

    progress.phase(f"epoch {epoch}/{cfg.epochs}: evaluating", 1)
    episodes = evaluate_episodes(r.task, r.learner, agent.learner_state, cfg.eval_episodes,
                                 eval_seed(cfg.seed, epoch))
    line = {
        "epoch": epoch, "env_steps": env_steps + len(new), **_scores(r.task, episodes),
        **_collection_summary(new, records),
        "threshold": threshold,
        "new_uncertainty_before_refit": stats["new_uncertainty_before"],
        "new_uncertainty_after_refit": stats["new_uncertainty_after"],
        "buffer_size": agent.buffer.size,
        "learner_metrics": stats["learner_metrics"], "model_metrics": stats["model_metrics"],
        "wall_collect_s": t_collect, "wall_epoch_s": time.time() - t0,
    }
    return line, new, records


def write_epoch(r: _Run, agent: ActiveAgent, line: dict, new: Transitions, records: list, board) -> None:
    """Phase 4: the epoch's record (collection summary, metrics line, TensorBoard) and checkpoint."""
    epoch = line["epoch"]
    r.dir.save_collected(epoch, new, [rec.to_dict() for rec in records])
    xy = r.task.trajectory_positions(new)
    if xy is not None:
        r.dir.save_positions(epoch, new, xy, lambda rows: r.task.start_record(new, rows))
    _save_uncertainty_grid(r.dir, epoch, r.task, r.model, agent.model_state)
    _save_candidate_uncertainty(r, agent, epoch)
    r.dir.append_metrics(line)
    if board is not None:
        board.log_epoch(line)
    r.dir.save_checkpoint(epoch, r.learner, agent.learner_state, r.model, agent.model_state, agent.buffer,
                          {"env_steps": line["env_steps"]})


def run_experiment(cfg: ExperimentConfig, runs_root: str | Path, resume: bool = False,
                   progress=None, tensorboard: bool = False) -> list[dict]:
    """Run (or resume) one experiment; returns its metrics lines. With `tensorboard`, epoch
    metrics also go to TensorBoard event files in the run's `tensorboard/` directory."""
    progress = progress or NullProgress()
    root = run_path_for(Path(runs_root), cfg)
    # one writer per run directory: a second process (say, a worker of a killed sweep still running
    # while the sweep is started again) would interleave its epochs with ours
    with file_lock(root / RUN_LOCK, wait=False,
                   busy=f"{root} is being written by another process; wait for it or stop it"):
        return _run_experiment(cfg, runs_root, resume, progress, tensorboard)


RUN_LOCK = ".lock"


def _run_experiment(cfg, runs_root, resume, progress, tensorboard) -> list[dict]:
    r = open_run(cfg, runs_root, resume)
    state, start_epoch, env_steps = start_state(r, resume, progress)
    if not r.method.collects:
        return r.dir.read_metrics()
    agent = make_agent(r, state, progress)
    if start_epoch == 0:  # the offline phase's model, which epoch 1's agent scores starts with
        _save_candidate_uncertainty(r, agent, 0)
    board = None
    if tensorboard:
        from activerl.experiment.tensorboard import TensorBoardLog

        board = TensorBoardLog(r.dir.root / "tensorboard")
    env = r.task.make_collection_env()
    try:
        collector = Collector(r.task, env, agent)
        for epoch in range(start_epoch + 1, cfg.epochs + 1):
            line, new, records = run_epoch(r, agent, collector, epoch, env_steps, progress)
            env_steps = line["env_steps"]
            write_epoch(r, agent, line, new, records, board)
            progress.status(epoch=epoch, env_steps=env_steps, score=f"{line['score_mean']:.1f}")
    finally:
        env.close()
        if board is not None:
            board.close()
    return r.dir.read_metrics()
