"""Policy steps per second of the Go1 terrain env on one core, heights observed (issue 48's bar: 1,500).

    python benchmarks/go1_env_speed.py --steps 5000 --core 0

On each terrain the scripted trot (noise 0.1, the flat-ground data's kind) walks from seeded cell
centres, a new episode after each fall or 20 s. Printed per terrain: env steps/s counting only
`env.step` (physics, contacts, reward, the 235-D observation), by the wall clock and by this
thread's CPU time (on a shared machine the latter is near what a free core gives); the wall rate
with the trot's own time added; a zero action's rate (standing still); and MuJoCo's physics share
of a step (its time in a separate run of the same trot). The machine record comes first.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time

import mujoco
import numpy as np
import tyro

from activerl.machine import machine_record
from activerl.tasks.go1_env import DECIMATION, Go1TerrainEnv
from activerl.tasks.go1_terrain import LAYOUTS
from activerl.tasks.go1_trot import TrotPolicy


@dataclasses.dataclass(frozen=True)
class Args:
    steps: int = 5000  # policy steps timed per terrain
    terrains: tuple[str, ...] = tuple(LAYOUTS)
    core: int | None = None  # pin the process to this CPU (None: leave the mask as it is)
    seed: int = 0


def rates(terrain: str, steps: int, seed: int) -> dict:
    env = Go1TerrainEnv(terrain)
    env.reset(seed=seed)
    policy = TrotPolicy(env, noise=0.1, seed=seed)
    in_env = in_policy = cpu = 0.0
    episodes = 1
    for _ in range(steps):
        t0 = time.perf_counter()
        a = policy.act()
        t1 = time.perf_counter()
        c1 = time.thread_time()
        _, _, term, trunc, _ = env.step(a)
        cpu += time.thread_time() - c1
        t2 = time.perf_counter()
        in_policy += t1 - t0
        in_env += t2 - t1
        if term or trunc:
            env.reset()
            policy.reset()
            episodes += 1
    env.reset(seed=seed)
    zero = np.zeros(12)
    t0 = time.perf_counter()
    for _ in range(steps):
        if env.step(zero)[3]:
            env.reset()
    standing = time.perf_counter() - t0
    # Physics alone, from the trot's start state: MuJoCo's share of a walking step.
    env.reset(seed=seed)
    policy.reset()
    m, d = env.model, env.data
    physics = 0.0
    for _ in range(min(steps, 1000)):
        d.ctrl[:] = env.home + 0.25 * policy.act()
        c0 = time.thread_time()
        mujoco.mj_step(m, d, nstep=DECIMATION)
        physics += time.thread_time() - c0
        if d.qpos[2] < 0.1 + env.terrain.sample(d.qpos[0:1], d.qpos[1:2])[0]:
            env.reset()
            policy.reset()
    physics_per_step = physics / min(steps, 1000)
    return {"terrain": terrain, "steps": steps, "episodes": episodes,
            "env_steps_per_s": steps / in_env, "env_steps_per_cpu_s": steps / cpu,
            "with_trot_steps_per_s": steps / (in_env + in_policy),
            "zero_action_steps_per_s": steps / standing,
            "physics_share": physics_per_step / (cpu / steps)}  # both in CPU time


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv)
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    print(json.dumps(machine_record()))
    for terrain in args.terrains:
        r = rates(terrain, args.steps, args.seed)
        print(f"{terrain}: env {r['env_steps_per_s']:,.0f} steps/s "
              f"({r['env_steps_per_cpu_s']:,.0f} per CPU s), "
              f"with the trot {r['with_trot_steps_per_s']:,.0f}, "
              f"zero action {r['zero_action_steps_per_s']:,.0f}; "
              f"physics about {100 * r['physics_share']:.0f}% of a step; {r['episodes']} episodes")
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
