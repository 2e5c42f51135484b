"""Markdown tables from grouped runs."""

from __future__ import annotations

import numpy as np

from activerl.experiment.run_dir import RunDir
from activerl.report.aggregates import improvement_estimate, iqm_estimate
from activerl.report.paper_numbers import ABLATIONS, METRICS, paper_value
from activerl.report.runs import RunRecord
from activerl.report.stats import (
    best_score,
    curve_from_runs,
    fewer_interactions,
    final_score,
    last_two_score,
)

BASELINE = "finetune"
ONLINE_BASELINE = "online-td3"  # the zero-dataset methods compare with online TD3, as in the paper


def _ms(x: np.ndarray, digits: int = 1) -> str:
    x = np.asarray(x, np.float64)
    return f"{np.nanmean(x):.{digits}f} ± {np.nanstd(x):.{digits}f}" if len(x) > 1 else f"{x[0]:.{digits}f}"


def _summary_cells(c) -> list[str]:
    """A curve's seeds, env steps, final, last-2 mean and best (mean ± std over seeds)."""
    return [str(c.scores.shape[0]), str(int(c.env_steps[-1])), _ms(final_score(c)),
            _ms(last_two_score(c)), _ms(best_score(c))]


def _head(columns) -> list[str]:
    """A markdown table's header row and separator for these column names."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


def task_table(task: str, by_label: dict, key: str = "score_mean", with_paper: bool = True) -> str:
    """One row per method: offline (epoch 0), final, last-2 mean, best (each mean ± std over
    seeds), seeds, env steps, % fewer interactions than finetune, and the paper's number."""
    # A variant's baseline is finetune of the same variant; online-* methods' is online-td3.
    header = ["method", "seeds", "env steps", "epoch 0", "final", "last-2 mean", "best",
              f"% fewer than {BASELINE}"]
    if with_paper:
        header.append("paper (D4RL scale)")
    lines = _head(header)
    curves = {label: curve_from_runs(runs, key) for label, runs in by_label.items()}
    for label in _in_method_order(by_label):
        c = curves[label]
        base_label = _baseline_for(by_label[label][0], curves)
        fewer = None if base_label in (None, label) else fewer_interactions(c, curves[base_label])
        seeds, steps, *scores = _summary_cells(c)
        row = [label, seeds, steps, _ms(c.scores[:, 0]), *scores, "-" if fewer is None else f"{fewer:.1f}"]
        if with_paper:
            # a variant is not the paper's recipe, so it gets no paper number
            p = None if by_label[label][0].variant else paper_value(task, label)
            row.append("" if p is None else f"{p:.1f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


GOAL_FIELDS = ("goal_reached_fraction", "goal_ended_fraction")


def goal_table(by_label: dict) -> str:
    """Per method, over the seeds whose last evaluation recorded it: the fraction of episodes
    that reached the goal and the fraction that ended there. A low score with a high "reached"
    is a policy that finds the goal and comes to rest outside its reward radius. '' when no
    run recorded goal outcomes (older runs, tasks without a goal)."""
    rows = []
    for label in _in_method_order(by_label):
        last = [r.metrics[-1] for r in by_label[label] if all(f in r.metrics[-1] for f in GOAL_FIELDS)]
        if last:
            reached, ended = (np.array([m[f] for m in last]) for f in GOAL_FIELDS)
            rows.append(f"| {label} | {len(last)} | {_ms(100 * reached)} | {_ms(100 * ended)} |")
    if not rows:
        return ""
    header = ["method", "seeds", "reached the goal (% of episodes)", "ended at the goal (%)"]
    return "\n".join([*_head(header), *rows])


# How episode_table names the `eval_<name>` fields that tasks record (Task.episode_fields): a
# column title and the scale of its numbers (a share becomes a percentage).
EPISODE_COLUMNS = {"eval_fell": ("fell (% of episodes)", 100.0),
                   "eval_distance": ("distance from the spawn (m)", 1.0)}


def episode_table(by_label: dict) -> str:
    """Per method, over the seeds whose last evaluation recorded them: the task's episode fields
    (`eval_<name>`, e.g. Go1's fall rate and distance walked), mean ± std. '' when none did."""
    names = sorted({k for runs in by_label.values() for r in runs for k in r.metrics[-1]
                    if k.startswith("eval_")})
    if not names:
        return ""
    columns = [EPISODE_COLUMNS.get(k, (k, 1.0)) for k in names]  # (title, scale)
    rows = []
    for label in _in_method_order(by_label):
        last = [r.metrics[-1] for r in by_label[label] if all(k in r.metrics[-1] for k in names)]
        if last:
            cells = [_ms(scale * np.array([m[k] for m in last]))
                     for k, (_, scale) in zip(names, columns, strict=True)]
            rows.append(f"| {label} | {len(last)} | " + " | ".join(cells) + " |")
    return "\n".join([*_head(["method", "seeds", *(title for title, _ in columns)]), *rows])


# The columns of collection_table, in _collection_summary's order, with their decimals (reward
# per step needs two: it is about 1 on the locomotion tasks).
_COLLECTION_COLUMNS = (("trajectories / epoch", 1), ("mean length", 1), ("with reward (%)", 1),
                       ("reward collected", 1), ("reward per step", 2), ("first epoch with reward", 1))


def collection_table(by_label: dict) -> str:
    """What each method's online data held, from the per-trajectory records (mean ± std over
    seeds): trajectories per epoch, their mean length, the share of them that earned any
    reward, the reward collected over all epochs (maze: rewarding steps) and per collected step
    (dense-reward tasks: how good the visited states were, comparable across methods whose
    trajectories differ in length), and the first epoch that collected any. Sparse-reward tasks
    learn from that reward, so a method that finds the goal early but collects little reward
    there shows it here. '' when no run kept records."""
    rows = []
    for label in _in_method_order(by_label):
        per_seed = [s for s in (_collection_summary(r) for r in by_label[label]) if s is not None]
        if not per_seed:
            continue
        cols = np.array(per_seed, np.float64).T  # (fields, seeds)
        cells = [_ms(c, digits) for (_, digits), c in zip(_COLLECTION_COLUMNS, cols, strict=True)]
        rows.append(f"| {label} | {len(per_seed)} | " + " | ".join(cells) + " |")
    if not rows:
        return ""
    return "\n".join([*_head(["method", "seeds", *(name for name, _ in _COLLECTION_COLUMNS)]), *rows])


def _collection_summary(run: RunRecord) -> tuple[float, ...] | None:
    """The collection table's cells for one run, from its summary's trajectory columns; None where
    it kept none for some epoch 1..E (E = its evaluated epochs)."""
    n_epochs = len(run.metrics) - 1
    try:
        columns = RunDir(run.path).load_trajectories()
    except FileNotFoundError:
        return None
    epoch = columns["epoch"]
    if n_epochs < 1 or not set(range(1, n_epochs + 1)) <= set(epoch.tolist()):
        return None
    mine = (epoch >= 1) & (epoch <= n_epochs)  # a summary may run ahead of metrics.jsonl (a kill between)
    every, epoch = columns["episode_return"][mine], epoch[mine]
    lengths = columns["length"][mine].astype(np.int64)
    rewarded = epoch[every > 0]
    first = float(rewarded.min()) if len(rewarded) else np.nan
    return (len(every) / n_epochs, lengths.mean(), 100 * (every > 0).mean(), every.sum(),
            every.sum() / lengths.sum(), first)


def epoch_table(by_label: dict, key: str = "score_mean") -> str:
    """One row per run (method, seed): its score at every evaluation, epoch 0 (the offline
    policy) first, for the runs that collected (offline-only runs have one score, in the task
    table). The final / last-2 / best columns summarise these curves over seeds; this shows the
    swings themselves, seed by seed, for finding what a swinging epoch collected. '' if none."""
    runs = [r for label in _in_method_order(by_label) for r in by_label[label] if len(r.metrics) > 1]
    if not runs:
        return ""
    n_epochs = max(int(m["epoch"]) for r in runs for m in r.metrics) + 1
    lines = _head(["method", "seed", *(str(e) for e in range(n_epochs))])
    for r in runs:
        cells = [""] * n_epochs  # a run with fewer epochs (or one still running) leaves blanks
        for m in r.metrics:
            if m.get(key) is not None:
                cells[int(m["epoch"])] = f"{m[key]:.1f}"
        lines.append(f"| {r.label} | {r.seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# The paper's two ablation tables: (title, row name -> our method names, first present taken,
# the paper's numbers). Their full method (A+U, the max metric) is our `active` run of the same
# variant; the mean metric is a rescaled var (metrics.py), so a var run stands for it.
ABLATION_GRIDS = (
    ("start x exploration (the paper's Table 2)",
     {"I+R": ("I+R",), "I+P": ("I+P",), "I+U": ("I+U",), "A+R": ("A+R",), "A+P": ("A+P",),
      "A+U": ("active",)}, ABLATIONS),
    ("uncertainty metric (the paper's Table 4)",
     {"var": ("active-var",), "mean": ("active-mean", "active-var"), "min": ("active-min",),
      "max": ("active",)}, METRICS),
)


def ablation_tables(task: str, by_label: dict, key: str = "score_mean",
                    with_paper: bool = True) -> list[tuple[str, str]]:
    """The paper's ablation tables rebuilt from our runs: (title, markdown) for each grid and
    protocol variant with at least one ablation run on `task` (the full method alone is no
    ablation). Rows in the paper's order, each with seeds, env steps (a run still going has
    fewer), final, last-2 mean and best (mean ± std over seeds, blank for a row not run), and
    the paper's number (under its own recipe, whatever our variant)."""
    out = []
    variants = sorted({r.variant for runs in by_label.values() for r in runs}, key=lambda v: (v != "", v))
    for title, rows, paper in ABLATION_GRIDS:
        if task not in paper:
            continue
        for variant in variants:
            labels = {}  # row -> (label, method name) of the run standing for it, if any
            for row, names in rows.items():
                found = [(f"{n}+{variant}" if variant else n, n) for n in names]
                labels[row] = next(((lb, n) for lb, n in found if lb in by_label), (None, None))
            if not any(n not in (None, "active") for _, n in labels.values()):
                continue
            header = ["ablation", "seeds", "env steps", "final", "last-2 mean", "best"]
            if with_paper:
                header.append("paper (D4RL scale)")
            lines = _head(header)
            for row, (label, name) in labels.items():
                cells = ([""] * (len(header) - 1 - with_paper) if label is None
                         else _summary_cells(curve_from_runs(by_label[label], key)))
                if with_paper:
                    cells.append(f"{paper[task][row]:.1f}")
                shown = row if name in (None, rows[row][0]) else f"{row} (= {name.removeprefix('active-')})"
                lines.append(f"| {shown} | " + " | ".join(cells) + " |")
            out.append((f"{title}, {'variant ' + variant if variant else 'presets'}", "\n".join(lines)))
    return out


PICKS = {"final": final_score, "last-2": last_two_score, "best": best_score}


def labels_on_every_task(grouped: dict) -> list[str]:
    """The method labels run on every task of `grouped` (task -> label -> runs), in method order."""
    labels = set.intersection(*(set(by_label) for by_label in grouped.values())) if grouped else set()
    return _in_method_order({label: next(g[label] for g in grouped.values()) for label in labels})


def scores_by_task(grouped: dict, label: str, key: str = "score_mean", which: str = "final") -> list:
    """Per task of `grouped` (in name order), the per-seed `which` scores of method `label`."""
    return [PICKS[which](curve_from_runs(grouped[t][label], key)) for t in sorted(grouped)]


def iqm_table(grouped: dict, key: str = "score_mean", which: str = "final") -> str:
    """Per method present on every task: IQM over tasks x seeds with a 95% bootstrap CI
    (`aggregates`: rliable's where it imports)."""
    lines = _head(["method", f"IQM of {which} score", "95% CI", "tasks"])
    for label in labels_on_every_task(grouped):
        e = iqm_estimate(scores_by_task(grouped, label, key, which))
        lines.append(f"| {label} | {e.value:.1f} | [{e.low:.1f}, {e.high:.1f}] | {len(grouped)} |")
    return "\n".join(lines)


def improvement_table(grouped: dict, key: str = "score_mean") -> str:
    """Per active run on every task: the probability that it improves on its finetune baseline
    (of the same variant where there is one, as in the task tables), on the final and on the
    last-2 scores, with 95% bootstrap CIs. '' when no active run has a baseline on every task."""
    labels = labels_on_every_task(grouped)
    first = next(iter(grouped.values())) if grouped else {}
    rows = []
    for label in labels:
        run = first[label][0]
        base = _baseline_for(run, dict.fromkeys(labels))
        if run.name != "active" or base is None:
            continue
        cells = []
        for which in ("final", "last-2"):
            e = improvement_estimate(scores_by_task(grouped, label, key, which),
                                     scores_by_task(grouped, base, key, which))
            cells += [f"{e.value:.2f}", f"[{e.low:.2f}, {e.high:.2f}]"]
        rows.append(f"| {label} | {base} | " + " | ".join(cells) + f" | {len(grouped)} |")
    if not rows:
        return ""
    header = ["method", "over", "P(better), final", "95% CI", "P(better), last-2", "95% CI", "tasks"]
    return "\n".join([*_head(header), *rows])


_ORDER = ["bc-offline", "offline", "finetune", "rnd", "active", "I+R", "I+P", "I+U", "A+R", "A+P", "A+U",
          "D+R", "D+P", "D+U", "active-var", "active-mean", "active-min", "active-max", "restricted",
          "online-td3", "online-active"]


def _baseline_for(run: RunRecord, curves: dict) -> str | None:
    """The label of `run`'s baseline: finetune (online-td3 for the zero-dataset methods) of
    the same variant where there is one, else of the variant it extends (`y25k-noterm` extends
    `y25k`: names grow by '-'), else the preset's."""
    baseline = ONLINE_BASELINE if run.name.startswith("online-") else BASELINE
    variant = run.variant
    while variant:
        if f"{baseline}+{variant}" in curves:
            return f"{baseline}+{variant}"
        variant = variant.rpartition("-")[0]
    return baseline if baseline in curves else None


def _in_method_order(by_label: dict) -> list[str]:
    """The labels of `by_label` (label -> runs) in the paper's column order, variants after."""
    return sorted(by_label, key=lambda label: _method_order(by_label[label][0]))


def _method_order(run: RunRecord):
    return (_ORDER.index(run.name) if run.name in _ORDER else len(_ORDER), run.name, run.variant)
