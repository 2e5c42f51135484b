"""Reproduce the paper's maze2d tables (main, I/A x R/P/U ablations, uncertainty metrics) under the
`cpu` protocol, in resumable parts.

    python benchmarks/maze2d_table.py --part main --seeds 0 1 2
    python benchmarks/maze2d_table.py --part ablations --seeds 0 1 2 --time-budget-min 60
    python benchmarks/maze2d_table.py --part ablations --variants y25k-noterm --seeds 0
    python benchmarks/maze2d_table.py --part metrics --seeds 0 1 2
    python benchmarks/maze2d_table.py --part metrics --variants y25k-noterm --seeds 0
    python benchmarks/maze2d_table.py --part variants --seeds 0 --tasks maze2d-medium-easy
    python benchmarks/maze2d_table.py --part restricted --seeds 0 1 2
    python benchmarks/maze2d_table.py --part online --seeds 0 1 2   # protocol `online`, hours
    activerl report benchmarks/runs/maze2d

Each run lives in benchmarks/runs/maze2d/<task>/<learner>-<method>/seed<k>; finished runs are
skipped and unfinished ones resumed from their last epoch checkpoint, so the script can be
stopped (or run out of time) and started again. The offline phase is shared by every method
of a task and seed. Runs that would duplicate another run exactly are not repeated: A+U is
`active`, and `active-max` is `active` too (max is the paper's metric); `active-mean` is
`active-var`: the mean squared pairwise distance is 2K/(K-1) times the variance, and the agent
uses uncertainties only through argmaxes and a percentile threshold of its own scores, so the
two runs are the same run (checked: every epoch-1 figure equal, the threshold 2.5x at K = 5).
And a run whose config equals a finished run's but for its names is not run but recorded as that
run (`same_as.json`, activerl/experiment/sweep.py): I+P under y25k-noterm (rho starts, the
policy's noise, no early stop) is finetune+y25k. The ablations add D+U (our extension: a random
one of the candidates drawn from rho-hat, not the most uncertain; activerl/experiment/methods.py).

The comparison to read is the `y25k` variant (the paper's Y = 25,000 learner steps per epoch):
under the `cpu` preset's Y = 5,000 finetune cannot use its data and stays at the offline level
(benchmarks/RESULTS.md), which flatters the active method. The presets stay for the ablations,
whose cost at Y = 25,000 this machine cannot pay.

    python benchmarks/maze2d_table.py --part variants --variants y25k --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from activerl.collect.config import NO_EARLY_STOP  # noqa: E402
from activerl.experiment.config import make_config  # noqa: E402
from activerl.experiment.sweep import add_sweep_arguments, run_sweep  # noqa: E402

MAIN_TASKS = ("maze2d-medium-easy", "maze2d-large-easy", "maze2d-large-hard")
ABLATION_TASKS = ("maze2d-large-easy", "maze2d-large-hard")
ONLINE_TASKS = ("maze2d-umaze", "maze2d-medium", "maze2d-large")  # the paper's zero-dataset table
TASK_ORDER = (*MAIN_TASKS, *ONLINE_TASKS)
# Departures from the presets, to find the strongest finetune the interaction budget allows (and
# to check the active method under the same change): name -> `make_config` keyword overrides.
VARIANTS = {
    "online0.5": {"learner_online_fraction": 0.5},  # half of each learner batch from collected data
    "y25k": {"learner_steps_per_epoch": 25_000},  # the paper's Y instead of the cpu protocol's 5000
    # ... and TD3+BC's alpha kept at 2.5 while fine-tuning (no 5x decay of the BC weight); its
    # offline phase is its own (the cached offline state carries the learner config)
    "y25k-alpha1": {"learner_steps_per_epoch": 25_000, "learner_overrides": {"finetune_alpha_factor": 1.0}},
    # ... and active without early termination: every trajectory runs to the task horizon (a
    # diagnostic, not the paper's method: does stopping on `known` starve the learner of the
    # data of staying at the goal?). Finetune has no early stop, so its baseline is y25k's.
    "y25k-noterm": {"learner_steps_per_epoch": 25_000, "agent_overrides": NO_EARLY_STOP},
    # ... and active stopping on `known` only on steps without reward (termination
    # "uncertainty-unrewarded", our extension; the 200-step cap kept): a trajectory is not
    # stopped while it is in the goal radius, where the paper's rule stops it once the goal is known.
    "y25k-unrewarded": {"learner_steps_per_epoch": 25_000,
                        "agent_overrides": {"extensions.reward_stop": "not-on-reward"}},
    # ... and the uncertainty model refit on uniform batches of all the agent's data, where the
    # presets draw half of each refit batch from the newest epoch (our choice; the paper is
    # silent): on maze2d-large-hard the presets' active alternates between the goal region and
    # elsewhere epoch by epoch (RESULTS.md). Finetune does not collect by uncertainty: y25k's.
    "y25k-recent0": {"learner_steps_per_epoch": 25_000, "refit_recent_fraction": 0.0},
    # ... and half of each learner batch drawn from the collected data (first tried at the cpu
    # protocol's Y, where finetune ended at -1.7): on large-hard the few thousand rewarding steps
    # collected near the goal are a tiny share of a uniform batch over the pruned offline data.
    "y25k-online0.5": {"learner_steps_per_epoch": 25_000, "learner_online_fraction": 0.5},
    # ... y25k-noterm with LayerNorm in the critics (as the locomotion table's `ln`): on
    # maze2d-large-hard, whose pruned data holds no reward, the plain offline critic values the
    # data at ~2 at seed 0 (0.09-2.4 over seeds 0-5) where the true value is 0 (large-easy's: 0.05;
    # docs/findings.md, "The offline critic"), a spurious landscape
    # the few rewards collected must overcome. Its offline phase is its own. On large-hard (seeds
    # 0-4) active beat its finetune twin at every seed, but these critics stop the twin learning,
    # and against plain finetune active is level within the spread (docs/findings.md, "LayerNorm critics").
    "y25k-noterm-ln": {"learner_steps_per_epoch": 25_000, "agent_overrides": NO_EARLY_STOP,
                       "learner_overrides": {"critic_layer_norm": True}},
    # ... and active stopping as the paper does until a trajectory first earns reward, then
    # running it to the horizon (extensions.reward_stop "not-after-reward"): noterm
    # learns to stay at the goal but starts 7 trajectories an epoch, too few to find the goal of
    # large-hard, where the paper's stop starts ~86 and passes through. With plain and with
    # LayerNorm critics (the latter shares y25k-noterm-ln's offline phase; its finetune twin is
    # y25k-noterm-ln's). The plain one did not learn large-hard seed 0 (final -1.1; docs/findings.md,
    # "The paper's early stop").
    "y25k-untilreward": {"learner_steps_per_epoch": 25_000,
                         "agent_overrides": {"extensions.reward_stop": "not-after-reward"}},
    "y25k-untilreward-ln": {"learner_steps_per_epoch": 25_000,
                            "agent_overrides": {"extensions.reward_stop": "not-after-reward"},
                            "learner_overrides": {"critic_layer_norm": True}},
    # ... y25k-noterm with the candidates' velocities zeroed before the agent scores and starts
    # them (AgentConfig.extensions.start_at_rest): on large-hard the starts drawn from rho-hat
    # move at the data's speed (median ~4, rho's resets ~0.1), and D+U, random such starts, fails
    # as A+U does while I+U from rho learns (benchmarks/maze2d_starts.py). Does the active choice learn
    # large-hard from the same candidates at rest? And does D+U (random ones) at rest learn as I+U does?
    # Neither did (A+U 16.0, D+U -3.4 on seed 2; benchmarks/RESULTS.md, "Maze2d: other variants").
    "y25k-noterm-rest": {"learner_steps_per_epoch": 25_000,
                         "agent_overrides": {**NO_EARLY_STOP, "extensions.start_at_rest": True}},
    # ... y25k-noterm with the N candidates drawn from rho (N env resets) instead of rho-hat: the
    # active choice kept, the starts at the evaluation's own start distribution (our diagnostic:
    # on large-hard I+U from rho learns on three seeds, every run from rho-hat's states does not).
    "y25k-noterm-rhocand": {"learner_steps_per_epoch": 25_000,
                            "agent_overrides": {**NO_EARLY_STOP, "extensions.candidates": "rho"}},
    # ... y25k-noterm with half the trajectories started from rho instead of the active choice
    # (AgentConfig.extensions.rho_start_fraction): on large-hard no run whose starts are all
    # chosen collected a trajectory that leaves the data's region and then finds the goal, and
    # none scores from the evaluation's starts there; does keeping half of rho's starts fix it?
    # No (7.3 +- 4.8 over seeds 0-2, as A+U's 7.3; I+U 39.0; benchmarks/RESULTS.md,
    # "Maze2d: other variants").
    "y25k-noterm-rhomix": {"learner_steps_per_epoch": 25_000,
                           "agent_overrides": {**NO_EARLY_STOP, "extensions.rho_start_fraction": 0.5}},
    # ... y25k-noterm with the restricted variant's travel capped at 400 steps instead of 200 (our
    # diagnostic; the paper gives no cap): on the large mazes its goal policy reached 93-100% of the
    # targets 0-3 cells away but 13-20% of those 8-11 cells away, whose reached travels took a
    # median 163-178 steps, so the 200-step cap, not only the policy, may end most travels early.
    # More arrived (54%, from 35%), at 33% of the budget, and large-easy seed 0 learned less
    # (-3.2 against 61.3; benchmarks/RESULTS.md, "Maze2d: restricted starts").
    "y25k-noterm-reach400": {"learner_steps_per_epoch": 25_000,
                             "agent_overrides": {**NO_EARLY_STOP, "start.reach_max_steps": 400}},
    # ... y25k-noterm with the restricted variant's travel only from a reset that is known
    # (AgentConfig.extensions.travel_only_from_known): on large-hard 75-78% of rho's resets lie
    # in the pruned region, which the travel to an offline state walks back out of (restricted
    # -2.1 and -1.1 on seeds 0-1), while rho starts with the uncertainty exploration learn (I+U
    # 35.0 and 36.9); from an unknown reset the exploration begins at once. It learned on one seed
    # of three (-3.0, 20.7, -2.2), and medium-easy seed 0 less than restricted (benchmarks/RESULTS.md,
    # "Maze2d: restricted starts").
    "y25k-noterm-gated": {"learner_steps_per_epoch": 25_000,
                          "agent_overrides": {**NO_EARLY_STOP, "extensions.travel_only_from_known": True}},
    # ... y25k-noterm with 300k offline TD3+BC updates instead of the cpu protocol's 100k (the paper:
    # 1M): on large-hard the plain offline critic's value on the reward-free data ranges 0.09-2.4
    # over seeds at 100k updates and finetune learned only at the two lowest; trained longer
    # (benchmarks/learner_quality.py, seeds 0-1) that value peaked at 100k-150k updates (0.54, 0.18)
    # and was lower at 350k (0.20, 0.01). Its offline phase is its own. At seed 0 (level 2.43 at
    # 100k, 0.92 at 300k) neither method learned with it; at seed 3 (0.75, 0.07) finetune learned
    # late (69.4) and active, which had learned with 100k (106.9), did not (-0.7; docs/findings.md,
    # "Offline-phase length").
    "y25k-noterm-off300k": {"learner_steps_per_epoch": 25_000, "agent_overrides": NO_EARLY_STOP,
                            "offline_steps": 300_000},
    # ... y25k-noterm with the uncertainty exploration's candidate actions spread over the whole
    # action box (beta = 1.0 in unit space; the paper's grid ends at 0.5, its maze choice 0.3):
    # on large-hard A+R (uniform actions from the active starts) learned where A+U did not. Does
    # the uncertainty choice among wide candidates learn? Not a fix: large-hard 24.2 +- 15.3 over
    # seeds 0-3 against beta 0.3's 32.2 +- 43.2, and below it on both easy tasks (docs/findings.md,
    # "Exploration width (beta)").
    "y25k-noterm-beta1": {"learner_steps_per_epoch": 25_000,
                          "agent_overrides": {**NO_EARLY_STOP, "exploration.noise_scale": 1.0}},
}
# The methods each variant runs (default: finetune and active).
VARIANT_METHODS = {"y25k": ("finetune", "active", "rnd"), "y25k-noterm": ("active",),
                   "y25k-recent0": ("active",), "y25k-unrewarded": ("active",),
                   "y25k-untilreward": ("active",), "y25k-untilreward-ln": ("active",),
                   "y25k-noterm-rest": ("active", "D+U"), "y25k-noterm-rhocand": ("active",),
                   "y25k-noterm-rhomix": ("active",), "y25k-noterm-reach400": ("restricted",),
                   "y25k-noterm-gated": ("restricted",), "y25k-noterm-beta1": ("active",)}
# The ablations (start x exploration, and the uncertainty metric) run under the presets and under
# the recipe that learns the mazes on this machine (y25k-noterm: the paper's Y, no early stop;
# RESULTS.md); pick one with --variants. Their A+U (and max metric) is the `active` run of the
# same variant.
ABLATION_VARIANTS = ("", "y25k-noterm")
PARTS = {
    # (task, learner, method, variant)
    "main": [(t, learner, m, "") for t in MAIN_TASKS
             for learner, m in (("td3bc", "offline"), ("bc", "offline"), ("td3bc", "finetune"),
                                ("td3bc", "active"), ("td3bc", "rnd"))],
    "ablations": [(t, "td3bc", m, v) for t in ABLATION_TASKS for v in ABLATION_VARIANTS
                  for m in ("I+R", "I+P", "I+U", "A+R", "A+P", "D+U")],
    "metrics": [(t, "td3bc", f"active-{m}", v) for t in MAIN_TASKS for v in ABLATION_VARIANTS
                for m in ("var", "min")],
    "variants": [(t, "td3bc", m, v) for t in MAIN_TASKS for v in VARIANTS
                 for m in VARIANT_METHODS.get(v, ("finetune", "active"))],
    # the appendix's fixed-initial-state variant, beside `main`'s finetune and active, under the
    # presets and under the recipe that learns the mazes here (y25k-noterm; pick one with --variants)
    "restricted": [(t, "td3bc", "restricted", v) for t in MAIN_TASKS for v in ABLATION_VARIANTS],
    # the zero-dataset ablation; always under protocol `online`
    "online": [(t, "td3bc", m, "") for t in ONLINE_TASKS for m in ("online-td3", "online-active")],
}


def protocol_for(method: str, requested: str) -> str:
    return "online" if method.startswith("online-") else requested


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=[*PARTS, "all"], default="main")
    p.add_argument("--variants", nargs="*", default=None, choices=["", *VARIANTS],
                   help="restrict to these variants ('' = the presets)")
    add_sweep_arguments(p, runs_dir="benchmarks/runs/maze2d")
    args = p.parse_args()

    parts = list(PARTS) if args.part == "all" else [args.part]
    jobs = [(t, learner, m, v, s) for part in parts for (t, learner, m, v) in PARTS[part] for s in args.seeds
            if (args.tasks is None or t in args.tasks) and (args.methods is None or m in args.methods)
            and (args.variants is None or v in args.variants)]
    # Task-major, then seed: a seed's shared offline phase is trained once, early.
    jobs.sort(key=lambda j: (TASK_ORDER.index(j[0]), j[4]))
    configs = [make_config(t, m, learner, seed, protocol_for(m, args.protocol), variant=v,
                           **VARIANTS.get(v, {})) for t, learner, m, v, seed in jobs]
    run_sweep(configs, args.runs_dir, args.time_budget_min, args.dry_run, args.progress,
              log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
