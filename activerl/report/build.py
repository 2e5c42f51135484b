"""Assemble report.md and its figures from the runs under a directory."""

from __future__ import annotations

import collections
import fnmatch
import functools
from pathlib import Path

import numpy as np

from activerl.experiment.run_dir import RunDir
from activerl.files import atomic_write_text
from activerl.report.aggregates import backend_line, performance_profile
from activerl.report.curves import bar_figure, learning_curves_figure, performance_profile_figure
from activerl.report.runs import find_runs, group_runs
from activerl.report.stats import curve_from_runs
from activerl.report.tables import (
    ablation_tables,
    collection_table,
    episode_table,
    epoch_table,
    goal_table,
    improvement_table,
    iqm_table,
    labels_on_every_task,
    scores_by_task,
    task_table,
)

SCALES = (("score_mean", "ours", "normalised score (our reference returns)"),
          ("score_d4rl_mean", "d4rl", "normalised score (D4RL reference returns)"))


def build_report(runs_dir: Path, out: Path | None = None, evolution_epochs=(1, 4, 8, 16),
                 evolution_variants: tuple[str, ...] | None = None, iqm_tasks: tuple[str, ...] = (),
                 curve_labels: tuple[str, ...] = ()) -> Path:
    """`iqm_tasks`: glob patterns over task names (e.g. "*-medium-30"); each adds IQM tables over
    the tasks it matches, so a subset that is complete can be summarised before the rest is.
    `curve_labels`: glob patterns over the tables' method labels (e.g. "active+y25k-noterm"); when
    given, the learning-curve, bar and performance-profile figures draw only the rows they match (a
    directory of many variants otherwise draws dozens of lines a panel); the tables keep every row."""
    runs = find_runs(runs_dir)
    grouped = group_runs(runs)
    _require_matches("iqm_tasks", iqm_tasks, set(grouped), "task", runs_dir)
    _require_matches("curve_labels", curve_labels, {lb for by in grouped.values() for lb in by},
                     "method label", runs_dir)
    out = out or runs_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# activerl report: {runs_dir}", "",
          f"{len(runs)} runs, {len(grouped)} tasks. Scores are normalised evaluation returns "
          "(100 = expert, 0 = random), mean ± std over seeds. *final* = last epoch, *last-2 mean* = "
          "mean of the last two epochs, *best* = best epoch (optimistic: chosen on the evaluation). "
          "*% fewer* = how many fewer online steps the method needs to first reach finetune's best "
          "seed-mean score (online-td3's for the online-* methods; the paper's last column; '-' = never, "
          "or undefined). *epoch 0* = the offline policy (a random one for online-*).", "",
          machines_line(runs), "", backend_line(), ""]
    # A task scored with D4RL's reference returns (locomotion) has one scale: its tables go in the
    # "ours" section, with the paper's column, and are not repeated in the D4RL one.
    one_scale = {t for t, by in grouped.items() if _scales_agree(by)}
    for key, scale, ylabel in SCALES:
        have = {t: {lb: rs for lb, rs in by.items() if all(m.get(key) is not None for m in rs[0].metrics)}
                for t, by in grouped.items() if scale == "ours" or t not in one_scale}
        have = {t: by for t, by in have.items() if by}
        if not have:
            continue
        md += [f"## Scores on the {scale} scale", ""]
        shown_once = sorted(one_scale & set(have)) if scale == "ours" else []
        if shown_once:
            md += [f"{', '.join(shown_once)}: our reference returns are D4RL's, "
                   "so the two scales agree and these tables carry the paper's column.", ""]
        for task in sorted(have):
            with_paper = scale == "d4rl" or task in one_scale
            md += [f"### {task}", "", task_table(task, have[task], key, with_paper=with_paper), ""]
            for title, table in ablation_tables(task, have[task], key, with_paper=with_paper):
                md += [f"### {task}: ablation, {title}", "", table, ""]
        if scale == "ours":
            for task in sorted(have):
                goals = goal_table(have[task])
                if goals:
                    md += [f"### {task}: goal outcome of the last evaluation", "", goals, ""]
                episodes = episode_table(have[task])
                if episodes:
                    md += [f"### {task}: how the last evaluation's episodes ended", "", episodes, ""]
                collected = collection_table(have[task])
                if collected:
                    md += [f"### {task}: what the collected data held", "", collected, ""]
            md += _exploration_grids(have, key, ylabel, out)
        for family, tasks in sorted(_families(have).items()):
            if len(tasks) > 1:
                md += _family_aggregates(family, {t: have[t] for t in tasks}, key, scale, ylabel, out,
                                         curve_labels)
        for pattern in iqm_tasks:
            subset = {t: by for t, by in have.items() if fnmatch.fnmatchcase(t, pattern)}
            if subset:
                md += [f"### IQM over the tasks matching `{pattern}` ({scale} scale: "
                       f"{', '.join(sorted(subset))})", "", iqm_table(subset, key, "final"), "",
                       iqm_table(subset, key, "last-2"), ""]
        curves = {t: {lb: curve_from_runs(rs, key) for lb, rs in by.items() if _drawn(lb, curve_labels)}
                  for t, by in have.items()}
        curves = {t: c for t, c in curves.items() if c}
        if not curves:
            continue
        learning_curves_figure(curves, out / f"learning-curves-{scale}.png", ylabel)
        bar_figure(curves, out / f"final-scores-{scale}.png", ylabel)
        if curve_labels:
            md += [f"Figures: the rows matching {', '.join(f'`{p}`' for p in curve_labels)}.", ""]
        md += [f"![learning curves]({f'learning-curves-{scale}.png'})", "",
               f"![final scores]({f'final-scores-{scale}.png'})", ""]
    epochs = {task: epoch_table(by_label) for task, by_label in sorted(grouped.items())}
    if any(epochs.values()):
        md += ["## Score at every epoch, run by run (ours scale)", ""]
        for task, table in epochs.items():
            if table:
                md += [f"### {task}: score at every epoch", "", table, ""]
    md += _evolution_figures(grouped, out, evolution_epochs, evolution_variants)
    md += _roundabout_figures(grouped, out)
    md += _terrain_figures(grouped, out)
    path = out / "report.md"
    atomic_write_text(path, "\n".join(md) + "\n")
    return path


