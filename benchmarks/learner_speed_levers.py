"""Levers on our learners' speed, measured one after the other in this script (issue 49).

    PYTHONPATH=. python benchmarks/learner_speed_levers.py            # every lever, 2 rounds
    PYTHONPATH=. python benchmarks/learner_speed_levers.py --rounds 3 --steps 3000

Each variant runs in its own single-threaded child process (XLA flags are read once, at import),
on one core (`taskset`-style affinity), in rounds A B C ... A B C ... so that drift on a shared
machine hits all of them alike; the best round of each is printed with its ratio to the baseline,
and, where a lever changes the arithmetic, whether 200 updates from the same state still give
bit-identical parameters. Same synthetic data and sizes as `learner_throughput.py`.

Levers:
- XLA CPU flags: XNNPACK or oneDNN for the dots, the legacy (non-thunk) runtime.
- TD3+BC's critics as one stacked network (ours: `nn.vmap` over the members, whose first layer
  XLA lowers to one [B, in] x [in, 2H] product) against two separate critics.
- Seeds under `jax.vmap`: the delayed actor update's `cond` turns into a select that computes
  the actor on every step; `training.vmap_seeds` keeps the step counter unbatched so it stays
  a `cond`.
- TD3+BC's actor loss through the first critic alone (ours) against the whole ensemble with the
  second member's output dropped (before issue 49's profile, `learner_step_profile.py`, showed
  those products: 6% of an update spent on gradients that are zero).
- bf16 matmuls: only where the CPU has bf16 arithmetic (AVX512_BF16 or AMX); reported, not run,
  where it has not.
- Batch size (64 and 1024 against 256): not a lever (it changes the algorithm) but a probe. A step
  costs a + b * B: the fixed part a (dispatch of each op, the optimiser's elementwise work, the
  actor's delayed branch) against the per-sample part b (the products). Two batch sizes give a and
  b, and so the share of a batch-256 step that no faster matmul could remove.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SINGLE = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
FLAGS = {
    "baseline": SINGLE,
    "xnnpack": SINGLE + " --xla_cpu_use_xnnpack=true",
    "onednn": SINGLE + " --xla_cpu_use_onednn=true",
    "no-thunks": SINGLE + " --xla_cpu_use_thunk_runtime=false",
}
# variant -> (flags, learner, structure)
VARIANTS = {
    "td3bc": ("baseline", "td3bc", "current"),
    "td3bc xnnpack": ("xnnpack", "td3bc", "current"),
    "td3bc onednn": ("onednn", "td3bc", "current"),
    "td3bc no-thunks": ("no-thunks", "td3bc", "current"),
    "td3bc separate critics": ("baseline", "td3bc", "separate-critics"),
    "td3bc 2 seeds vmap (select)": ("baseline", "td3bc", "vmap2"),
    "td3bc 2 seeds vmap_seeds (cond)": ("baseline", "td3bc", "vmap_seeds2"),
    "iql": ("baseline", "iql", "current"),
    "iql xnnpack": ("xnnpack", "iql", "current"),
    "td3bc both critics in the actor loss": ("baseline", "td3bc", "actor-both-critics"),
    "td3bc batch 64": ("baseline", "td3bc", "batch64"),
    "td3bc batch 1024": ("baseline", "td3bc", "batch1024"),
    "iql batch 1024": ("baseline", "iql", "batch1024"),
}
BIT_CHECK = {"td3bc", "td3bc both critics in the actor loss", "td3bc xnnpack", "td3bc onednn",
             "td3bc no-thunks",
             "iql", "iql xnnpack"}


def has_bf16() -> bool:
    with open("/proc/cpuinfo") as f:
        flags = f.read()
    return "avx512_bf16" in flags or "amx_bf16" in flags


def child(variant: str, steps: int, core: int) -> dict:
    """Runs in the child: time `steps` updates of one variant; returns steps/s (per seed summed)."""
    os.sched_setaffinity(0, {core})
    import dataclasses

    import jax
    import numpy as np

    sys.path.insert(0, os.path.dirname(__file__))
    from learner_throughput import N_DATA, synthetic

    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.datasets.transitions import DataSpec, Transitions
    from activerl.learners import get_learner
    from activerl.learners.training import vmap_seeds

    _, name, structure = VARIANTS[variant]
    data = synthetic()
    t = Transitions(**data, timeouts=np.zeros(N_DATA, bool), episode_ids=np.zeros(N_DATA, np.int64))
    spec, buffer = DataSpec.from_transitions(t), ReplayBuffer.from_transitions(t).arrays()
    defn = get_learner(name)
    batch = int(structure[len("batch"):]) if structure.startswith("batch") else 256
    cfg = dataclasses.replace(defn.config_cls(), hidden_dims=(256, 256), batch_size=batch)
    seeds = 2 if structure.startswith("vmap") else 1
    if structure == "separate-critics":
        train, state = separate_critics_train(spec, cfg)
    elif structure == "actor-both-critics":
        from activerl.learners import td3bc

        td3bc.actor_loss = actor_loss_both_critics  # read at trace time by td3bc.update
        train, state = defn.train, defn.init(jax.random.PRNGKey(0), spec, cfg)
    elif seeds == 1:
        train, state = defn.train, defn.init(jax.random.PRNGKey(0), spec, cfg)
    else:
        states = jax.vmap(lambda k: defn.init(k, spec, cfg))(jax.random.split(jax.random.PRNGKey(0), seeds))
        if structure == "vmap2":
            train = jax.jit(jax.vmap(lambda s, b, k: defn.train(s, b, steps, k), in_axes=(0, None, 0)))
        else:
            train = vmap_seeds(lambda s, b, k: defn.train(s, b, steps, k), in_axes=(0, None, 0))
        state = states

    def run(state, key):
        if seeds == 1:
            return train(state, buffer, steps, key)
        return train(state, buffer, jax.random.split(key, seeds))

    out, _ = run(state, jax.random.PRNGKey(1))  # compiles
    jax.block_until_ready(out)
    start = time.perf_counter()
    out, _ = run(out, jax.random.PRNGKey(2))
    jax.block_until_ready(out)
    rate = seeds * steps / (time.perf_counter() - start)
    bits = None
    if variant in BIT_CHECK:  # 200 updates from the initial state, flattened parameters
        short, _ = defn.train(defn.init(jax.random.PRNGKey(0), spec, cfg), buffer, 200, jax.random.PRNGKey(3))
        import hashlib

        leaves = jax.tree_util.tree_leaves((short.actor, short.critic))
        bits = hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in leaves)).hexdigest()[:16]
    return {"rate": rate, "param_sum": bits}


def actor_loss_both_critics(params, state, batch):
    """TD3+BC's actor loss as it was: Q from both critics, the second dropped. Only for timing."""
    import jax
    import jax.numpy as jnp

    from activerl.learners import td3bc

    cfg = state.config
    pi = td3bc._actor(cfg, state.spec).apply(params, batch.observations).mean
    q = td3bc._critic(cfg).apply(state.critic, batch.observations, pi)[0]
    alpha = td3bc.bc_alpha(cfg, td3bc.finetune_progress(state))
    lmbda = jax.lax.stop_gradient(alpha / jnp.abs(q).mean())
    bc_mse = ((pi - batch.actions) ** 2).mean()
    loss = -lmbda * q.mean() + cfg.bc_weight * bc_mse
    return loss, {"actor/loss": loss, "actor/bc_mse": bc_mse, "actor/lambda": lmbda, "actor/alpha": alpha}


