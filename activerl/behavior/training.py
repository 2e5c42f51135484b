"""Online SAC training of the behaviour policies: the locomotion ones (D4RL's "medium" recipe)
and the walking ant that AntMaze's data generator drives (`ant-walker`).

D4RL trained an online SAC agent and stopped it at about a third of expert performance, then
collected its data with that policy. The walking ant has no such level: it trains on
`ant_walker_env` for a step budget (`ANT_WALKER_STEPS`) and ships its best evaluation. Here:

    warm-up: `warmup_steps` uniform random actions, no updates
    then:    act with a policy sample; every `update_every` env steps, as many SAC updates
             (one `train` lax.scan over the replay buffer), so the ratio is one update per step
    every `eval_every` steps: `eval_episodes` deterministic episodes; stop when their mean
             return reaches `target_return` (if set), or at `max_steps`; the walking ant's
             evaluations also log `behavior.ant_walker`'s measures

Note: updates come in blocks of `update_every` (50, as Spinning Up's SAC) rather than one per
step: the same number of updates on data at most 49 steps older, for one jitted call per block
instead of per step (the per-call overhead would otherwise dominate on a CPU).

The run directory holds `config.json`, `log.jsonl` (one line per evaluation) and
`checkpoint/step_<N>/` (SAC state, replay buffer, driver state and the NumPy RNG), written at the
first episode end after every `checkpoint_every` steps; `checkpoint/latest.json` names the
newest complete one. All other randomness derives from (seed, step) or (seed, episode), so a
run resumed after a kill continues exactly as an uninterrupted one would (tested).
When the target is reached, `at_target.msgpack` holds the SAC state that reached it;
`best.msgpack` always holds the state with the best evaluation so far.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from activerl.behavior.ant_walker import evaluate_walker
from activerl.datasets.replay_buffer import BufferArrays, ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.files import atomic_write_json, atomic_write_text, read_json
from activerl.learners import checkpoint, sac
from activerl.machine import machine_record
from activerl.tasks.ant_walker_env import AntWalkerEnv
from activerl.tasks.behavior_policy import BehaviorPolicy
from activerl.tasks.locomotion_env import ENVS, HORIZON, LocomotionEnv

# D4RL's medium levels (mean episode return of its medium policies), the default targets.
MEDIUM_TARGETS = {"halfcheetah": 4800.0, "hopper": 1500.0, "walker2d": 3000.0}
ANT_WALKER = "ant-walker"
BEHAVIOR_ENVS = (*ENVS, ANT_WALKER)
# The walking ant's budget: the top of the recipe's 0.4-1M (OGBench trained its expert on a 10 Hz,
# torque-30 ant for 0.4M), so one run suffices; its logged evaluations say whether less would do
# (stop with --max-minutes and export any saved state).
ANT_WALKER_STEPS = 1_000_000


def check_behavior_env(name: str) -> None:
    if name not in BEHAVIOR_ENVS:
        raise ValueError(f"unknown behaviour env {name!r}; known: {', '.join(BEHAVIOR_ENVS)}")


def make_env(name: str, horizon: int = HORIZON) -> LocomotionEnv | AntWalkerEnv:
    """The env a behaviour policy trains and is evaluated in."""
    check_behavior_env(name)
    return AntWalkerEnv(horizon) if name == ANT_WALKER else LocomotionEnv(name, horizon)


def policy_name(env: str) -> str:
    """The shipped policy's name: `<env>-medium`, or `ant-walker`."""
    check_behavior_env(env)
    return env if env == ANT_WALKER else f"{env}-medium"


