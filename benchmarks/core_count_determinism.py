"""Does a seed reproduce across the number of cores a process may use? TD3+BC updates under taskset.

    PYTHONPATH=. python benchmarks/core_count_determinism.py            # cores 0 and 0,1, twice each

Each child process runs the same 300 jitted TD3+BC updates (same seed, same synthetic batches,
the XLA flags of the parent: set them as the maze runs do) under `taskset -c CORES` and prints a
hash of the final learner state. Equal hashes for the same core list and different ones across
lists mean a run reproduces bit for bit only at the same core count, which is why machine.jsonl
records `cpus_usable`. Linux only (taskset).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys


def child(steps: int) -> str:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from activerl.datasets.replay_buffer import Batch
    from activerl.datasets.transitions import DataSpec
    from activerl.learners import td3bc

    spec = DataSpec(4, 2, (-1.0, -1.0), (1.0, 1.0), (0.0,) * 4, (1.0,) * 4)
    state = td3bc.init(jax.random.PRNGKey(0), spec)
    rng = np.random.default_rng(0)
    size = 256

    def array(*shape):
        return jnp.asarray(rng.normal(size=shape).astype(np.float32))

    batches = [Batch(array(size, 4), array(size, 2), array(size), array(size, 4), jnp.zeros(size))
               for _ in range(50)]
    update, key = jax.jit(td3bc.update), jax.random.PRNGKey(1)
    for i in range(steps):
        key, k = jax.random.split(key)
        state, _ = update(state, batches[i % len(batches)], k)
    leaves = jax.tree_util.tree_leaves(state)
    return hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in leaves)).hexdigest()[:16]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cores", nargs="+", default=["0", "0,1"], help="taskset core lists to compare")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(child(args.steps))
        return
    print("XLA_FLAGS:", os.environ.get("XLA_FLAGS", "(unset)"))
    hashes: dict[str, set[str]] = {}
    for cores in args.cores:
        for _ in range(args.repeats):
            out = subprocess.run(["taskset", "-c", cores, sys.executable, __file__, "--child",
                                  "--steps", str(args.steps)], capture_output=True, text=True, check=True)
            h = out.stdout.strip().splitlines()[-1]
            hashes.setdefault(cores, set()).add(h)
            print(f"cores {cores}: {h}")
    same_within = all(len(h) == 1 for h in hashes.values())
    same_across = len(set().union(*hashes.values())) == 1
    print(f"same within each core list: {same_within}; same across core lists: {same_across}")


if __name__ == "__main__":
    main()