def _exploration_grids(have: dict, key: str, ylabel: str, out: Path) -> list[str]:
    """For the tasks whose active runs span an epsilon x beta grid, its table and one heat map."""
    from activerl.report.exploration_grid import (
        exploration_cells,
        exploration_heatmap_figure,
        exploration_table,
        spans_a_grid,
    )

    cells = {task: exploration_cells(by_label, key) for task, by_label in sorted(have.items())}
    cells = {task: c for task, c in cells.items() if spans_a_grid(c)}
    if not cells:
        return []
    md = []
    for task, c in cells.items():
        md += [f"### {task}: active over epsilon x beta (final score, mean ± std (seeds))", "",
               exploration_table(c), ""]
    exploration_heatmap_figure(cells, out / "exploration-grid.png", ylabel)
    return md + ["![epsilon x beta](exploration-grid.png)", ""]


# The methods a performance profile draws (TD3+BC's, each with any variant), where run on every task.
PROFILE_METHODS = ("offline", "finetune", "rnd", "active")


@functools.cache
def task_family(task: str) -> str:
    """The task's family ("maze2d", "locomotion"); "other" for a name the registry does not know."""
    from activerl.tasks import get_task, task_names

    return get_task(task).family if task in task_names() else "other"


def _families(grouped: dict) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for task in sorted(grouped):
        out.setdefault(task_family(task), []).append(task)
    return out


def _family_aggregates(family: str, grouped: dict, key: str, scale: str, ylabel: str, out: Path,
                       curve_labels: tuple[str, ...]) -> list[str]:
    """A family's aggregates over its tasks x seeds: the IQM tables, active's probability of
    improvement over finetune and the performance profile of the final scores (its figure draws
    PROFILE_METHODS, those matching `curve_labels` where given)."""
    md = [f"### IQM over the {family} tasks ({scale} scale: {', '.join(sorted(grouped))})", "",
          iqm_table(grouped, key, "final"), "", iqm_table(grouped, key, "last-2"), ""]
    improvement = improvement_table(grouped, key)
    if improvement:
        md += [f"### Probability of improvement over the {family} tasks ({scale} scale)", "",
               "The chance that a run of the method scores above a run of the baseline on a task (ties "
               "count half), averaged over the tasks.", "", improvement, ""]
    first = next(iter(grouped.values()))
    labels = [lb for lb in labels_on_every_task(grouped)
              if first[lb][0].name in PROFILE_METHODS and _drawn(lb, curve_labels)]
    if not labels:
        return md
    scores = {lb: scores_by_task(grouped, lb, key, "final") for lb in labels}
    pooled = np.concatenate([np.concatenate(s) for s in scores.values()])
    pooled = pooled[np.isfinite(pooled)]
    if pooled.size == 0:
        return md
    margin = 0.05 * (pooled.max() - pooled.min()) or 1.0
    taus = np.linspace(pooled.min() - margin, pooled.max() + margin, 101)
    name = f"performance-profile-{family}-{scale}.png"
    performance_profile_figure({lb: performance_profile(s, taus) for lb, s in scores.items()}, taus,
                               out / name, f"final {ylabel}",
                               f"{family}: {len(grouped)} tasks, every seed ({scale} scale)")
    return md + [f"### Performance profile over the {family} tasks ({scale} scale)", "",
                 "The fraction of runs (every seed of every task) whose final score is above each "
                 "threshold, with its 95% interval.", "", f"![performance profile]({name})", ""]


