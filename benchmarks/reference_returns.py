"""Reference returns for the maze2d, roundabout and go1 normalised scores, measured on activerl's own envs.

maze2d, D4RL's protocol: a uniform random policy and the noiseless waypoint expert (`MazeExpert`,
goal = the task goal), each over many episodes with the evaluation reset, full horizon.
roundabout: a uniform random policy (0) and the route expert to the west exit (100), from the
task's evaluation reset (the south entry, as the data's starts, in traffic), to the episode's end.
go1: on each terrain from the evaluation reset (a seeded cell centre), to a fall or 20 s: uniform
random actions, standing still (a zero action) and the noiseless scripted trot at the command
(0.5 m/s), each with its falls and distance; the score uses random (0) and the trot (100) on
go1-easy (`Go1Task.reference_returns`).
Writes `activerl/tasks/reference_returns.json` (read by `Task.reference_returns`); a family not
measured in this run keeps its entry from the file.

    python benchmarks/reference_returns.py --episodes 100 --families maze2d
    python benchmarks/reference_returns.py --episodes 100 --families roundabout
    python benchmarks/reference_returns.py --episodes 20 --families go1
"""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import tyro  # noqa: E402

from activerl.files import atomic_write_json  # noqa: E402
from activerl.tasks.go1 import Go1Task  # noqa: E402
from activerl.tasks.go1_env import ACTION_BOUND, COMMAND  # noqa: E402
from activerl.tasks.go1_terrain import LAYOUTS as GO1_LAYOUTS  # noqa: E402
from activerl.tasks.go1_trot import TrotPolicy  # noqa: E402
from activerl.tasks.maze2d import HORIZONS, Maze2dEnv  # noqa: E402
from activerl.tasks.maze_expert import MazeExpert  # noqa: E402
from activerl.tasks.roundabout import RoundaboutTask  # noqa: E402
from activerl.tasks.roundabout_env import START_NOISE  # noqa: E402
from activerl.tasks.roundabout_expert import RouteExpert  # noqa: E402
from activerl.tasks.roundabout_generator import outcome  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "activerl" / "tasks" / "reference_returns.json"


@dataclasses.dataclass(frozen=True)
class Args:
    episodes: int = 100  # episodes per policy and maze
    seed: int = 0  # seeds the resets (episode k uses seed + k) and the random policy
    mazes: tuple[str, ...] = ("umaze", "medium", "large")  # which mazes to measure
    families: tuple[str, ...] = ("maze2d", "roundabout")  # which task families to measure (also go1)
    goal_exit: str = "west"  # roundabout: the exit of the expert that scores 100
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


def _summary(returns) -> dict:
    r = np.asarray(returns, dtype=np.float64)
    return {"mean": float(r.mean()), "std": float(r.std()), "episodes": len(r),
            "sem": float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0,
            "min": float(r.min()), "max": float(r.max())}


def measure_roundabout(episodes: int, seed: int, goal_exit: str) -> dict:
    """Random and goal-exit expert returns from the task's evaluation reset (episode k: seed + k),
    each with how its episodes ended."""
    env = RoundaboutTask().make_env()
    rng = np.random.default_rng(seed)
    out = {}
    for name in ("random", "expert"):
        returns, ends = [], {}
        for k in range(episodes):
            env.reset(seed=seed + k)
            expert = RouteExpert(env, goal_exit)
            expert.reset()
            total = 0.0
            while True:
                action = rng.uniform(-1.0, 1.0, size=2) if name == "random" else expert.act()
                _, reward, terminated, truncated, info = env.step(action)
                total += reward
                if terminated or truncated:
                    break
            returns.append(total)
            ends[outcome(info)] = ends.get(outcome(info), 0) + 1
        out[name] = {**_summary(returns), "outcomes": dict(sorted(ends.items()))}
    return out


def measure_go1(episodes: int, seed: int) -> dict:
    """Per go1 terrain: random, standing and trot returns from the evaluation reset (episode k:
    seed + k), each with its falls and the base's mean distance travelled [m]."""
    out = {}
    for terrain in GO1_LAYOUTS:
        env = Go1Task(terrain).make_env()
        rng = np.random.default_rng(seed)
        out[terrain] = {}
        for name in ("random", "standing", "expert"):
            returns, falls, distances = [], 0, []
            for k in range(episodes):
                env.reset(seed=seed + k)
                start = env.sim_state()[:2]
                trot = TrotPolicy(env, speed=float(COMMAND[0])) if name == "expert" else None
                total = 0.0
                while True:
                    if name == "random":
                        action = rng.uniform(-ACTION_BOUND, ACTION_BOUND, size=12).astype(np.float32)
                    else:
                        action = np.zeros(12, np.float32) if trot is None else trot.act()
                    _, reward, terminated, truncated, _ = env.step(action)
                    total += reward
                    if terminated or truncated:
                        break
                returns.append(total)
                falls += int(terminated)
                distances.append(float(np.hypot(*(env.sim_state()[:2] - start))))
            out[terrain][name] = {**_summary(returns), "falls": falls, "distance": float(np.mean(distances))}
    return out


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv)
    if args.episodes < 1:
        raise ValueError(f"Expect `episodes` to be positive, actually: {args.episodes}")
    unknown = set(args.families) - {"maze2d", "roundabout", "go1"}
    if unknown:
        raise ValueError(f"unknown families {sorted(unknown)}; known: maze2d, roundabout, go1")
    command = ("python benchmarks/reference_returns.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))).strip()
    result = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if "roundabout" in args.families:
        t0 = time.time()
        result["roundabout"] = {"command": command, "protocol": (
            f"roundabout evaluation reset: the ego on the south entry, its start uniform in {START_NOISE} "
            f"(ser lane), highway-env's IDM traffic, horizon 125; random = uniform actions in [-1, 1]^2, "
            f"expert = RouteExpert to the {args.goal_exit} exit"),
            "horizon": RoundaboutTask().horizon,
            **measure_roundabout(args.episodes, args.seed, args.goal_exit)}
        for name, m in result["roundabout"].items():
            if name in ("random", "expert"):
                print(f"roundabout {name} {m['mean']:.3f} +- {m['std']:.3f} {m['outcomes']}")
        print(f"({args.episodes} episodes each, {time.time() - t0:.0f} s)")
    if "go1" in args.families:
        t0 = time.time()
        result["go1"] = {"command": command, "protocol": (
            "go1 evaluation reset: at rest in the home pose over a seeded cell's centre, facing +x; to a "
            "fall (trunk contact) or 1,000 steps (20 s); random = uniform actions in [-4, 4]^12, standing = "
            "a zero action (the home pose held), expert = the noiseless scripted trot (TrotPolicy) at the "
            f"command {float(COMMAND[0])} m/s; the score: random = 0, expert on go1-easy = 100"),
            "horizon": Go1Task("go1-easy").horizon, "terrains": measure_go1(args.episodes, args.seed)}
        for terrain, m in result["go1"]["terrains"].items():
            print(f"{terrain:10s} " + "   ".join(
                f"{name} {v['mean']:6.2f} +- {v['std']:5.2f} (falls {v['falls']}, {v['distance']:5.2f} m)"
                for name, v in m.items()))
        print(f"({args.episodes} episodes each, {time.time() - t0:.0f} s)")
    if "maze2d" in args.families:
        result.update(_measure_mazes(args, command))
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")
    return 0


def _measure_mazes(args: Args, command: str) -> dict:
    result = {"command": command, "protocol": (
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
    return result


if __name__ == "__main__":
    sys.exit(main())
