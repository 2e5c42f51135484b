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
"""

from __future__ import annotations

import collections
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

from activerl.collect.agent import ActiveAgent
from activerl.collect.collector import Collector
from activerl.collect.goal_policy import GoalPolicy, GoalPolicyConfig, train_goal_policy
from activerl.collect.start_clusters import StartClusterConfig, StartClusters, cluster_states
from activerl.datasets.replay_buffer import BufferArrays, ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.experiment.config import ExperimentConfig
from activerl.experiment.evaluation import Episodes, evaluate_episodes
from activerl.experiment.methods import get_method
from activerl.experiment.run_dir import OFFLINE_MACHINE_FILE, RunDir, offline_path, run_path_for
from activerl.files import atomic_write_json, read_json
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


def _chunks(total: int, chunk: int) -> list[int]:
    return [chunk] * (total // chunk) + ([total % chunk] if total % chunk else [])


def _train_in_chunks(train_fn, state, arrays: BufferArrays, n_steps: int, key, chunk: int, progress):
    """`train_fn(state, arrays, n, key)` in chunks of `chunk` steps (one compile per chunk size);
    returns the state and the mean of each metric over the last chunk."""
    if n_steps > 0 and int(arrays.size) == 0:  # sampling below size 0 would silently read padding
        raise ValueError(f"cannot train {n_steps} steps on an empty buffer")
    last = {}
    for i, n in enumerate(_chunks(n_steps, chunk)):
        state, metrics = train_fn(state, arrays, n, jax.random.fold_in(key, i))
        last = mean_metrics(metrics)
        progress.advance(n)
    return state, last


def _scores(task, episodes: Episodes) -> dict:
    returns = episodes.returns
    ours = task.normalized_score(returns)
    out = {"return_mean": float(returns.mean()), "return_std": float(returns.std()),
           "score_mean": float(ours.mean()), "score_std": float(ours.std()),
           "scores": [float(x) for x in ours]}
    if task.d4rl_reference_returns is not None:
        d4rl = task.normalized_score(returns, reference="d4rl")
        out.update(score_d4rl_mean=float(d4rl.mean()), score_d4rl_std=float(d4rl.std()))
    return {**out, **episodes.goal_summary()}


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


def offline_phase(cfg: ExperimentConfig, task, offline: Transitions, spec: DataSpec, runs_root: Path,
                  progress) -> tuple:
    """Offline learner, its evaluation, the offline uncertainty model, and the machine record of
    what trained the learner (None for a cache made before machines were recorded), from the
    shared cache or trained now and cached."""
    learner, model = get_learner(cfg.learner), get_uncertainty_model(cfg.model)
    arrays = None

    ldir = offline_path(runs_root, cfg.task, "learner", cfg.learner, cfg.offline_key("learner"))
    if (ldir / "evaluation.json").is_file():
        learner_state = learner.load(ldir / "learner.msgpack")
        evaluation = read_json(ldir / "evaluation.json")
    else:
        arrays = ReplayBuffer.from_transitions(offline).arrays()
        learner_state = learner.init(_key(cfg.seed, 0, _LEARNER_INIT), spec, cfg.learner_config)
        progress.phase("offline: training the learner", cfg.offline_steps)
        t0 = time.time()
        learner_state, train_metrics = _train_in_chunks(
            learner.train, learner_state, arrays, cfg.offline_steps, _key(cfg.seed, 0, _LEARNER_TRAIN),
            cfg.train_chunk, progress)
        train_time = time.time() - t0
        progress.phase("offline: evaluating", 1)
        episodes = evaluate_episodes(task, learner, learner_state, cfg.eval_episodes, eval_seed(cfg.seed, 0))
        evaluation = {**_scores(task, episodes), "learner_metrics": train_metrics,
                      "wall_train_s": train_time}
        learner.save(learner_state, ldir / "learner.msgpack")
        atomic_write_json(ldir / OFFLINE_MACHINE_FILE, machine_record())
        atomic_write_json(ldir / "evaluation.json", evaluation)  # last: it marks the phase complete

    mdir = offline_path(runs_root, cfg.task, "model", cfg.model, cfg.offline_key("model"))
    if (mdir / "model.msgpack").is_file():
        # the entry may have been fitted for another metric (see ExperimentConfig.offline_key)
        model_state = model.load(mdir / "model.msgpack").replace(config=cfg.model_config)
    else:
        arrays = arrays if arrays is not None else ReplayBuffer.from_transitions(offline).arrays()
        model_state = model.init(_key(cfg.seed, 0, _MODEL_INIT), spec, cfg.model_config)
        progress.phase(f"offline: fitting the {cfg.model} model", cfg.model_fit_steps)
        model_state, _ = _train_in_chunks(model.fit, model_state, arrays, cfg.model_fit_steps,
                                          _key(cfg.seed, 0, _MODEL_FIT), cfg.train_chunk, progress)
        model.save(model_state, mdir / "model.msgpack")
    machine_file = ldir / OFFLINE_MACHINE_FILE
    learner_machine = read_json(machine_file) if machine_file.is_file() else None
    return learner_state, evaluation, model_state, learner_machine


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
    if GoalPolicy.is_saved(gdir):
        goal_policy = GoalPolicy.load(gdir)
    else:
        progress.phase("offline: training the goal policy", goal_cfg.train_steps)
        last = {}

        def on_chunk(n, metrics):
            last.update(mean_metrics(metrics))
            progress.advance(n)

        t0 = time.time()
        goal_policy = train_goal_policy(offline, goal_cfg, _key(cfg.seed, 0, _GOAL_POLICY), spec.action_low,
                                        spec.action_high, chunk=cfg.train_chunk, on_chunk=on_chunk)
        atomic_write_json(gdir / "training.json", {"config": dataclasses.asdict(goal_cfg), "metrics": last,
                                                   "wall_train_s": time.time() - t0})
        goal_policy.save(gdir)  # its info file, written last, marks the cache entry complete

    cdir = offline_path(runs_root, cfg.task, "clusters", "louvain", cfg.artefact_key(cluster_cfg))
    if (cdir / "clusters.npz").is_file():
        clusters = StartClusters.load(cdir / "clusters.npz")
    else:
        progress.phase("offline: clustering the offline states", 1)
        seed = int(np.random.SeedSequence([cfg.seed, _CLUSTERS]).generate_state(1)[0])
        t0 = time.time()
        clusters = cluster_states(offline.observations, cluster_cfg, seed)
        atomic_write_json(cdir / "clusters.json", {"config": dataclasses.asdict(cluster_cfg), "seed": seed,
                                                   "num_clusters": clusters.num_clusters,
                                                   "wall_s": time.time() - t0})
        clusters.save(cdir / "clusters.npz")
        progress.advance(1)
    return goal_policy, clusters


def eval_seed(seed: int, epoch: int) -> int:
    """The seed of epoch `epoch`'s evaluation (epoch 0: the offline policy's)."""
    return 1_000_003 * (seed + 1) + epoch


def _with_recent_fraction(model_state, fraction: float):
    return model_state.replace(config=dataclasses.replace(model_state.config, recent_fraction=fraction))


def _save_uncertainty_grid(run: RunDir, epoch: int, task, model, model_state) -> None:
    """For maze tasks, the state-uncertainty grid the next epoch's agent will use (figures)."""
    if not hasattr(task, "layout"):
        return
    from activerl.uncertainty.grid import uncertainty_grid

    _, _, u = uncertainty_grid(task.layout, model, model_state, resolution=GRID_RESOLUTION)
    run.save_uncertainty_grid(epoch, u, GRID_RESOLUTION)


