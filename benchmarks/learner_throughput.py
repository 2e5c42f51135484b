"""Gradient steps per second: our JAX TD3+BC, IQL and CQL against PyTorch peers, one after the other.

    PYTHONPATH=. python benchmarks/learner_throughput.py                 # JAX side only
    PYTHONPATH=. /work/bench-venv/bin/python benchmarks/learner_throughput.py   # + PyTorch, d3rlpy

Every side trains on the same synthetic data (obs 17, act 6 as HalfCheetah; 100k transitions),
256x256 MLPs, batch 256, TD3+BC's actor every 2 steps; each rate includes batch sampling.
Ours: one `train(n_steps)` call (a lax.scan) after a compile-only warm-up of the same length.
"plain PyTorch": a CORL-style TD3+BC (eager, same sizes) written here. d3rlpy 2.8:
`TD3PlusBC` and `IQL` through `update()` on sampled batches. Run it alone on the machine:
two CPU-heavy processes slow each other many-fold.

FLOP/s: the matmul FLOPs of one TD3+BC and one IQL step counted by hand (2 * B * multiply-adds;
a backward pass counted as twice its forward, TD3+BC's actor step every 2nd step), times our
rate on one core, over the FP32 rate of a large `jnp.dot` on that core measured in the same run
(the ceiling a learner can reach there), and over the rate of chained products of the learner's
own shapes ([256, 256] x [256, 256], [256, 23] x [23, 256]: what the same core gives matmuls this
small), beside the core's nominal peak (GHz x FLOP/cycle: 64 with
AVX-512, 32 with AVX2, both with 2 FMA units). Those measurements run in a child process pinned to the
core before it imports JAX: XLA's single-thread flags (the sweeps', set here unless XLA_FLAGS is
given) still let a large dot use every core. The peer comparison runs unpinned (torch on every core).
`--cql-settings` adds CQL at the roundabout's shapes, ours against d3rlpy's, per setting.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

OBS, ACT, N_DATA, BATCH, HIDDEN = 17, 6, 100_000, 256, 256


def synthetic(seed: int = 0, obs_dim: int = OBS, act_dim: int = ACT):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(N_DATA, obs_dim)).astype(np.float32)
    return dict(observations=obs, actions=np.tanh(rng.normal(size=(N_DATA, act_dim))).astype(np.float32),
                rewards=rng.normal(size=N_DATA).astype(np.float32),
                next_observations=(obs + 0.1 * rng.normal(size=obs.shape)).astype(np.float32),
                terminals=rng.random(N_DATA) < 0.01)


# --- Ours (JAX) ---


def bench_ours(name: str, steps: int, data: dict, **overrides) -> float:
    import jax

    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.datasets.transitions import DataSpec, Transitions
    from activerl.learners import get_learner

    t = Transitions(**data, timeouts=np.zeros(N_DATA, bool), episode_ids=np.zeros(N_DATA, np.int64))
    spec, buffer = DataSpec.from_transitions(t), ReplayBuffer.from_transitions(t).arrays()
    defn = get_learner(name)
    cfg = dataclasses.replace(defn.config_cls(), **{"hidden_dims": (HIDDEN, HIDDEN), "batch_size": BATCH,
                                                   **overrides})
    state = defn.init(jax.random.PRNGKey(0), spec, cfg)
    state, _ = defn.train(state, buffer, steps, jax.random.PRNGKey(1))  # warm-up: compiles
    jax.block_until_ready(state)
    start = time.perf_counter()
    state, _ = defn.train(state, buffer, steps, jax.random.PRNGKey(2))
    jax.block_until_ready(state)
    return steps / (time.perf_counter() - start)


def td3bc_flops_per_step(obs: int = OBS, act: int = ACT, hidden: int = HIDDEN, batch: int = BATCH) -> float:
    critic = (obs + act) * hidden + hidden * hidden + hidden  # multiply-adds of one Q pass per row
    actor = obs * hidden + hidden * hidden + hidden * act
    # critic step: target actor + 2 target Q + 2 Q (forward + backward = 3x);
    # actor step (every 2nd): actor fwd + bwd (3x), Q1 forward + backward to its input (~2x).
    macs = actor + 2 * critic + 3 * 2 * critic + (3 * actor + 2 * critic) / 2
    return 2.0 * batch * macs


def iql_flops_per_step(obs: int = OBS, act: int = ACT, hidden: int = HIDDEN, batch: int = BATCH) -> float:
    critic = (obs + act) * hidden + hidden * hidden + hidden
    value = obs * hidden + hidden * hidden + hidden
    actor = obs * hidden + hidden * hidden + hidden * act
    # V(s) fwd + bwd (3x) and V(s') forward; 2 target Q forward (the expectile target and the
    # advantage); 2 Q fwd + bwd (3x); the actor's log-likelihood fwd + bwd (3x)
    macs = 3 * value + value + 2 * critic + 3 * 2 * critic + 3 * actor
    return 2.0 * batch * macs


def one_core_rates(core: int, steps: int) -> dict:
    """The ceiling and our learners on one core, measured in a child process pinned to `core`
    before it imports JAX. Pinning a process that has already run JAX leaves XLA's thread pools
    sized for every core, their threads then time-slicing one core (this benchmark's earlier
    one-core figures, measured that way, were a third below those of learner_speed_levers.py's
    children, which are pinned from the start)."""
    cmd = [sys.executable, __file__, "--one-core-child", "--core", str(core), "--steps", str(steps)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"the one-core child failed (exit {out.returncode}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def one_core_child(core: int, steps: int) -> dict:
    os.sched_setaffinity(0, {core})  # before JAX starts its threads: they inherit this mask
    data = synthetic()
    return {"dot": measured_matmul_rate(),
            "hidden x hidden": chained_matmul_rate(BATCH, HIDDEN, HIDDEN),
            "input x hidden": chained_matmul_rate(BATCH, OBS + ACT, HIDDEN),
            **{name: bench_ours(name, steps, data) for name in ("td3bc", "iql")}}


def flops_per_cycle() -> int:
    """FP32 FLOP per cycle of one core: 2 FMA units x (16 lanes with AVX-512, 8 with AVX2) x 2."""
    with open("/proc/cpuinfo") as f:
        flags = f.read()
    return 64 if "avx512f" in flags else 32 if "fma" in flags else 16


def measured_matmul_rate(n: int = 2048, reps: int = 10) -> float:
    """FP32 FLOP/s of an n x n by n x n `jnp.dot` under this process's XLA flags (best of reps)."""
    import jax
    import jax.numpy as jnp

    a = jax.random.normal(jax.random.PRNGKey(0), (n, n), jnp.float32)
    b = jax.random.normal(jax.random.PRNGKey(1), (n, n), jnp.float32)
    dot = jax.jit(jnp.dot)
    dot(a, b).block_until_ready()
    best = float("inf")
    for _ in range(reps):
        start = time.perf_counter()
        dot(a, b).block_until_ready()
        best = min(best, time.perf_counter() - start)
    return 2.0 * n**3 / best


