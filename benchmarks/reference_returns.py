"""Reference returns for maze2d normalised scores, measured on activerl's own envs.

D4RL's protocol: a uniform random policy and the noiseless waypoint expert (`MazeExpert`,
goal = the task goal), each over many episodes with the evaluation reset, full horizon.
Writes `activerl/tasks/reference_returns.json` (read by `Task.reference_returns`).

    python benchmarks/reference_returns.py --episodes 100
"""

from __future__ import annotations

import dataclasses
import os
import shlex
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import tyro  # noqa: E402

from activerl.files import atomic_write_json  # noqa: E402
from activerl.tasks.maze2d import HORIZONS, Maze2dEnv  # noqa: E402
from activerl.tasks.maze_expert import MazeExpert  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "activerl" / "tasks" / "reference_returns.json"


@dataclasses.dataclass(frozen=True)
class Args:
    episodes: int = 100  # episodes per policy and maze
    seed: int = 0  # seeds the resets (episode k uses seed + k) and the random policy
    mazes: tuple[str, ...] = ("umaze", "medium", "large")  # which mazes to measure
    out: Path = OUT  # where the JSON goes


def run_episode(env: Maze2dEnv, policy, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    total, truncated = 0.0, False
    while not truncated:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        if terminated:
            raise RuntimeError("maze2d never terminates; got terminated=True")
    return total


def measure(maze: str, episodes: int, seed: int) -> dict:
    env = Maze2dEnv(maze)
    rng = np.random.default_rng(seed)
    expert = MazeExpert(env.layout, rng=np.random.default_rng(seed + 1))
    out = {}
    for name, policy in (("random", lambda o: rng.uniform(-1.0, 1.0, size=2)),
                         ("expert", lambda o: expert.act(o))):
        returns = []
        for k in range(episodes):
            expert.reset()
            returns.append(run_episode(env, policy, seed + k))
        r = np.asarray(returns)
        out[name] = {"mean": float(r.mean()), "std": float(r.std()), "episodes": episodes,
                     "sem": float(r.std(ddof=1) / np.sqrt(episodes)) if episodes > 1 else 0.0,
                     "min": float(r.min()), "max": float(r.max())}
    return out


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv)
    if args.episodes < 1:
        raise ValueError(f"Expect `episodes` to be positive, actually: {args.episodes}")
    command = "python benchmarks/reference_returns.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    result = {"command": command.strip(), "protocol": (
        "D4RL maze2d evaluation: reset uniform over free cells incl. the goal cell, +-0.1 position, "
        "N(0, 0.1) velocity; reward 1 within 0.5 of the goal; full horizon; random = uniform "
        "actions in [-1, 1]^2, expert = noiseless waypoint controller (MazeExpert) to the goal"),
        "horizons": HORIZONS, "mazes": {}}
    for maze in args.mazes:
        t0 = time.time()
        result["mazes"][maze] = measure(maze, args.episodes, args.seed)
        m = result["mazes"][maze]
        print(f"{maze:7s} random {m['random']['mean']:7.2f} +- {m['random']['std']:6.2f}   "
              f"expert {m['expert']['mean']:7.2f} +- {m['expert']['std']:6.2f}   "
              f"({args.episodes} episodes each, {time.time() - t0:.0f} s)")
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