GRID_RESOLUTION = 8  # pixels per maze cell in the saved per-epoch uncertainty grids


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


def run_experiment(cfg: ExperimentConfig, runs_root: str | Path, resume: bool = False,
                   progress=None, tensorboard: bool = False) -> list[dict]:
    """Run (or resume) one experiment; returns its metrics lines. With `tensorboard`, epoch
    metrics also go to TensorBoard event files in the run's `tensorboard/` directory."""
    progress = progress or NullProgress()
    runs_root = Path(runs_root)
    run = RunDir(run_path_for(runs_root, cfg))
    if run.config_path.exists():
        stored = run.read_config()
        if not resume:
            raise FileExistsError(f"{run.root} already holds a run; pass --resume to continue it, "
                                  "or choose another runs directory")
        current = ExperimentConfig.from_dict(stored)
        if current != cfg:
            diff = [k for k in stored if stored[k] != cfg.to_dict().get(k)]
            raise ValueError(f"{run.config_path} was written by a different config (fields {diff}); "
                             "resume with the same settings or use another runs directory")
    run.write_config(cfg.to_dict())

    task = get_task(cfg.task, num_samples=cfg.num_samples, seed=cfg.dataset_seed)
    learner, model = get_learner(cfg.learner), get_uncertainty_model(cfg.model)
    method = get_method(cfg.method)
    offline = task.offline_dataset() if method.offline_data else no_offline_data(task)
    spec = _spec_for(task, offline)
    checkpoint = run.latest_checkpoint() if resume else None
    if method.offline_data:
        learner_state, offline_eval, model_state, learner_machine = offline_phase(
            cfg, task, offline, spec, runs_root, progress)
    else:
        learner_state, offline_eval, model_state = scratch_phase(cfg, task, spec, checkpoint is None,
                                                                 progress)
        learner_machine = None  # no offline phase

    if checkpoint is not None:
        learner_state = learner.load(checkpoint / "learner.msgpack")
        model_state = model.load(checkpoint / "model.msgpack")
        buffer = ReplayBuffer.load(checkpoint / "buffer.npz")
        state = read_json(checkpoint / "state.json")
        start_epoch, env_steps = int(state["epoch"]), int(state["env_steps"])
        run.truncate_metrics(start_epoch)
    else:
        buffer = ReplayBuffer.from_transitions(offline, extra_capacity=cfg.total_budget)
        start_epoch, env_steps = 0, 0
        run.write_metrics([{"epoch": 0, "env_steps": 0, **{k: v for k, v in offline_eval.items()
                                                          if not k.startswith("wall_")}}])
        _save_uncertainty_grid(run, 0, task, model, model_state)
    offline_train_s = offline_eval.get("wall_train_s") if method.offline_data else None
    run.record_start(start_epoch, machine_record(), learner_machine, offline_train_s)
    progress.status(epoch=start_epoch, env_steps=env_steps,
                    score=f"{run.read_metrics()[-1]['score_mean']:.1f}")
    if not method.collects:
        return run.read_metrics()

    goal_policy = clusters = None
    if cfg.agent.start.rule == "reach":
        goal_policy, clusters = reach_phase(cfg, task, offline, spec, runs_root, progress)
    agent = ActiveAgent(cfg.agent, learner, learner_state, model, model_state, buffer, seed=cfg.seed,
                        action_low=spec.action_low, action_high=spec.action_high,
                        goal_policy=goal_policy, clusters=clusters)
    env = task.make_env()
    collector = Collector(task, env, agent)
    board = None
    if tensorboard:
        from activerl.experiment.tensorboard import TensorBoardLog

        board = TensorBoardLog(run.root / "tensorboard")
    total_learner_steps = cfg.epochs * cfg.learner_steps_per_epoch
    for epoch in range(start_epoch + 1, cfg.epochs + 1):
        t0 = time.time()
        agent.reseed(cfg.seed, epoch)
        agent.set_models(learner_state, model_state)
        threshold = agent.fit_threshold()

        progress.phase(f"epoch {epoch}/{cfg.epochs}: collecting", 1)
        first_id = int(buffer.episode_ids[: buffer.size].max()) + 1 if buffer.size else 0
        new, records = collector.collect(cfg.steps_per_epoch, first_episode_id=first_id)
        buffer.add(new, mark_recent=True)
        env_steps += len(new)
        progress.advance(1)
        t_collect = time.time() - t0

        if epoch == 1 and method.offline_data:
            learner_state = learner.begin_finetune(learner_state, total_learner_steps)
        # The learner's view: "recent" = everything collected so far (rows after the offline data).
        learner_view = buffer.arrays(recent_start=len(offline), recent_fraction=cfg.learner_online_fraction)
        progress.phase(f"epoch {epoch}/{cfg.epochs}: training", cfg.learner_steps_per_epoch)
        learner_state, learner_metrics = _train_in_chunks(
            learner.train, learner_state, learner_view, cfg.learner_steps_per_epoch,
            _key(cfg.seed, epoch, _LEARNER_TRAIN), cfg.train_chunk, progress)

        arrays = buffer.arrays()  # "recent" = this epoch's collection, for the model's refit
        uncertainty_before = float(agent.state_uncertainties(new.observations).mean())
        progress.phase(f"epoch {epoch}/{cfg.epochs}: refitting {cfg.model}", cfg.model_refit_steps)
        model_state = _with_recent_fraction(model_state, cfg.refit_recent_fraction)
        model_state, model_metrics = _train_in_chunks(
            model.fit, model_state, arrays, cfg.model_refit_steps, _key(cfg.seed, epoch, _MODEL_FIT),
            cfg.train_chunk, progress)
        agent.set_models(learner_state, model_state)
        uncertainty_after = float(agent.state_uncertainties(new.observations).mean())

        progress.phase(f"epoch {epoch}/{cfg.epochs}: evaluating", 1)
        episodes = evaluate_episodes(task, learner, learner_state, cfg.eval_episodes,
                                     eval_seed(cfg.seed, epoch))
        line = {
            "epoch": epoch, "env_steps": env_steps, **_scores(task, episodes),
            **_collection_summary(new, records),
            "threshold": threshold,
            "new_uncertainty_before_refit": uncertainty_before,
            "new_uncertainty_after_refit": uncertainty_after,
            "buffer_size": buffer.size,
            "learner_metrics": learner_metrics, "model_metrics": model_metrics,
            "wall_collect_s": t_collect, "wall_epoch_s": time.time() - t0,
        }
        run.save_collected(epoch, new, [r.to_dict() for r in records])
        if hasattr(task, "layout"):
            run.save_positions(epoch, new)
        _save_uncertainty_grid(run, epoch, task, model, model_state)
        run.append_metrics(line)
        if board is not None:
            board.log_epoch(line)
        run.save_checkpoint(epoch, learner, learner_state, model, model_state, buffer,
                            {"env_steps": env_steps})
        progress.status(epoch=epoch, env_steps=env_steps, score=f"{line['score_mean']:.1f}")
    env.close()
    if board is not None:
        board.close()
    return run.read_metrics()