def _require_matches(field: str, patterns: tuple[str, ...], names: set[str], what: str, runs_dir) -> None:
    """A glob pattern that matches none of `names` is an error naming it and the names there are."""
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(n, p) for n in names)]
    if unmatched:
        raise ValueError(f"{field} {unmatched} match no {what} under {runs_dir} "
                         f"({what}s: {', '.join(sorted(names))})")


def _drawn(label: str, patterns: tuple[str, ...]) -> bool:
    return not patterns or any(fnmatch.fnmatchcase(label, p) for p in patterns)


def _cpu_label(machine: dict) -> str:
    n = machine.get("cpus_usable")  # absent in runs made before machine.jsonl recorded it
    return machine["cpu"] if n is None else f"{machine['cpu']} ({n} core{'s' if n != 1 else ''})"


def machines_line(runs) -> str:
    """Which CPUs the runs were computed on, and with how many usable cores where recorded, from
    their machine.jsonl (XLA's floats depend on both, so a seed reproduces exactly only on the same
    kind of machine with the same core count)."""
    counts: collections.Counter = collections.Counter()
    for r in runs:
        starts = RunDir(r.path).read_machines()
        cpus = sorted({_cpu_label(line["machine"]) for line in starts})
        counts[" + ".join(cpus) if cpus else "not recorded (made before machine.jsonl existed)"] += 1
    return "Machines (CPU of each run's starts, from machine.jsonl): " + "; ".join(
        f"{cpu}: {n} run{'s' if n != 1 else ''}" for cpu, n in sorted(counts.items())) + "."


def _scales_agree(by_label: dict) -> bool:
    """Whether every evaluation of every run scores the same on both scales."""
    return all(m.get("score_d4rl_mean") is not None and m["score_d4rl_mean"] == m.get("score_mean")
               for runs in by_label.values() for r in runs for m in r.metrics)


def _evolution_variants(by_label: dict, wanted: tuple[str, ...] | None) -> list[str]:
    """The variants to draw: `wanted`, else the presets if the task has them, else every variant
    with both an active and a finetune run (so the figures come in comparable pairs)."""
    paired = sorted({r[0].variant for r in by_label.values() if r[0].method == "active"}
                    & {r[0].variant for r in by_label.values() if r[0].method == "finetune"})
    if wanted is not None:
        return [v for v in wanted if any(r[0].variant == v for r in by_label.values())]
    return [""] if "" in paired else paired


def _evolution_figures(grouped, out: Path, show, variants: tuple[str, ...] | None = None) -> list[str]:
    """For maze tasks, the dataset-evolution figure of the first seed of active and finetune."""
    md, offline_xy = [], {}  # offline (x, y) per dataset, loaded once for all its figures
    for task_name, by_label in sorted(grouped.items()):
        for variant in _evolution_variants(by_label, variants):
            for name in ("active", "finetune"):
                runs = next((rs for rs in by_label.values()
                             if rs[0].method == name and rs[0].variant == variant), None)
                if runs is not None:
                    md += _evolution_figure(task_name, runs[0], out, show, offline_xy)
    return md


def _evolution_figure(task_name: str, record, out: Path, show, offline_xy: dict) -> list[str]:
    """One run's dataset-evolution figure and its markdown; [] where it kept no positions."""
    from activerl.report.trajectories import dataset_evolution_figure
    from activerl.tasks import get_task

    run = RunDir(record.path)
    n_epochs = len(record.metrics) - 1
    try:
        epochs = [run.load_positions(e) for e in range(1, n_epochs + 1)]
    except FileNotFoundError:
        return []  # positions not kept
    cfg = record.config
    task = get_task(task_name, num_samples=cfg.get("num_samples"), seed=cfg.get("dataset_seed", 0))
    if task.maze_view() is None:
        return []  # not a maze (the roundabout's positions have their own figure)
    key = (task_name, cfg.get("num_samples"), cfg.get("dataset_seed", 0))
    if key not in offline_xy:
        offline_xy[key] = task.trajectory_positions(task.offline_dataset(progress=False))
    grids = [run.load_uncertainty_grid(e) for e in range(0, n_epochs + 1)]
    name = f"evolution-{task_name}-{record.label.replace('+', '-')}.png"
    dataset_evolution_figure(task, offline_xy[key], epochs, grids, list(show), out / name,
                             title=f"{task_name}: {record.label} (seed {record.seed})")
    return [f"### Dataset evolution: {task_name}, {record.label}", "", f"![evolution]({name})", ""]


