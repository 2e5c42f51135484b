"""Our learners against d3rlpy 2.8's on exactly the same transitions and hyper-parameters (issue 45).

    PYTHONPATH=. python benchmarks/learner_parity.py --tasks maze2d-medium --learners td3bc \
        --seeds 0 1 2 --steps 50000 --chunk 10000 --episodes 50

For each (task, learner, seed) both sides train on the task's offline dataset: ours from our
ReplayBuffer, d3rlpy's from a d3rlpy ReplayBuffer holding the same rows
(`activerl.learners.d3rlpy_peer.replay_buffer`), each sampling its own uniform batches. d3rlpy's
algorithm is built from our learner config (`d3rlpy_peer.make_algo`: networks, learning rates,
batch size, discount, tau and each algorithm's own constants). Both policies are then scored
by the project's evaluation (`experiment.evaluation.evaluate`, D4RL's protocol: `--episodes`
episodes from rho, the same reset seeds for both), the d3rlpy policy wrapped as an actor
(`d3rlpy_peer.peer_actor`).

Options that change one side or the other:
- `--set FIELD=VALUE` (repeatable) overrides our learner config, and so d3rlpy's where it has
  the field: `--set network_init=pytorch` (PyTorch's initial weights), for IQL
  `--set log_std_sigmoid=true --set q_target_after_value_step=false` (d3rlpy's log-std
  parametrisation and update order). The run directory is named after them.
- `--same-init`: d3rlpy starts from our initial weights (so only the training differs).
- `--ours-scaler`: d3rlpy standardises with our statistics instead of fitting its own.

Each side of each seed is its own resumable run under `--out` (default
benchmarks/runs/learner_parity/<task>/<learner>[+variant]/seed<k>/{ours,d3rlpy}/; a d3rlpy side
is named without the `--set` fields d3rlpy does not read, OURS_ONLY_FIELDS, so e.g. the default
and the `network_init=pytorch` runs share theirs, and an ours side without `--same-init` /
`--ours-scaler`, which only change d3rlpy's): a checkpoint
after every `--chunk` updates (under `checkpoint/`, not committed: ours resumes exactly; d3rlpy
restores its modules, optimisers and the NumPy / torch RNG states), `chunks.json` (per chunk:
the side's mean training losses, plus mean Q(s, a) over both critics and the BC error
mean |pi(s) - a|^2 in unit actions on one fixed probe set of 4,096 dataset transitions, the same
for both sides) and `result-<steps>.json` once done. Finished runs are skipped; a killed run
continues from its last chunk. It prints one line per pair,

    PARITY <task> <learner> ours <mean> +- <std> d3rlpy <mean> +- <std> seeds <n>

(D4RL-scale scores where the task has D4RL's references, else ours; std over seeds), then the
training metrics side by side at each chunk; for a task whose returns name outcomes (the
roundabout's exits) each side's share of episodes per outcome.
Needs the `bench` extra (torch 2.13 CPU, d3rlpy 2.8.0). Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import random
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from activerl.datasets.replay_buffer import ReplayBuffer
from activerl.datasets.transitions import DataSpec, Transitions
from activerl.experiment.evaluation import evaluate
from activerl.files import atomic_write_bytes, atomic_write_json, read_json
from activerl.learners import get_learner, iql, td3bc
from activerl.learners.networks import standardise, unit_actions
from activerl.learners.sac import critic_network
from activerl.learners.training import mean_metrics
from activerl.tasks import get_task

PROBE_SIZE = 4096
# d3rlpy's training-loss names -> ours (the same quantities: IQL's q_loss is our critic/loss,
# d3rlpy's critic_loss there adds the value loss)
D3RLPY_LOSSES = {
    "td3bc": {"critic_loss": "critic/loss", "bc_loss": "actor/bc_mse", "actor_loss": "actor/loss"},
    "iql": {"q_loss": "critic/loss", "v_loss": "value/loss", "actor_loss": "actor/loss"},
    "bc": {"loss": "actor/loss"},
    "cql": {"critic_loss": "critic/loss", "actor_loss": "actor/loss"},
}


def parse_value(text: str, default):
    """`text` as the type of the field's `default` (bool, int, float, str, tuple of ints, None)."""
    if isinstance(default, bool):
        if text.lower() not in ("true", "false"):
            raise SystemExit(f"Expect true or false, actually: {text!r}")
        return text.lower() == "true"
    if isinstance(default, tuple):
        return tuple(int(x) for x in text.split(","))
    if isinstance(default, (int, float)) or default is None:
        return json.loads(text) if text.lower() != "none" else None
    return text