def chained_matmul_rate(rows: int, inner: int, cols: int, length: int = 2000, reps: int = 5) -> float:
    """FP32 FLOP/s of `length` dependent [rows, inner] x [inner, cols] products in one `lax.scan`,
    a learner's own matmul shapes (batch x hidden); the product's result feeds the next through an
    orthonormal [cols, inner] map, so values stay bounded and nothing is cached or skipped. The
    map's own product is counted too: both are dots of the learner's sizes."""
    import jax
    import jax.numpy as jnp

    key_w, key_back, key_x = jax.random.split(jax.random.PRNGKey(0), 3)
    w = jnp.linalg.qr(jax.random.normal(key_w, (max(inner, cols), max(inner, cols))))[0][:inner, :cols]
    back = jnp.linalg.qr(jax.random.normal(key_back, (max(inner, cols), max(inner, cols))))[0][:cols, :inner]
    x = jax.random.normal(key_x, (rows, inner), jnp.float32)

    @jax.jit
    def chain(x):
        return jax.lax.scan(lambda x, _: (jnp.dot(jnp.dot(x, w), back), None), x, None, length=length)[0]

    chain(x).block_until_ready()
    best = float("inf")
    for _ in range(reps):
        start = time.perf_counter()
        chain(x).block_until_ready()
        best = min(best, time.perf_counter() - start)
    return 2.0 * 2 * rows * inner * cols * length / best


