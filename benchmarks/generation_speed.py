"""Throughput of the maze2d generator and of the Minari write/read, on one maze.

    python benchmarks/generation_speed.py --maze large --num-samples 400000
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import tyro  # noqa: E402

from activerl.datasets.minari_io import read_minari, write_minari  # noqa: E402
from activerl.tasks.maze2d import DATASET_SIZES, HORIZONS, Maze2dEnv  # noqa: E402
from activerl.tasks.maze_generator import generate_maze2d  # noqa: E402
from activerl.tasks.maze_layouts import LAYOUTS  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Args:
    maze: str = "large"  # umaze, medium or large
    num_samples: int = 400_000  # transitions to generate
    seed: int = 0  # generator seed


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv)
    t0 = time.perf_counter()
    t = generate_maze2d(LAYOUTS[args.maze], args.num_samples, args.seed, HORIZONS[args.maze], progress=False)
    gen = time.perf_counter() - t0
    env = Maze2dEnv(args.maze)
    with tempfile.TemporaryDirectory() as root:
        t0 = time.perf_counter()
        write_minari(t, "activerl/speed-v0", root, observation_space=env.observation_space,
                     action_space=env.action_space, nq=2, env_spec=env.env_spec())
        write = time.perf_counter() - t0
        t0 = time.perf_counter()
        read_minari("activerl/speed-v0", root)
        read = time.perf_counter() - t0
    full = DATASET_SIZES[args.maze]
    rate = args.num_samples / gen
    print(f"maze {args.maze}: {args.num_samples:,} transitions generated in {gen:.1f} s ({rate:,.0f}/s); "
          f"Minari write {write:.1f} s, read+verify {read:.1f} s")
    scale = full / args.num_samples
    print(f"extrapolated to D4RL's {full:,}: generate {full / rate:.0f} s, write {write * scale:.0f} s, "
          f"read {read * scale:.0f} s, total make {(gen + write) * scale:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
