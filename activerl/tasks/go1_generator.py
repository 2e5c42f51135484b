"""The Go1 tasks' offline data: the scripted trot (`go1_trot.TrotPolicy`) on flat ground
(`go1-easy`), at commanded speeds around the task's 0.5 m/s, with noise on its joint targets.

Why the scripted trot, not a trained policy (the paper's data came from a policy trained on flat
ground in Isaac Gym): what the experiment needs of the data is walking on flat ground only, so that
every other terrain is new, and the scripted trot does that as measured in
../shared/notes/go1-recipe.md (0.49 m/s for a 0.5 m/s command, no fall in 20 s, 0 falls in 9
episodes at action noise 0.2). Training a walking policy here would be a second project (a PPO or
SAC run of hours on the shared cores, then its own checks) for data of the same kind. Like the
paper's flat-ground policy it never reacts to the heights it observes: it reads the simulator's
pose and velocity, not the observation.

Episode k draws everything from `np.random.default_rng([seed, k])`, in this order:
- the spawn: `env.reset(seed=...)`, at rest in the home pose facing +x over a cell centre of
  `go1-easy` (all flat, so only where on the grid it walks differs);
- the trot's commanded speed, uniform in `SPEED_RANGE` = [0.3, 0.7] m/s forward: the recipe's
  range (0.3-0.8) made symmetric about the reward's command (0.5 m/s), so the data brackets the
  tracked speed (noiseless 20 s returns: 17.7 at 0.3, 21.9 at 0.5, 13.0 at 0.8);
- the noise scale sigma, uniform in `NOISE_RANGE` = [0.1, 0.2] (the recipe's range): Gaussian
  noise of sigma on each of the 12 actions every step, i.e. 0.25 sigma rad on the joint targets
  (the env's action scale);
- the seed of the trot's own noise stream.
An episode runs `horizon` steps (the env's 1,000 = 20 s) or until the robot falls (the env's
termination: the trunk touches the ground): the fall is a terminal on its row, a whole episode's
last row a timeout. Outcomes: "fell" or "walked".

`sim_states[t]` is `env.sim_state()` before step t (pose, velocities, the last action, the reward
terms' feet memory and MuJoCo's warm start: `go1_env.STATE_SLICES`), so
`Go1TerrainEnv.reset_to(sim_states[t])` then `step(actions[t])` gives `next_observations[t]`,
`rewards[t]` and `terminals[t]` exactly. The episodes run in shards (`activerl.datasets.episode_shards`:
resumable, parallel) and the dataset is the first `num_samples` rows, the last episode cut with a
timeout: the same arrays however many workers ran and however often it was stopped.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from activerl.datasets.episode_shards import (
    ROW_FIELDS,
    OutcomeTally,
    checked_episodes_per_shard,
    empty_rows,
    generate_in_shards,
    write_shard,
)
from activerl.datasets.transitions import Transitions
from activerl.tasks.go1_env import HORIZON, NU, OBS_DIM, SIM_DIM, Go1TerrainEnv
from activerl.tasks.go1_trot import TrotPolicy

GENERATOR_VERSION = 1  # bump when the generator's output for a seed changes
DATA_TERRAIN = "go1-easy"
SPEED_RANGE = (0.3, 0.7)  # [m/s] the trot's commanded forward speed, per episode
NOISE_RANGE = (0.1, 0.2)  # sigma of the Gaussian action noise, per episode
SHARD_EPISODES = 20  # 20,000 rows, ~10-20 s on one core: what a kill can lose per worker


def _rows(n: int) -> dict[str, np.ndarray]:
    return empty_rows(n, OBS_DIM, NU, SIM_DIM)


def run_episodes(env: Go1TerrainEnv, seed: int, first: int, count: int,
                 horizon: int = HORIZON) -> dict[str, np.ndarray]:
    """Episodes first .. first + count - 1 of the trot in `env` (module docstring): their rows
    (`ROW_FIELDS`), with `lengths` and `outcomes` ("fell" or "walked") per episode."""
    rows = _rows(count * horizon)
    obs, next_obs, actions, rewards, sims = (rows[f] for f in ROW_FIELDS[:5])
    lengths, outcomes = [], []
    kept = 0
    for k in range(first, first + count):
        rng = np.random.default_rng([seed, k])
        o, _ = env.reset(seed=int(rng.integers(2**31)))
        speed, noise = rng.uniform(*SPEED_RANGE), rng.uniform(*NOISE_RANGE)
        policy = TrotPolicy(env, speed=speed, noise=noise, seed=int(rng.integers(2**63)))
        terminated = False
        t = kept
        for t in range(kept, kept + horizon):
            obs[t], sims[t] = o, env.sim_state()
            actions[t] = policy.act()
            o, rewards[t], terminated, _, _ = env.step(actions[t])
            next_obs[t] = o
            if terminated:
                break
        rows["terminals"][t], rows["timeouts"][t] = terminated, not terminated
        lengths.append(t + 1 - kept)
        outcomes.append("fell" if terminated else "walked")
        kept = t + 1
    return {**{f: a[:kept] for f, a in rows.items()}, "lengths": np.array(lengths, np.int64),
            "outcomes": np.array(outcomes)}


def generate_shard(index: int, seed: int, episodes_per_shard: int, horizon: int, work_dir: str
                   ) -> tuple[int, np.ndarray, list[str]]:
    """Shard `index` in a fresh `go1-easy` env, written to the work dir."""
    env = Go1TerrainEnv(DATA_TERRAIN, horizon=horizon)
    arrays = run_episodes(env, seed, index * episodes_per_shard, episodes_per_shard, horizon)
    return write_shard(work_dir, index, arrays)


def generate_go1(num_samples: int, seed: int, progress=None, workers: int = 1,
                 work_dir: str | os.PathLike | None = None, episodes_per_shard: int | None = None,
                 horizon: int = HORIZON) -> tuple[Transitions, dict]:
    """`num_samples` flat-ground trot transitions, and a summary of the episodes kept (the cut last
    one included): {"episodes", "falls", "fall_share", "outcomes"}.

    horizon: steps per episode (the env's 1,000 by default); progress: an `activerl.progress`
    reporter or None; workers: processes running shards; work_dir: where the shards are kept and
    found when resuming (default a temporary directory, removed). The arrays do not depend on
    `workers`, `work_dir` or `episodes_per_shard`. More than one worker spawns processes, which
    import the caller's `__main__`: a script needs a `__main__` guard.
    """
    episodes_per_shard = checked_episodes_per_shard(num_samples, workers, horizon, episodes_per_shard,
                                                    SHARD_EPISODES)
    tally = OutcomeTally(num_samples, progress)
    run_shard = functools.partial(generate_shard, seed=seed, episodes_per_shard=episodes_per_shard,
                                  horizon=horizon)
    # what the shards depend on (shards made otherwise are removed)
    settings = {"generator_version": GENERATOR_VERSION, "terrain": DATA_TERRAIN, "seed": seed,
                "episodes_per_shard": episodes_per_shard, "horizon": horizon}
    out = generate_in_shards(
        tally, run_shard, work_dir, settings, episodes_per_shard, _rows, workers,
        f"generating {DATA_TERRAIN} trot data ({workers} worker{'s' if workers > 1 else ''})",
        f"{DATA_TERRAIN} trot data", temp_prefix="go1-shards-")
    t = Transitions(**out, source=f"<generated {DATA_TERRAIN} trot, {num_samples} samples, seed {seed}>")
    falls = tally.outcomes.get("fell", 0)
    summary = {"episodes": tally.episodes, "falls": falls, "fall_share": falls / max(tally.episodes, 1),
               "outcomes": dict(sorted(tally.outcomes.items()))}
    return t, summary