def fp32_peak(flops_per_cycle: int) -> tuple[float, str]:
    cores = os.cpu_count() or 1
    mhz = []
    with open("/proc/cpuinfo") as f:
        mhz = [float(line.split(":")[1]) for line in f if line.startswith("cpu MHz")]
    ghz = (max(mhz) if mhz else 2.0e3) / 1e3
    how = f"{cores} cores x {ghz:.2f} GHz x {flops_per_cycle} FLOP/cycle"
    return cores * ghz * 1e9 * flops_per_cycle, how


# --- Plain PyTorch TD3+BC, CORL style ---


def bench_torch_td3bc(steps: int, data: dict) -> float:
    import copy

    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    torch.set_num_threads(os.cpu_count() or 1)
    d = {k: torch.as_tensor(np.asarray(v, np.float32)) for k, v in data.items()}

    def mlp(i, o):
        return nn.Sequential(nn.Linear(i, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
                             nn.Linear(HIDDEN, o))

    actor = nn.Sequential(mlp(OBS, ACT), nn.Tanh())
    q1, q2 = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
    actor_t, q1_t, q2_t = copy.deepcopy(actor), copy.deepcopy(q1), copy.deepcopy(q2)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    critic_opt = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=3e-4)

    def step(it):
        idx = torch.randint(0, N_DATA, (BATCH,))
        s, a, r, s2, done = (d["observations"][idx], d["actions"][idx], d["rewards"][idx],
                             d["next_observations"][idx], d["terminals"][idx])
        with torch.no_grad():
            noise = (torch.randn_like(a) * 0.2).clamp(-0.5, 0.5)
            a2 = (actor_t(s2) + noise).clamp(-1.0, 1.0)
            sa2 = torch.cat([s2, a2], 1)
            target = r + 0.99 * (1 - done) * torch.min(q1_t(sa2), q2_t(sa2)).squeeze(1)
        sa = torch.cat([s, a], 1)
        critic_loss = F.mse_loss(q1(sa).squeeze(1), target) + F.mse_loss(q2(sa).squeeze(1), target)
        critic_opt.zero_grad()
        critic_loss.backward()
        critic_opt.step()
        if it % 2 == 0:
            pi = actor(s)
            q = q1(torch.cat([s, pi], 1))
            lmbda = 2.5 / q.abs().mean().detach()
            actor_loss = -lmbda * q.mean() + F.mse_loss(pi, a)
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((actor, actor_t), (q1, q1_t), (q2, q2_t)):
                    for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                        tp.mul_(0.995).add_(0.005 * p)

    for it in range(20):
        step(it)
    start = time.perf_counter()
    for it in range(steps):
        step(it)
    return steps / (time.perf_counter() - start)


# --- d3rlpy 2.8 ---


def bench_d3rlpy(algo: str, steps: int, data: dict) -> float:
    import d3rlpy

    dataset, buffer = d3rlpy_data(data)
    if algo == "td3bc":
        learner = d3rlpy.algos.TD3PlusBCConfig(batch_size=BATCH).create(device="cpu:0")
    else:
        learner = d3rlpy.algos.IQLConfig(batch_size=BATCH).create(device="cpu:0")
    learner.build_with_dataset(dataset)
    return d3rlpy_rate(learner, buffer, steps, warmup=20)