def learner_config(name: str, overrides: list[str]):
    cls = get_learner(name).config_cls
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or key not in fields:
            raise SystemExit(f"--set {item!r}: expect FIELD=VALUE with FIELD one of {sorted(fields)}")
        values[key] = parse_value(text, getattr(cls(), key))
    return cls(**values)


# Fields of our configs that d3rlpy's counterpart does not read: runs differing only in them share
# their d3rlpy side (unless d3rlpy starts from our initial weights, `--same-init`).
OURS_ONLY_FIELDS = frozenset({"network_init", "log_std_sigmoid", "q_target_after_value_step"})


def d3rlpy_variant_name(name: str, overrides: list[str], same_init: bool, ours_scaler: bool,
                        get_minari: bool = False) -> str:
    kept = overrides if same_init else [o for o in overrides if o.partition("=")[0] not in OURS_ONLY_FIELDS]
    return variant_name(name, kept, same_init, ours_scaler) + ("+get_minari" if get_minari else "")


def variant_name(name: str, overrides: list[str], same_init: bool, ours_scaler: bool) -> str:
    flags = (["same-init"] if same_init else []) + (["ours-scaler"] if ours_scaler else [])
    parts = sorted(overrides) + flags
    return "+".join([name, *parts])


def probe_rows(data: Transitions, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).choice(len(data), min(PROBE_SIZE, len(data)), replace=False)


def critic_module(name: str, config):
    """Our learner's twin-critic module (None for BC)."""
    if name == "td3bc":
        return td3bc._critic(config)
    if name == "iql":
        return iql._critic(config)
    if name == "cql":
        return critic_network(config)
    return None


def probe_ours(name, defn, state, spec: DataSpec, obs, actions) -> dict:
    """Mean Q(s, a) over both critics (if any) and the BC error in unit actions, on raw rows."""
    pi = np.asarray(defn.act(state, jnp.asarray(obs)))
    out = {"probe/bc_error": float(np.mean((np.asarray(unit_actions(spec, pi)) -
                                           np.asarray(unit_actions(spec, actions))) ** 2))}
    critic = critic_module(name, state.config)
    if critic is not None:
        q = critic.apply(state.critic, standardise(spec, jnp.asarray(obs), state.config.normalize_obs),
                         unit_actions(spec, jnp.asarray(actions)))
        out["probe/q"] = float(jnp.mean(q))
    return out


def probe_d3rlpy(algo, spec: DataSpec, obs, actions, has_critic: bool) -> dict:
    pi = algo.predict(obs)
    out = {"probe/bc_error": float(np.mean((np.asarray(unit_actions(spec, pi)) -
                                           np.asarray(unit_actions(spec, actions))) ** 2))}
    if has_critic:
        out["probe/q"] = float(np.mean(algo.predict_value(obs, actions)))
    return out