def separate_critics_train(spec, cfg):
    """TD3+BC with two independent critic MLPs (two narrow products per layer instead of the
    stacked ensemble's one); otherwise the same update. Only for timing."""
    import functools

    import flax.linen as nn
    import jax
    import jax.numpy as jnp

    from activerl.datasets.replay_buffer import sample_batch
    from activerl.learners import td3bc
    from activerl.learners.networks import Critic

    class TwoCritics(td3bc.CriticEnsemble):
        @nn.compact
        def __call__(self, obs, actions):
            qs = [Critic(self.hidden_dims, self.layer_norm, self.init_scheme, name=f"q{i}")(obs, actions)
                  for i in range(self.n)]
            return jnp.stack(qs)

    # td3bc builds its critic through `_critic` at trace time: this child process times the other one
    td3bc._critic = lambda config: TwoCritics(config.hidden_dims, n=2)
    state = td3bc.init.__wrapped__(jax.random.PRNGKey(0), spec, cfg)
    update = td3bc.update.__wrapped__

    @functools.partial(jax.jit, static_argnames="n_steps")
    def train(state, buffer, n_steps, key):
        def step(state, k):
            bk, uk = jax.random.split(k)
            return update(state, sample_batch(buffer, bk, cfg.batch_size), uk)
        return jax.lax.scan(step, state, jax.random.split(key, n_steps))

    return train, state


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=2000, help="timed updates per variant and round")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--core", type=int, default=0)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.steps, args.core)))
        return
    best: dict[str, dict] = {}
    for r in range(args.rounds):
        for v in args.variants:
            env = {**os.environ, "XLA_FLAGS": FLAGS[VARIANTS[v][0]], "PYTHONPATH": os.pathsep.join(
                [os.getcwd(), os.environ.get("PYTHONPATH", "")])}
            proc = subprocess.run([sys.executable, __file__, "--child", v, "--steps", str(args.steps),
                                   "--core", str(args.core)], capture_output=True, text=True, env=env)
            if proc.returncode != 0:
                print(f"round {r} {v}: failed\n{proc.stderr[-2000:]}", flush=True)
                continue
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            print(f"round {r} {v}: {res['rate']:.1f} updates/s", flush=True)
            if v not in best or res["rate"] > best[v]["rate"]:
                best[v] = res
    print()
    print(f"bf16 arithmetic on this CPU: {'yes' if has_bf16() else 'no (no AVX512_BF16 / AMX): not run'}")
    print("| variant | updates/s (best round) | vs its baseline | params after 200 updates |")
    print("|---|---|---|---|")
    for v, res in best.items():
        base = best.get("iql" if VARIANTS[v][1] == "iql" else "td3bc")
        ratio = f"{res['rate'] / base['rate']:.2f}x" if base else "-"
        same = "-"
        if res["param_sum"] is not None and base is not None:
            ref = best["iql" if VARIANTS[v][1] == "iql" else "td3bc"]
            same = "(no reference)" if ref.get("param_sum") is None else (
                "identical" if res["param_sum"] == ref["param_sum"] else "differ")
        print(f"| {v} | {res['rate']:.1f} | {ratio} | {same} |")
    for name in ("td3bc", "iql"):
        if name in best and f"{name} batch 1024" in best:
            # t(B) = a + b B from the two batch sizes: the fixed share of a batch-256 step
            t256, t1024 = 1.0 / best[name]["rate"], 1.0 / best[f"{name} batch 1024"]["rate"]
            b = (t1024 - t256) / (1024 - 256)
            a = t256 - 256 * b
            print(f"{name}: a step costs {1e3 * a:.2f} ms + {1e6 * b:.2f} us per sample; at batch 256 "
                  f"the fixed part is {100 * a / t256:.0f}% of the step ({1e3 * t256:.2f} ms)")


if __name__ == "__main__":
    main()
