"""What a TD3+BC critic believes the offline maze2d data is worth, against the data's own rewards.

    python benchmarks/maze2d_critic_values.py maze2d-large-hard \\
        benchmarks/runs/maze2d/maze2d-large-hard/_offline/learner-td3bc-06cb1dc110/learner.msgpack

Prints the offline dataset's reward sum, then min-over-critics Q(s, a) at the data's actions and
Q(s, pi(s)) at the policy's, on a seeded sample of the offline transitions, overall and by bands
of the world x coordinate. On a pruned maze whose data holds no reward the true value of every
transition is 0, so any level the critic holds there is the critic's own error, and fine-tuning
must overcome it with the rewards it collects (docs/findings.md, "The offline critic").
`--buffer` evaluates on a run checkpoint's replay buffer instead (the offline data plus what the run
collected):

    python benchmarks/maze2d_critic_values.py maze2d-large-hard RUN/checkpoint/epoch_016/learner.msgpack \\
        --buffer RUN/checkpoint/epoch_016/buffer.npz --figure docs/figures/critic-values.png

`--figure` also draws the evaluated positions on the maze, coloured by Q(s, pi(s)).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from activerl.datasets.replay_buffer import ReplayBuffer  # noqa: E402
from activerl.learners import td3bc  # noqa: E402
from activerl.learners.networks import standardise  # noqa: E402
from activerl.learners.protocol import get_learner  # noqa: E402
from activerl.report.maze_plot import draw_goal, draw_maze, draw_positions, draw_region, save_figure  # noqa: E402
from activerl.tasks.registry import get_task  # noqa: E402


def critic_values(state: td3bc.TD3BCState, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """min over the two critics of Q(s, a), for raw observations."""
    cfg = state.config
    obs = standardise(state.spec, jnp.asarray(observations), cfg.normalize_obs)
    return np.asarray(td3bc._critic(cfg).apply(state.critic, obs, jnp.asarray(actions)).min(0))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("task", help="a maze2d task, e.g. maze2d-large-hard")
    p.add_argument("learner", type=Path, help="a TD3+BC learner.msgpack (offline cache or run checkpoint)")
    p.add_argument("--sample", type=int, default=20_000, help="offline transitions to evaluate")
    p.add_argument("--band", type=float, default=0.5, help="width of the x bands")
    p.add_argument("--buffer", type=Path, default=None, help="a run's buffer.npz to evaluate on instead")
    p.add_argument("--figure", type=Path, default=None, help="also write a map of Q(s, pi(s)) here (PNG)")
    p.add_argument("--title", default=None, help="the figure's title (default: task and source)")
    args = p.parse_args()
    if args.sample <= 0 or args.band <= 0:
        raise SystemExit(f"Expect `--sample` and `--band` to be positive, actually: "
                         f"{args.sample}, {args.band}")
    if not args.task.startswith("maze2d"):
        raise SystemExit(f"task {args.task!r} is not a maze2d task")
    task = get_task(args.task)
    state = get_learner("td3bc").load(args.learner)
    if not isinstance(state, td3bc.TD3BCState):
        raise SystemExit(f"{args.learner}: holds a {type(state).__name__}, not a TD3+BC state")
    if args.buffer is None:
        data, source = task.offline_dataset(), f"{args.task} offline data"
    else:
        data, source = ReplayBuffer.load(args.buffer).transitions(), str(args.buffer)
    print(f"{source}: {len(data)} transitions, reward sum {data.rewards.sum():.0f}, "
          f"{int(data.timeouts.sum())} timeouts, {int(data.terminals.sum())} terminals")
    rows = np.random.default_rng(0).choice(len(data), min(args.sample, len(data)), replace=False)
    obs, act = data.observations[rows], data.actions[rows]
    pi = np.asarray(td3bc.policy(state, jnp.asarray(obs)).mean)
    q_data, q_pi = critic_values(state, obs, act), critic_values(state, obs, pi)
    for name, q in (("Q(s, a_data)", q_data), ("Q(s, pi(s))", q_pi)):
        p5, p95 = np.percentile(q, [5, 95])
        print(f"{name}: mean {q.mean():.3f}, 5th-95th percentile {p5:.3f} .. {p95:.3f}, max {q.max():.3f}")
    print(f"mean |pi(s) - a_data| {np.abs(pi - act).mean():.3f}")
    print("| world x band | transitions | rewarding | mean Q(s, a_data) | mean Q(s, pi(s)) |")
    print("|---|---|---|---|---|")
    x, rewarding = obs[:, 0], data.rewards[rows] > 0
    for lo in np.arange(np.floor(x.min() / args.band) * args.band, x.max(), args.band):
        m = (x >= lo) & (x < lo + args.band)
        if m.any():
            print(f"| {lo:.1f} .. {lo + args.band:.1f} | {m.sum()} | {int(rewarding[m].sum())} "
                  f"| {q_data[m].mean():.2f} | {q_pi[m].mean():.2f} |")
    if args.figure is not None:
        draw_value_map(task, obs, q_pi, args.figure, args.title or f"{args.task}: {source}")
        print(f"wrote {args.figure}")
    return 0


def draw_value_map(task, observations: np.ndarray, q: np.ndarray, path: Path, title: str) -> None:
    import matplotlib.pyplot as plt  # here, after maze_plot has selected the Agg backend

    fig, ax = plt.subplots(figsize=(7, 5.6))
    draw_maze(ax, task.layout)
    draw_region(ax, task.layout, task.region)
    order = np.argsort(q)  # the highest values drawn last, on top
    # The scale stops at the 98th percentile: the few states at the goal would flatten the rest.
    norm = plt.Normalize(float(q.min()), float(np.percentile(q, 98)))
    draw_positions(ax, observations[order], c=q[order], cmap="viridis", norm=norm, s=2.0, alpha=0.8)
    draw_goal(ax, task.goal_xy)
    fig.colorbar(plt.cm.ScalarMappable(cmap="viridis", norm=norm), ax=ax, shrink=0.8, extend="max",
                 label="critic Q(s, pi(s)), min of the two critics")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