def train_ours(name, config, data, spec, seed, args, side_dir: Path, probe) -> object:
    defn = get_learner(name)
    buffer = ReplayBuffer.from_transitions(data).arrays()
    keys = jax.random.split(jax.random.PRNGKey(seed), 2)
    ckpt, progress_path, chunks_path = side_dir / "checkpoint" / "learner.ckpt", side_dir / "progress.json", \
        side_dir / "chunks.json"
    if progress_path.is_file():
        done, seconds = read_json(progress_path)["steps"], read_json(progress_path)["train_seconds"]
        state = defn.load(ckpt)
        chunks = [c for c in read_json(chunks_path) if c["steps"] <= done]
    else:
        done, seconds, chunks = 0, 0.0, []
        state = defn.init(keys[0], spec, config)
    while done < args.steps:
        n = min(args.chunk, args.steps - done)
        start = time.perf_counter()
        state, metrics = defn.train(state, buffer, n, jax.random.fold_in(keys[1], done // args.chunk))
        jax.block_until_ready(state)
        seconds += time.perf_counter() - start
        done += n
        chunks.append({"steps": done, "train_seconds": seconds, **mean_metrics(metrics),
                       **probe_ours(name, defn, state, spec, *probe)})
        defn.save(state, ckpt)
        atomic_write_json(chunks_path, chunks)
        atomic_write_json(progress_path, {"steps": done, "train_seconds": seconds})
        print(f"  ours   {name} seed{seed}: {done}/{args.steps} updates, {seconds:.0f}s "
              f"({n / max(time.perf_counter() - start, 1e-9):.0f}/s)", flush=True)
    return defn, state


def peer_buffer(data: Transitions, cache: dict, minari_id: str | None = None):
    """The task's d3rlpy ReplayBuffer, built once (2M rows take about a minute in Python): from our
    rows, or with `minari_id` by d3rlpy's own `get_minari` on the task's Minari file (whose
    observations run behind their actions, activerl/learners/d3rlpy_peer.py: to measure what that
    reading does to d3rlpy's scores)."""
    from activerl.learners import d3rlpy_peer as peer

    if "buffer" not in cache:
        start = time.perf_counter()
        if minari_id is None:
            cache["buffer"] = peer.replay_buffer(data)
        else:
            import d3rlpy

            from activerl.datasets.cache import minari_root

            os.environ["MINARI_DATASETS_PATH"] = str(minari_root())
            # get_minari ends by wrapping the recovered env in a TimeLimit, which fails on our envs'
            # specs (no max_episode_steps; the tasks end episodes themselves): skip that wrapper only
            d3rlpy.datasets.GymnasiumTimeLimit = lambda env, max_episode_steps: env
            cache["buffer"], _ = d3rlpy.datasets.get_minari(minari_id)
        print(f"  d3rlpy ReplayBuffer of {cache['buffer'].transition_count:,} transitions: "
              f"{time.perf_counter() - start:.0f}s",
              flush=True)
    return cache["buffer"]


def train_d3rlpy(name, config, data, spec, seed, args, side_dir: Path, probe, init_state, cache) -> object:
    import d3rlpy
    import torch

    from activerl.learners import d3rlpy_peer as peer

    torch.set_num_threads(args.torch_threads)
    buffer = peer_buffer(data, cache, args.minari_id if args.d3rlpy_get_minari else None)
    d3rlpy.seed(seed)  # before the networks are built: their initial weights come from torch's RNG
    algo = peer.make_algo(name, config, spec, fit_scaler=not args.ours_scaler)
    if not args.ours_scaler and config.normalize_obs:
        if "scaler" not in cache:  # d3rlpy's fit loops over every transition in Python: once
            peer.fit_scalers(algo, buffer)
            cache["scaler"] = algo.config.observation_scaler
        algo.config.observation_scaler = cache["scaler"]
    if args.same_init:
        peer.copy_to_d3rlpy(init_state, algo)
    scaler = algo.config.observation_scaler
    if scaler is not None:  # d3rlpy's statistics against ours (ours hold std + 1e-3)
        mean, std = np.asarray(scaler.mean), np.asarray(scaler.std) + scaler.eps
        atomic_write_json(side_dir / "scaler.json", {
            "mean_max_abs_diff": float(np.max(np.abs(mean - np.asarray(spec.obs_mean)))),
            "std_max_abs_diff": float(np.max(np.abs(std - np.asarray(spec.obs_std))))})
    ckpt_dir = side_dir / "checkpoint"
    progress_path, chunks_path = side_dir / "progress.json", side_dir / "chunks.json"
    if progress_path.is_file():
        progress = read_json(progress_path)
        done, seconds = progress["steps"], progress["train_seconds"]
        algo.load_model(str(ckpt_dir / "d3rlpy.pt"))
        rng = pickle.loads((ckpt_dir / "rng.pkl").read_bytes())
        random.setstate(rng["python"])
        np.random.set_state(rng["numpy"])
        torch.set_rng_state(rng["torch"])
        algo._grad_step = done
        chunks = [c for c in read_json(chunks_path) if c["steps"] <= done]
    else:
        done, seconds, chunks = 0, 0.0, []
    keys = D3RLPY_LOSSES[name]
    while done < args.steps:
        n = min(args.chunk, args.steps - done)
        start = time.perf_counter()
        sums: dict[str, list[float]] = {}
        for _ in range(n):
            for k, v in algo.update(buffer.sample_transition_batch(config.batch_size)).items():
                sums.setdefault(k, []).append(v)
        seconds += time.perf_counter() - start
        done += n
        losses = {keys.get(k, f"d3rlpy/{k}"): float(np.mean(v)) for k, v in sums.items()}
        chunks.append({"steps": done, "train_seconds": seconds, **losses,
                       **probe_d3rlpy(algo, spec, *probe, has_critic=name != "bc")})
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        algo.save_model(str(ckpt_dir / "d3rlpy.pt"))
        atomic_write_bytes(ckpt_dir / "rng.pkl", pickle.dumps(
            {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}))
        atomic_write_json(chunks_path, chunks)
        atomic_write_json(progress_path, {"steps": done, "train_seconds": seconds})
        print(f"  d3rlpy {name} seed{seed}: {done}/{args.steps} updates, {seconds:.0f}s "
              f"({n / max(time.perf_counter() - start, 1e-9):.0f}/s)", flush=True)
    return algo


def score_reference(task) -> str:
    """D4RL's scale where the task has D4RL's references (the peers' tables use it), else ours."""
    return "d4rl" if task.d4rl_reference_returns is not None else "ours"


def outcome_line(task, results: list[dict]) -> str:
    """Each side's share of episodes per outcome, for a task whose returns name outcomes
    (`Task.outcomes`, e.g. the roundabout's exits); '' otherwise."""
    names = getattr(task, "outcomes", None)
    if names is None:
        return ""
    parts = []
    for side in ("ours", "d3rlpy"):
        returns = [r for res in results if side in res for r in res[side].get("returns", [])]
        if returns:
            shares = names(np.asarray(returns))
            parts.append(f"{side} " + " ".join(f"{k} {v:.0%}" for k, v in shares.items()))
    return "; ".join(parts)


def run_seed(task, task_name, name, config, seed, args, data, spec, probe, run_dirs: dict, cache) -> dict:
    results = {}
    init_state = get_learner(name).init(jax.random.split(jax.random.PRNGKey(seed), 2)[0], spec, config)
    for side in args.sides:
        side_dir = run_dirs[side] / f"seed{seed}" / side
        result_path = side_dir / f"result-{args.steps}.json"
        if result_path.is_file():
            results[side] = read_json(result_path)
            continue
        if side == "ours":
            defn, state = train_ours(name, config, data, spec, seed, args, side_dir, probe)
        else:
            from activerl.learners import d3rlpy_peer as peer

            algo = train_d3rlpy(name, config, data, spec, seed, args, side_dir, probe, init_state, cache)
            defn, state = peer.peer_actor(algo, spec, f"d3rlpy-{name}")
        start = time.perf_counter()
        returns = evaluate(task, defn, state, args.episodes, seed=1000 + seed)
        eval_seconds = time.perf_counter() - start
        result = {"task": task_name, "learner": name, "side": side, "seed": seed, "steps": args.steps,
                  "episodes": args.episodes, "config": dataclasses.asdict(config),
                  "same_init": args.same_init, "ours_scaler": args.ours_scaler,
                  "transitions": len(data), "return_mean": float(returns.mean()),
                  "returns": returns.tolist(),
                  "score": float(task.normalized_score(returns, reference=score_reference(task)).mean()),
                  "score_ours_ref": float(task.normalized_score(returns).mean()),
                  "train_seconds": read_json(side_dir / "progress.json")["train_seconds"],
                  "eval_seconds": eval_seconds}
        atomic_write_json(result_path, result)
        print(f"  {side} {name} seed{seed}: score {result['score']:.1f} "
              f"({'D4RL' if score_reference(task) == 'd4rl' else 'our'} scale), "
              f"evaluation {eval_seconds:.0f}s", flush=True)
        results[side] = result
    return results


def metrics_table(run_dirs: dict, seeds: list[int]) -> list[str]:
    """Per chunk, the seed mean of each metric, ours / d3rlpy ("-" for a side without that chunk)."""
    names = ("critic/loss", "probe/q", "probe/bc_error")
    per_side = {}
    for side in ("ours", "d3rlpy"):
        rows: dict[int, list[dict]] = {}
        for s in seeds:
            path = run_dirs[side] / f"seed{s}" / side / "chunks.json"
            for c in read_json(path) if path.is_file() else []:
                rows.setdefault(c["steps"], []).append(c)
        per_side[side] = rows
    lines = ["| updates | " + " | ".join(f"{n} ours / d3rlpy" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for steps in sorted(set(per_side["ours"]) | set(per_side["d3rlpy"])):
        cells = []
        for n in names:
            vals = [f"{np.mean([c.get(n, np.nan) for c in per_side[side][steps]]):.4g}"
                    if steps in per_side[side] else "-" for side in ("ours", "d3rlpy")]
            cells.append(f"{vals[0]} / {vals[1]}")
        lines.append(f"| {steps} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["maze2d-medium"])
    p.add_argument("--learners", nargs="+", default=["td3bc"], choices=["td3bc", "iql", "bc", "cql"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=50_000, help="gradient updates per run (both sides)")
    p.add_argument("--chunk", type=int, default=10_000, help="updates between checkpoints and metric rows")
    p.add_argument("--episodes", type=int, default=50, help="evaluation episodes per policy")
    p.add_argument("--num-samples", type=int, default=None, help="size of the generated dataset")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a field of our learner config (and d3rlpy's counterpart)")
    p.add_argument("--same-init", action="store_true", help="d3rlpy starts from our initial weights")
    p.add_argument("--ours-scaler", action="store_true", help="d3rlpy uses our observation statistics")
    p.add_argument("--d3rlpy-get-minari", action="store_true",
                   help="d3rlpy reads the task's Minari file with its own get_minari instead of our rows")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch's intra-op threads for d3rlpy (1: on a shared 2-core machine 2 threads "
                        "ran 40x slower than 1)")
    p.add_argument("--sides", nargs="+", default=["ours", "d3rlpy"], choices=["ours", "d3rlpy"],
                   help="which implementations to train (say, ours alone for a setting d3rlpy is slow at)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/runs/learner_parity"))
    args = p.parse_args()
    for name, value in (("steps", args.steps), ("chunk", args.chunk), ("episodes", args.episodes)):
        if value <= 0:
            raise SystemExit(f"Expect `--{name}` to be positive, actually: {value}")
    try:
        import activerl.learners.d3rlpy_peer  # noqa: F401
    except ImportError as e:
        raise SystemExit(str(e)) from e
    summary = []
    for task_name in args.tasks:
        task = get_task(task_name, num_samples=args.num_samples)
        data = task.offline_dataset()
        spec = DataSpec.from_transitions(data)
        rows = probe_rows(data)
        probe = (data.observations[rows], data.actions[rows])
        cache: dict = {}  # the task's d3rlpy buffer and fitted scaler, shared by its runs
        args.minari_id = task.dataset_id
        for name in args.learners:
            config = learner_config(name, args.overrides)
            label = variant_name(name, args.overrides, args.same_init, args.ours_scaler)
            # ours does not depend on --same-init / --ours-scaler, d3rlpy not on OURS_ONLY_FIELDS
            run_dirs = {"ours": args.out / task_name / variant_name(name, args.overrides, False, False),
                        "d3rlpy": args.out / task_name / d3rlpy_variant_name(
                            name, args.overrides, args.same_init, args.ours_scaler, args.d3rlpy_get_minari)}
            scores = {side: [] for side in args.sides}
            results = []
            for seed in args.seeds:
                print(f"{task_name} {name} seed{seed} (ours: {run_dirs['ours']}, "
                      f"d3rlpy: {run_dirs['d3rlpy']})", flush=True)
                res = run_seed(task, task_name, name, config, seed, args, data, spec, probe, run_dirs, cache)
                results.append(res)
                for side in scores:
                    scores[side].append(res[side]["score"])
            sides = " ".join(f"{side} {np.mean(v):.1f} +- {np.std(v):.1f}" for side, v in scores.items())
            if "d3rlpy" not in scores:
                sides += " d3rlpy - +- -"
            line = f"PARITY {task_name} {label} {sides} seeds {len(args.seeds)}"
            outcomes = outcome_line(task, results)
            if outcomes:
                line += f"\n  outcomes: {outcomes}"
            summary.append((line, metrics_table(run_dirs, args.seeds)))
    print()
    for line, _ in summary:
        print(line)
    for line, table in summary:
        print(f"\n{line.split(' ours ')[0]}: seed-mean training metrics (critic/loss: each side's mean "
              f"over the chunk; probe: after it)")
        print("\n".join(table))


if __name__ == "__main__":
    main()