@dataclasses.dataclass(frozen=True)
class BehaviorTrainingConfig:
    env: str  # BEHAVIOR_ENVS: halfcheetah, hopper, walker2d or ant-walker
    # stop when the mean deterministic evaluation return reaches this (D4RL's medium level);
    # None: train for max_steps
    target_return: float | None
    seed: int = 0
    # env steps at most (the replay buffer holds them all)
    max_steps: int = 1_000_000
    # episode length (the truncation) in training and evaluation: Gymnasium's and D4RL's 1000
    horizon: int = HORIZON
    # uniform random actions, and no updates, for this many first steps
    warmup_steps: int = 5000
    # SAC updates are done in blocks of this many, after as many env steps
    update_every: int = 50
    # evaluate every this many env steps (a multiple of update_every)
    eval_every: int = 10_000
    # deterministic evaluation episodes per evaluation
    eval_episodes: int = 10
    # checkpoint at the first episode end after this many steps since the last checkpoint
    checkpoint_every: int = 25_000
    # checkpoints kept on disk
    keep_checkpoints: int = 2
    # SAC hyper-parameters (the SAC paper's defaults)
    sac: sac.SACConfig = sac.SACConfig()

    def __post_init__(self):
        check_behavior_env(self.env)
        for name in ("max_steps", "horizon", "warmup_steps", "update_every", "eval_every", "eval_episodes",
                     "checkpoint_every", "keep_checkpoints"):
            if getattr(self, name) <= 0:
                raise ValueError(f"Expect `BehaviorTrainingConfig.{name}` to be positive, "
                                 f"actually: {getattr(self, name)}")
        if self.eval_every % self.update_every or self.warmup_steps % self.update_every:
            raise ValueError(f"Expect `eval_every` ({self.eval_every}) and `warmup_steps` "
                             f"({self.warmup_steps}) to be multiples of `update_every` ({self.update_every})")

    @staticmethod
    def for_env(env: str, **overrides) -> BehaviorTrainingConfig:
        """The env's defaults: D4RL's medium target, or the walking ant's step budget."""
        check_behavior_env(env)
        defaults = ({"target_return": None, "max_steps": ANT_WALKER_STEPS} if env == ANT_WALKER
                    else {"target_return": MEDIUM_TARGETS[env]})
        return BehaviorTrainingConfig(**{"env": env, **defaults, **overrides})

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["sac"] = dataclasses.asdict(self.sac)
        return d

    @staticmethod
    def from_dict(d: dict) -> BehaviorTrainingConfig:
        d = dict(d)
        d["sac"] = sac.SACConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["sac"].items()})
        return BehaviorTrainingConfig(**d)


def online_spec(env: LocomotionEnv | AntWalkerEnv) -> DataSpec:
    """No offline data: identity observation statistics and the env's action bounds."""
    n = env.observation_space.shape[0]
    return DataSpec(obs_dim=n, act_dim=env.action_space.shape[0],
                    action_low=tuple(float(x) for x in env.action_space.low),
                    action_high=tuple(float(x) for x in env.action_space.high),
                    obs_mean=(0.0,) * n, obs_std=(1.0,) * n)


def _episode_seed(seed: int, episode: int) -> int:
    return int(np.random.SeedSequence([seed, 1, episode]).generate_state(1)[0])


def _eval_seed(seed: int, evaluation: int, i: int) -> int:
    return int(np.random.SeedSequence([seed, 2, evaluation, i]).generate_state(1)[0])


def evaluate_policy(policy: BehaviorPolicy, env_name: str, episodes: int, seeds: list[int],
                    rng: np.random.Generator | None = None, horizon: int = HORIZON) -> np.ndarray:
    """Returns of `episodes` episodes stepped in lockstep (one batched policy call per step);
    deterministic actions unless `rng` is given."""
    envs = [make_env(env_name, horizon) for _ in range(episodes)]
    obs = np.stack([env.reset(seed=s)[0] for env, s in zip(envs, seeds, strict=True)])
    returns, alive = np.zeros(episodes), np.ones(episodes, bool)
    for _ in range(horizon):
        actions = policy.act(obs, rng)
        for i in np.flatnonzero(alive):
            obs[i], r, terminated, truncated, _ = envs[i].step(actions[i])
            returns[i] += r
            alive[i] = not (terminated or truncated)
        if not alive.any():
            break
    for env in envs:
        env.close()
    return returns


@functools.partial(jax.jit, donate_argnums=0)
def _insert(buffer: BufferArrays, rows: dict, start: jax.Array) -> BufferArrays:
    """Write `rows` (K rows per field) at `start`, in place (the buffer is donated)."""
    def put(dst, src):
        return jax.lax.dynamic_update_slice(dst, src.astype(dst.dtype), (start,) + (0,) * (dst.ndim - 1))
    return buffer.replace(**{k: put(getattr(buffer, k), v) for k, v in rows.items()})


_FIELDS = ("observations", "actions", "rewards", "next_observations", "terminals")


