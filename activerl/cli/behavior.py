"""`activerl behavior train ENV | export ENV`: the behaviour policies (SAC).

    activerl behavior train hopper --resume          # SAC until D4RL's medium level (resumable)
    activerl behavior export hopper                  # evaluate it, ship it in the package
    activerl behavior train ant-walker --resume      # the walking ant, for its step budget
    activerl behavior export ant-walker              # its best evaluation, as `ant-walker`

`train` writes `<out>/config.json`, `<out>/log.jsonl` and checkpoints (see
`activerl.behavior.training`); run it again with `--resume` after a kill. `export`
writes `activerl/tasks/behavior_policies/<env>-medium.{json,msgpack}` (or `ant-walker.*`), the
small files the `*-medium` (and antmaze) datasets are generated from, with the command, seed and
evaluation that made them.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated, Literal

import tyro

DEFAULT_ROOT = Path("runs/behavior")


@dataclasses.dataclass(frozen=True)
class Train:
    """Train a SAC behaviour policy online until it reaches the target return (or for max_steps)."""

    env: tyro.conf.Positional[str]  # halfcheetah, hopper, walker2d or ant-walker
    target_return: float | None = None  # default: D4RL's medium level for the env (ant-walker: none)
    max_steps: int | None = None  # env steps at most (default 1,000,000; ant-walker: ANT_WALKER_STEPS)
    horizon: int = 1000  # episode length (the truncation) in training and evaluation
    seed: int = 0
    out: Path | None = None  # run directory (default: runs/behavior/<env>-s<seed>)
    resume: bool = False  # continue the run in `out` from its latest checkpoint
    max_minutes: float | None = None  # stop (resumably) at the first episode end after this long
    eval_every: int = 10_000  # env steps between evaluations
    warmup_steps: int = 5000  # uniform random steps before the first update


@dataclasses.dataclass(frozen=True)
class Export:
    """Evaluate a trained policy and write it into the package as `<env>-medium` (or `ant-walker`)."""

    env: tyro.conf.Positional[str]
    seed: int = 0
    out: Path | None = None  # the training run directory (default: runs/behavior/<env>-s<seed>)
    # which saved SAC state to export (default: at_target, or best for a run without a target)
    which: Literal["at_target", "best"] | None = None
    # or any SAC state of the run, relative to it (e.g. checkpoint/step_000275910/sac.msgpack)
    state: str | None = None
    eval_episodes: int = 50  # episodes for the stated level (deterministic and sampled actions)
    dest: Path | None = None  # directory to write to (default: the package's behavior_policies/)


Command = Annotated[Train, tyro.conf.subcommand("train")] | Annotated[Export, tyro.conf.subcommand("export")]


def _run_dir(env: str, seed: int, out: Path | None) -> Path:
    return out if out is not None else DEFAULT_ROOT / f"{env}-s{seed}"


def _train(cmd: Train) -> int:
    from activerl.behavior.training import BehaviorTrainer, BehaviorTrainingConfig

    overrides = {"seed": cmd.seed, "eval_every": cmd.eval_every, "warmup_steps": cmd.warmup_steps,
                 "horizon": cmd.horizon}
    for name in ("target_return", "max_steps"):
        if getattr(cmd, name) is not None:
            overrides[name] = getattr(cmd, name)
    cfg = BehaviorTrainingConfig.for_env(cmd.env, **overrides)
    out = _run_dir(cmd.env, cmd.seed, cmd.out)
    trainer = BehaviorTrainer(cfg, out, resume=cmd.resume, print_fn=lambda s: print(s, flush=True))
    goal = f"{cfg.max_steps:,} steps" if cfg.target_return is None else f"{cfg.target_return:.0f}"
    print(f"training SAC on {cfg.env} to {goal} (seed {cfg.seed}) in {out}", flush=True)
    d = trainer.run(max_wall_s=None if cmd.max_minutes is None else 60.0 * cmd.max_minutes)
    print(f"{cfg.env}: step {d['step']:,}, status {d['done'] or 'paused (resume with --resume)'}, "
          f"best evaluation {d['best_eval']}", flush=True)
    return 0


def _export(cmd: Export) -> int:
    import numpy as np

    from activerl.behavior.ant_walker import evaluate_walker
    from activerl.behavior.training import ANT_WALKER, BehaviorTrainingConfig, evaluate_policy, policy_name
    from activerl.files import read_json, read_jsonl
    from activerl.learners import checkpoint
    from activerl.tasks.behavior_policy import BehaviorPolicy, shipped_policy_path

    out = _run_dir(cmd.env, cmd.seed, cmd.out)
    cfg = BehaviorTrainingConfig.from_dict(read_json(out / "config.json"))
    which = cmd.which or ("best" if cfg.target_return is None else "at_target")
    state_path = out / (cmd.state if cmd.state is not None else f"{which}.msgpack")
    if not state_path.is_file():
        raise FileNotFoundError(f"{state_path} is missing: the run in {out} has not "
                                f"{'reached its target' if which == 'at_target' else 'evaluated yet'}")
    state = checkpoint.load(state_path)
    log = read_jsonl(out / "log.jsonl")
    step_line = next((ln for ln in log if ln["updates"] == int(state.step)), None)
    driver = state_path.parent / "driver.json"
    if step_line is None and driver.is_file():  # a checkpoint between evaluations
        d = read_json(driver)
        step_line = {"step": d["step"], "wall_s": d["wall_s"], "eval_return_mean": None}
    seeds = [int(s) for s in np.random.SeedSequence([cfg.seed, 3]).generate_state(cmd.eval_episodes)]
    probe = BehaviorPolicy.from_sac(state, cfg.env, info={})
    walking = {}
    if cfg.env == ANT_WALKER:  # the walking ant's measures, with and without sampled actions
        walking = {"deterministic": evaluate_walker(probe, seeds, horizon=cfg.horizon),
                   "sampled": evaluate_walker(probe, seeds, rng=np.random.default_rng(cfg.seed),
                                              horizon=cfg.horizon)}
        det, sampled = (np.array(walking[k].pop("returns")) for k in ("deterministic", "sampled"))
    else:
        det = evaluate_policy(probe, cfg.env, cmd.eval_episodes, seeds, horizon=cfg.horizon)
        sampled = evaluate_policy(probe, cfg.env, cmd.eval_episodes, seeds, horizon=cfg.horizon,
                                  rng=np.random.default_rng(cfg.seed))
    flags = "" if cfg.target_return is None else f" --target-return {cfg.target_return:g}"
    # A run stopped before its budget exports the best of the steps it took: the command says so.
    max_steps = cfg.max_steps
    latest = out / "checkpoint" / "latest.json"
    if latest.is_file():
        trained = int(read_json(out / "checkpoint" / read_json(latest)["dir"] / "driver.json")["step"])
        max_steps = min(max_steps, trained)
    flags += "" if cfg.horizon == 1000 else f" --horizon {cfg.horizon}"
    command = (f"activerl behavior train {cfg.env} --seed {cfg.seed}{flags} "
               f"--max-steps {max_steps} --eval-every {cfg.eval_every} --warmup-steps {cfg.warmup_steps}"
               f" && activerl behavior export {cfg.env} --seed {cfg.seed} "
               + (f"--state {cmd.state}" if cmd.state is not None else f"--which {which}"))
    info = {"command": command, "training_config": cfg.to_dict(),
            "state_file": str(state_path.relative_to(out)),
            "sac_updates": int(state.step), "env_steps": None if step_line is None else step_line["step"],
            "training_wall_s": None if step_line is None else step_line["wall_s"],
            "training_eval_return": None if step_line is None else step_line["eval_return_mean"],
            "training_segments": _segments(out, None if step_line is None else step_line["step"]),
            "evaluation": {"episodes": cmd.eval_episodes, "seeds": "SeedSequence([seed, 3])",
                           "deterministic_mean": float(det.mean()), "deterministic_std": float(det.std()),
                           "sampled_mean": float(sampled.mean()), "sampled_std": float(sampled.std()),
                           **walking}}
    policy = BehaviorPolicy.from_sac(state, cfg.env, info=info)
    dest = cmd.dest if cmd.dest is not None else shipped_policy_path("x").parent
    wpath, jpath = policy.save(dest, policy_name(cfg.env))
    print(f"{policy_name(cfg.env)}: deterministic {det.mean():.1f} +- {det.std():.1f}, sampled "
          f"{sampled.mean():.1f} +- {sampled.std():.1f} over {cmd.eval_episodes} episodes; "
          f"wrote {jpath}, {wpath}")
    for kind, m in walking.items():
        print(f"  {kind}: {m['speed_mean']:.2f} m/s along the command, healthy {m['healthy_share']:.0%}, "
              f"turned within {m['settings']['turn_within']} steps {m['turned_within_share']}, median turn "
              f"{m['turn_steps_median']} steps, steady heading error {m['steady_heading_error_deg']} deg")
    return 0


def _segments(out: Path, env_steps: int | None) -> list | None:
    """The XLA flags and jax version of each training start / resume that led to the exported
    state (those begun before its `env_steps`), from the newest checkpoint; None for runs from
    before they were recorded."""
    from activerl.files import read_json

    latest = out / "checkpoint" / "latest.json"
    if not latest.is_file():
        return None
    segments = read_json(out / "checkpoint" / read_json(latest)["dir"] / "driver.json").get("segments")
    if segments is None or env_steps is None:
        return segments
    return [s for s in segments if s["step"] < env_steps]


def main(argv: list[str]) -> int:
    cmd = tyro.cli(Command, args=argv, prog="activerl behavior")
    try:
        return _train(cmd) if isinstance(cmd, Train) else _export(cmd)
    except (ValueError, FileNotFoundError, FileExistsError) as e:
        print(f"activerl behavior: {e}", file=sys.stderr)
        return 2