def d3rlpy_data(data: dict):
    """`data` as d3rlpy's MDPDataset and a replay buffer over it."""
    import d3rlpy
    from d3rlpy.dataset import MDPDataset

    terminals = data["terminals"].copy()
    timeouts = np.zeros(len(terminals), bool)
    timeouts[999::1000] = True  # d3rlpy needs episode boundaries, never on a terminal
    timeouts &= ~terminals
    timeouts[-1] = not terminals[-1]
    dataset = MDPDataset(data["observations"], data["actions"], data["rewards"],
                         terminals.astype(np.float32), timeouts=timeouts)
    return dataset, d3rlpy.dataset.ReplayBuffer(d3rlpy.dataset.InfiniteBuffer(), episodes=dataset.episodes)


def d3rlpy_rate(algo, buffer, steps: int, warmup: int) -> float:
    """Updates/s of a built d3rlpy algorithm on sampled batches, after `warmup` untimed updates."""
    for _ in range(warmup):
        algo.update(buffer.sample_transition_batch(BATCH))
    start = time.perf_counter()
    for _ in range(steps):
        algo.update(buffer.sample_transition_batch(BATCH))
    return steps / (time.perf_counter() - start)


# --- CQL settings (issue "roundabout": the roundabout's 42-dim observation, 2-dim action) ---

ROUNDABOUT_OBS, ROUNDABOUT_ACT = 42, 2


def parse_cql_setting(text: str) -> dict:
    """"N_ACTIONS:HIDDEN" (e.g. "10:256") -> CQLConfig overrides."""
    try:
        n, hidden = (int(x) for x in text.split(":"))
    except ValueError:
        raise SystemExit(f"--cql-settings {text!r}: expect N_ACTIONS:HIDDEN, e.g. 10:256") from None
    if n <= 0 or hidden <= 0:
        raise SystemExit(f"--cql-settings {text!r}: both numbers must be positive")
    return {"cql_n_actions": n, "hidden_dims": (hidden, hidden)}


def bench_d3rlpy_cql(steps: int, data: dict, **overrides) -> float:
    """d3rlpy's CQL built by `d3rlpy_peer.make_algo` from the same config as ours."""
    from activerl.datasets.transitions import DataSpec, Transitions
    from activerl.learners import d3rlpy_peer
    from activerl.learners.cql import CQLConfig

    n = len(data["rewards"])
    t = Transitions(**data, timeouts=np.zeros(n, bool), episode_ids=np.zeros(n, np.int64))
    algo = d3rlpy_peer.make_algo("cql", CQLConfig(**{"batch_size": BATCH, **overrides}),
                                 DataSpec.from_transitions(t))
    _, buffer = d3rlpy_data(data)
    return d3rlpy_rate(algo, buffer, steps, warmup=5)