# The methods of the roundabout and terrain figures, one panel each (the paper's figure), in this order.
PANEL_METHODS = ("finetune", "rnd", "active")


def _method_panels(by_label: dict, methods: tuple[str, ...]) -> tuple[list, list]:
    """One panel per method of `methods` (its preset, else its first variant; its lowest seed)
    whose summary kept positions: ([(title, [Positions per epoch])], [the records drawn])."""
    records = []
    for method in methods:
        labels = sorted((lb for lb, rs in by_label.items() if rs[0].method == method),
                        key=lambda lb: (by_label[lb][0].variant != "", lb))
        if labels:
            records.append(by_label[labels[0]][0])
    panels, shown = [], []
    for record in records:
        run = RunDir(record.path)
        try:
            epochs = [run.load_positions(e) for e in range(1, len(record.metrics))]
        except FileNotFoundError:
            continue  # made before this family's positions were kept
        if epochs:
            panels.append((f"{record.label} (seed {record.seed})", epochs))
            shown.append(record)
    return panels, shown


def _terrain_figures(grouped, out: Path) -> list[str]:
    """For Go1 tasks, the terrain figure (`report.terrain_plot`): the three terrains, and where
    each of PANEL_METHODS' collected trajectories went on the task's collection terrain."""
    from activerl.report.terrain_plot import terrain_figure
    from activerl.tasks import get_task

    md = []
    for task_name, by_label in sorted(grouped.items()):
        if task_family(task_name) != "go1":
            continue
        panels, shown = _method_panels(by_label, PANEL_METHODS)
        if not panels:
            continue
        cfg = shown[0].config
        task = get_task(task_name, num_samples=cfg.get("num_samples"), seed=cfg.get("dataset_seed", 0))
        offline_xy = task.trajectory_positions(task.offline_dataset(progress=False))
        name = f"terrain-{task_name}.png"
        terrain_figure(task.collection_terrain, offline_xy, panels, out / name,
                       title=f"{task_name}: the terrains, and where each method collected")
        md += [f"### {task_name}: the terrains, and where each method collected", "",
               f"Top: the three terrains from above (height; U up-stair pyramid, D pit, O obstacles, R "
               f"uneven). Bottom: {task.collection_terrain}, where {task_name}'s active phase collects, "
               f"with the offline data's positions (grey, recorded on flat ground) and each method's "
               f"collected trajectories (its lowest seed), coloured by epoch, their starts in red.", "",
               f"![terrain]({name})", ""]
    return md


def _roundabout_figures(grouped, out: Path) -> list[str]:
    """For roundabout tasks, the paper's roundabout figure (`report.roundabout_plot`)."""
    md = []
    for task_name, by_label in sorted(grouped.items()):
        if task_family(task_name) == "roundabout":
            md += _roundabout_figure(task_name, by_label, out)
    return md


def _roundabout_figure(task_name: str, by_label: dict, out: Path) -> list[str]:
    """The figure from the lowest seed of each of PANEL_METHODS (its preset, else its first
    variant) whose summary kept positions, and its markdown; [] where none did. The ring points
    take their colour from active's epoch-0 candidate uncertainties (the model whose scores chose
    its starts), else from the first panel's run that kept them."""
    from activerl.report.roundabout_plot import roundabout_figure
    from activerl.tasks import get_task

    panels, shown = _method_panels(by_label, PANEL_METHODS)
    if not panels:
        return []
    ranked = sorted(shown, key=lambda r: r.method != "active")
    coloured = next((r for r in ranked if RunDir(r.path).load_candidate_uncertainty(0) is not None), None)
    uncertainty = None if coloured is None else RunDir(coloured.path).load_candidate_uncertainty(0)
    cfg = shown[0].config
    task = get_task(task_name, num_samples=cfg.get("num_samples"), seed=cfg.get("dataset_seed", 0))
    offline_xy = task.trajectory_positions(task.offline_dataset(progress=False))
    name = f"roundabout-{task_name}.png"
    whose = ("none recorded" if coloured is None
             else f"{coloured.label}'s {coloured.config.get('model')} model, seed {coloured.seed}")
    roundabout_figure(task, offline_xy, uncertainty, whose, panels, out / name,
                      title=f"{task_name}: where each method's collected trajectories went")
    return [f"### {task_name}: where each method's collected trajectories went", "",
            f"Left: the road, the offline data (grey) and the 8 candidate starts on the ring, coloured by "
            f"the mean state uncertainty of their traffic draws after the offline phase ({whose}). Then "
            f"one panel per method, its lowest seed: the trajectories it collected, coloured by epoch, "
            f"their starts in red.", "", f"![roundabout]({name})", ""]