class BehaviorTrainer:
    """One resumable SAC training run in `out`; `run()` trains until the target or max_steps."""

    def __init__(self, cfg: BehaviorTrainingConfig, out: str | Path, resume: bool = False,
                 print_fn: Callable[[str], None] = print):
        self.cfg, self.out, self.print = cfg, Path(out), print_fn
        self.env = make_env(cfg.env, cfg.horizon)
        self.spec = online_spec(self.env)
        config_path = self.out / "config.json"
        if config_path.is_file():
            if not resume:
                raise FileExistsError(f"{self.out} already holds a training run; "
                                      f"pass --resume to continue it")
            stored = read_json(config_path)
            if BehaviorTrainingConfig.from_dict(stored) != cfg:
                diff = sorted(k for k in stored if stored[k] != json_roundtrip(cfg.to_dict()).get(k))
                raise ValueError(f"{config_path} was written by a different config (fields {diff}); resume "
                                 f"with the same settings or choose another --out")
        atomic_write_json(config_path, cfg.to_dict())
        latest = self.out / "checkpoint" / "latest.json"
        if resume and latest.is_file():
            self._restore(self.out / "checkpoint" / read_json(latest)["dir"])
        else:
            self._fresh()
        self.arrays = self._device_buffer()

    # --- state ---
    def _fresh(self) -> None:
        cfg = self.cfg
        self.state = sac.init(jax.random.PRNGKey(cfg.seed), self.spec, cfg.sac)
        self.buffer = ReplayBuffer(cfg.max_steps, self.spec.obs_dim, self.spec.act_dim)
        self.rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0]))
        self.driver = {"step": 0, "episode": 0, "evaluations": 0, "done": None, "last_checkpoint": 0,
                       "train_returns": [], "best_eval": None, "best_step": None, "wall_s": 0.0}
        if (self.out / "log.jsonl").exists():
            (self.out / "log.jsonl").unlink()

    def _restore(self, ckpt: Path) -> None:
        self.state = checkpoint.load(ckpt / "sac.msgpack")
        if self.state.config != self.cfg.sac:
            raise ValueError(f"{ckpt / 'sac.msgpack'}: SAC config differs from {self.out / 'config.json'}")
        self.buffer = ReplayBuffer.load(ckpt / "buffer.npz")
        self.driver = read_json(ckpt / "driver.json")
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = self.driver.pop("rng_state")
        # The log may run past the checkpoint (evaluations after it): cut it back.
        log = self.out / "log.jsonl"
        if log.is_file():
            lines = [ln for ln in log.read_text().splitlines()
                     if ln and int(read_json_line(ln)["step"]) <= self.driver["step"]]
            atomic_write_text(log, "".join(ln + "\n" for ln in lines))
        self.print(f"resumed from {ckpt} at step {self.driver['step']:,}")

    def _device_buffer(self) -> BufferArrays:
        arrays = self.buffer.arrays()
        return arrays.replace(size=jnp.asarray(self.driver["step"], jnp.int32))

    def _checkpoint(self) -> None:
        step = self.driver["step"]
        root = self.out / "checkpoint"
        ckpt = root / f"step_{step:09d}"
        if ckpt.exists():
            shutil.rmtree(ckpt)
        checkpoint.save(self.state, ckpt / "sac.msgpack")
        self.buffer.save(ckpt / "buffer.npz")
        atomic_write_json(ckpt / "driver.json", {**self.driver, "rng_state": self.rng.bit_generator.state})
        atomic_write_json(root / "latest.json", {"dir": ckpt.name, "step": step})
        for old in sorted(root.glob("step_*"))[: -self.cfg.keep_checkpoints]:
            shutil.rmtree(old, ignore_errors=True)
        self.driver["last_checkpoint"] = step

    # --- the loop ---
    def policy(self) -> BehaviorPolicy:
        return BehaviorPolicy.from_sac(self.state, self.cfg.env, info={})

    def _train_block(self) -> dict:
        cfg, step = self.cfg, self.driver["step"]
        if step == cfg.warmup_steps:  # first block: everything collected so far
            self.arrays = self._device_buffer()
        else:
            s = slice(step - cfg.update_every, step)
            rows = {k: getattr(self.buffer, k)[s] for k in _FIELDS}
            self.arrays = _insert(self.arrays, rows, jnp.asarray(s.start, jnp.int32))
        self.arrays = self.arrays.replace(size=jnp.asarray(step, jnp.int32))
        key = jax.random.fold_in(jax.random.PRNGKey(self.cfg.seed), step)
        self.state, metrics = sac.train(self.state, self.arrays, cfg.update_every, key)
        return metrics

    def _evaluate(self) -> tuple[np.ndarray, dict]:
        """Returns of the deterministic episodes, and the walking ant's measures ({} otherwise)."""
        cfg, k = self.cfg, self.driver["evaluations"]
        seeds = [_eval_seed(cfg.seed, k, i) for i in range(cfg.eval_episodes)]
        self.driver["evaluations"] = k + 1
        if cfg.env == ANT_WALKER:
            m = evaluate_walker(self.policy(), seeds, horizon=cfg.horizon)
            m.pop("settings")
            return np.array(m.pop("returns")), {f"eval/{name}": v for name, v in m.items()}
        return evaluate_policy(self.policy(), cfg.env, cfg.eval_episodes, seeds, horizon=cfg.horizon), {}

    def run(self, max_wall_s: float | None = None, stop_at_step: int | None = None) -> dict:
        """Train until the target, `max_steps`, `max_wall_s` seconds or `stop_at_step` (the last
        two leave a resumable run; a checkpoint is written before returning). Returns the driver state."""
        cfg, d = self.cfg, self.driver
        if d["done"] is not None:
            self.print(f"{self.out}: already done ({d['done']}) at step {d['step']:,}")
            return d
        env, buf = self.env, self.buffer
        # XLA's threading and the CPU change float summation order, so a resumed run continues bit
        # for bit only on the same machine and flags: every start and resume records them (export
        # ships the list).
        d.setdefault("segments", []).append({"step": d["step"], **machine_record()})
        t_start, wall0 = time.time(), d["wall_s"]
        policy = self.policy()
        obs, _ = env.reset(seed=_episode_seed(cfg.seed, d["episode"]))
        ep_return, metrics, t_block, updates = 0.0, None, time.time(), 0
        one = np.zeros(1, bool)
        while d["step"] < cfg.max_steps:
            step = d["step"]
            if step < cfg.warmup_steps:
                action = self.rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            else:
                action = policy.act(obs[None], self.rng)[0]
            next_obs, reward, terminated, truncated, _ = env.step(action)
            buf.add(Transitions(
                observations=obs[None], actions=action[None], rewards=np.array([reward], np.float32),
                next_observations=next_obs[None], terminals=one | terminated,
                timeouts=one | (truncated and not terminated),
                episode_ids=np.array([d["episode"]], np.int64)), mark_recent=False)
            d["step"] = step = step + 1
            ep_return += reward
            obs = next_obs
            if step >= cfg.warmup_steps and step % cfg.update_every == 0:
                metrics = self._train_block()
                updates += cfg.update_every
                policy = self.policy()
            if step % cfg.eval_every == 0:
                returns, measures = self._evaluate()
                rate = updates / max(time.time() - t_block, 1e-9)
                self._log(returns, {**(metrics or {}), **measures}, rate, wall0 + time.time() - t_start)
                t_block, updates = time.time(), 0
                if d["best_eval"] is None or returns.mean() > d["best_eval"]:
                    d["best_eval"], d["best_step"] = float(returns.mean()), step
                    checkpoint.save(self.state, self.out / "best.msgpack")
                if cfg.target_return is not None and returns.mean() >= cfg.target_return:
                    d["done"] = "target"
                    checkpoint.save(self.state, self.out / "at_target.msgpack")
                    break
            if terminated or truncated:
                d["train_returns"] = (d["train_returns"] + [float(ep_return)])[-10:]
                d["episode"] += 1
                ep_return = 0.0
                obs, _ = env.reset(seed=_episode_seed(cfg.seed, d["episode"]))
                stop = (max_wall_s is not None and time.time() - t_start > max_wall_s) or \
                       (stop_at_step is not None and step >= stop_at_step)
                if step - d["last_checkpoint"] >= cfg.checkpoint_every or stop:
                    d["wall_s"] = wall0 + time.time() - t_start
                    self._checkpoint()
                if stop:
                    return d
        if d["done"] is None:
            d["done"] = "max_steps"
        d["wall_s"] = wall0 + time.time() - t_start
        self._checkpoint()
        self.print(f"{cfg.env}: done ({d['done']}) at step {d['step']:,} after {d['wall_s'] / 60:.1f} min")
        return d

    def _log(self, returns: np.ndarray, metrics: dict, updates_per_s: float, wall_s: float) -> None:
        d = self.driver
        line = {"step": d["step"], "episodes": d["episode"], "eval_return_mean": float(returns.mean()),
                "eval_return_std": float(returns.std()), "eval_returns": [float(r) for r in returns],
                "train_return_last10": float(np.mean(d["train_returns"])) if d["train_returns"] else None,
                "updates": int(self.state.step), "updates_per_s": float(updates_per_s),
                "wall_s": float(wall_s)}
        line.update({k: None if v is None else float(np.mean(np.asarray(v))) for k, v in metrics.items()})
        with open(self.out / "log.jsonl", "a") as f:
            f.write(json_line(line) + "\n")
        target = "no target" if self.cfg.target_return is None else f"target {self.cfg.target_return:.0f}"
        walk = "" if "eval/speed_mean" not in line else (
            f", {line['eval/speed_mean']:.2f} m/s, healthy {line['eval/healthy_share']:.0%}")
        self.print(f"{self.cfg.env} step {d['step']:>9,}: eval {line['eval_return_mean']:8.1f} "
                   f"+- {line['eval_return_std']:6.1f} ({target}){walk}, "
                   f"{updates_per_s:5.1f} updates/s, {wall_s / 60:6.1f} min")


def json_line(obj: dict) -> str:
    return json.dumps(obj, sort_keys=True)


def read_json_line(line: str) -> dict:
    return json.loads(line)


def json_roundtrip(obj: dict) -> dict:
    return json.loads(json.dumps(obj))