def cql_settings_table(settings: list[str], steps: int, torch_steps: int, peers: bool) -> None:
    data = synthetic(obs_dim=ROUNDABOUT_OBS, act_dim=ROUNDABOUT_ACT)
    print(f"\nCQL settings at obs {ROUNDABOUT_OBS}, act {ROUNDABOUT_ACT}, batch {BATCH} "
          "(sampled actions per proposal : hidden width):")
    print("| setting | ours updates/s | d3rlpy updates/s | ours / d3rlpy |")
    print("|---|---|---|---|")
    for text in settings:
        overrides = parse_cql_setting(text)
        ours = bench_ours("cql", steps, data, **overrides)
        theirs = bench_d3rlpy_cql(torch_steps, data, **overrides) if peers else float("nan")
        ratio = f"{ours / theirs:.2f}x" if peers else "-"
        print(f"| {text} | {ours:.1f} | {theirs:.1f} | {ratio} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=2000, help="timed steps per JAX learner")
    p.add_argument("--torch-steps", type=int, default=500, help="timed steps per PyTorch learner")
    p.add_argument("--flops-per-cycle", type=int, default=None,
                   help="FP32 per core and cycle (default from /proc/cpuinfo: 64 AVX-512, 32 AVX2)")
    p.add_argument("--core", type=int, default=0, help="the core of the one-core measurements")
    p.add_argument("--skip-peers", action="store_true", help="only our JAX learners")
    p.add_argument("--cql-settings", nargs="*", default=[], metavar="N:H",
                   help="also time CQL with N sampled actions per proposal and HxH networks at the "
                        "roundabout's shapes, ours and d3rlpy's, e.g. 10:256 4:256 4:128")
    p.add_argument("--only-cql-settings", action="store_true", help="skip the main table")
    p.add_argument("--one-core-child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one_core_child:
        print(json.dumps(one_core_child(args.core, args.steps)))
        return
    peers_installed = True
    try:
        import d3rlpy  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        peers_installed = False
    if args.only_cql_settings:
        cql_settings_table(args.cql_settings, max(args.steps // 4, 1), max(args.torch_steps // 4, 1),
                           peers_installed and not args.skip_peers)
        return
    data = synthetic()
    rates: dict[str, float] = {}
    for name in ("td3bc", "iql", "cql"):
        steps = args.steps if name != "cql" else max(args.steps // 4, 1)  # CQL is ~4x slower
        rates[f"ours {name}"] = bench_ours(name, steps, data)
        print(f"ours {name}: {rates[f'ours {name}']:.1f} steps/s", flush=True)
    if not args.skip_peers:
        try:
            import d3rlpy  # noqa: F401
            import torch  # noqa: F401
        except ImportError:
            print("torch/d3rlpy not installed (the `bench` extra): peers skipped")
        else:
            rates["plain torch td3bc"] = bench_torch_td3bc(args.torch_steps, data)
            print(f"plain torch td3bc: {rates['plain torch td3bc']:.1f} steps/s", flush=True)
            for algo in ("td3bc", "iql"):
                rates[f"d3rlpy {algo}"] = bench_d3rlpy(algo, args.torch_steps, data)
                print(f"d3rlpy {algo}: {rates[f'd3rlpy {algo}']:.1f} steps/s", flush=True)
    print()
    for ours, peer in (("ours td3bc", "plain torch td3bc"), ("ours td3bc", "d3rlpy td3bc"),
                       ("ours iql", "d3rlpy iql")):
        if peer in rates:
            print(f"{ours} / {peer}: {rates[ours] / rates[peer]:.2f}x")
    one = one_core_rates(args.core, args.steps)  # the ceiling and our learners, on one core
    measured = one["dot"]
    at_shapes = {shape: one[shape] for shape in ("hidden x hidden", "input x hidden")}
    peak, how = fp32_peak(args.flops_per_cycle or flops_per_cycle())
    core_peak = peak / (os.cpu_count() or 1)
    print(f"one core: FP32 matmul (2048^3 jnp.dot) {measured / 1e9:.1f} GFLOP/s = "
          f"{100 * measured / core_peak:.0f}% of its nominal {core_peak / 1e9:.0f} ({how})")
    for shape, rate in at_shapes.items():
        print(f"one core: chained [{BATCH}, {shape}] products (a learner's shapes) {rate / 1e9:.1f} GFLOP/s "
              f"= {100 * rate / measured:.0f}% of the large dot's")
    square = at_shapes["hidden x hidden"]
    for name, flops in (("td3bc", td3bc_flops_per_step()), ("iql", iql_flops_per_step())):
        achieved = flops * one[name]
        print(f"ours {name} on one core: {one[name]:.1f} steps/s x {flops / 1e9:.3f} GFLOP/step = "
              f"{achieved / 1e9:.1f} GFLOP/s = {100 * achieved / measured:.0f}% of the large dot's rate, "
              f"{100 * achieved / square:.0f}% of the chained hidden x hidden products' "
              f"(unpinned: {rates[f'ours {name}']:.1f} steps/s)")
    if args.cql_settings:
        cql_settings_table(args.cql_settings, max(args.steps // 4, 1), max(args.torch_steps // 4, 1),
                           peers_installed and not args.skip_peers)


if __name__ == "__main__":
    main()
