"""Report statistics and tables on hand-made run directories."""

import json

import numpy as np
import pytest

from activerl.experiment.run_dir import RunDir
from activerl.report import aggregates
from activerl.report.build import build_report, machines_line
from activerl.report.runs import find_runs, group_runs
from activerl.report.stats import Curve, curve_from_runs, fewer_interactions, iqm, iqm_with_ci, steps_to_reach
from activerl.report.tables import (
    ablation_tables,
    collection_table,
    episode_table,
    epoch_table,
    goal_table,
    task_table,
)


@pytest.fixture(autouse=True)
def fast_bootstrap(monkeypatch):
    """Reports here need no tight intervals: fewer resamples keep the tests fast."""
    monkeypatch.setattr(aggregates, "REPS", 50)


def write_run(root, task, method, seed, scores, learner="td3bc", steps_per_epoch=5000, variant="",
              d4rl_factor=0.5):
    d = root / task / (f"{learner}-{method}" + (f"+{variant}" if variant else "")) / f"seed{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"task": task, "learner": learner, "method": method,
                                               "seed": seed, "variant": variant}))
    lines = [{"epoch": e, "env_steps": e * steps_per_epoch, "score_mean": s,
              "score_d4rl_mean": s * d4rl_factor}
             for e, s in enumerate(scores)]
    (d / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    return d


def curve(*means):
    return Curve(np.arange(len(means)) * 5000.0, np.array([means]))


def test_fewer_interactions_matches_the_definition():
    finetune = curve(0, 10, 20, 40, 30, 35, 38, 39, 40)  # best 40 first reached at 15k steps
    active = curve(0, 45, 50, 60, 60, 60, 60, 60, 60)  # reaches 40 at 5k steps
    assert steps_to_reach(finetune, 40) == 15000
    assert fewer_interactions(active, finetune) == pytest.approx(100 * (1 - 5000 / 15000))
    # never reaches the baseline's best -> undefined
    assert fewer_interactions(curve(0, 1, 2, 3), finetune) is None
    # baseline best at epoch 0 (collecting never helped) -> undefined
    assert fewer_interactions(active, curve(50, 10, 20)) is None
    # a baseline "best" within noise of its offline score is inconclusive too
    assert fewer_interactions(active, curve(-7.1, -7.3, -7.05, -7.2)) is None
    assert fewer_interactions(curve(-7.1, 5.0), curve(-7.1, -7.3, -5.0, -7.2)) == pytest.approx(50.0)
    # slower than the baseline -> negative
    assert fewer_interactions(curve(0, 0, 0, 0, 0, 40), curve(0, 0, 40)) == pytest.approx(-150.0)


def test_fewer_interactions_uses_seed_means():
    finetune = Curve(np.array([0.0, 5000, 10000]), np.array([[0, 50, 10], [0, 10, 30]]))  # mean best 30 @5k
    active = Curve(np.array([0.0, 5000, 10000]), np.array([[0, 20, 40], [0, 20, 40]]))  # 30 first @10k
    assert fewer_interactions(active, finetune) == pytest.approx(-100.0)


def test_iqm_and_bootstrap_interval():
    assert iqm([1, 2, 3, 4]) == pytest.approx(2.5)
    assert iqm([0, 1, 2, 3, 100, -100, 1, 2]) == pytest.approx(np.mean([1, 1, 2, 2]))
    m, lo, hi = iqm_with_ci([np.array([1.0, 2, 3]), np.array([10.0, 11, 12])], reps=500)
    assert lo <= m <= hi
    m, lo, hi = iqm_with_ci([np.full(3, 5.0)], reps=50)
    assert m == lo == hi == 5.0


def test_tables_and_report_from_run_dirs(tmp_path):
    for seed in range(3):
        write_run(tmp_path, "maze2d-large-hard", "finetune", seed, [0, 5 + seed, 10, 20, 18])
        write_run(tmp_path, "maze2d-large-hard", "active", seed, [0, 30, 60 + seed, 90, 100])
    write_run(tmp_path, "maze2d-large-hard", "offline", 0, [1.0])
    runs = find_runs(tmp_path)
    grouped = group_runs(runs)
    assert set(grouped["maze2d-large-hard"]) == {"finetune", "active", "offline"}
    c = curve_from_runs(grouped["maze2d-large-hard"]["active"])
    assert c.scores.shape == (3, 5) and list(c.env_steps) == [0, 5000, 10000, 15000, 20000]
    table = task_table("maze2d-large-hard", grouped["maze2d-large-hard"], with_paper=True)
    active_row = next(line for line in table.splitlines() if line.startswith("| active "))
    cells = [x.strip() for x in active_row.strip("|").split("|")]
    assert cells[4] == "100.0 ± 0.0"  # final
    assert cells[5] == "95.0 ± 0.0"  # last-2 mean
    # finetune's best seed mean is 20 at 15k steps; active passes it at 5k: 66.7% fewer
    assert cells[7] == "66.7"
    assert cells[8] == "201.7"  # the paper's number beside ours
    path = build_report(tmp_path)
    text = path.read_text()
    assert "maze2d-large-hard" in text and "66.7" in text
    assert (path.parent / "learning-curves-ours.png").stat().st_size > 1000
    assert (path.parent / "learning-curves-d4rl.png").is_file()


def test_a_task_scored_on_d4rl_returns_is_reported_once_with_the_paper_column(tmp_path):
    for method, scores in (("finetune", [60, 80, 90]), ("active", [60, 95, 97])):
        write_run(tmp_path, "hopper-medium-30", method, 0, scores, d4rl_factor=1.0)
        write_run(tmp_path, "maze2d-large-hard", method, 0, scores)
    text = build_report(tmp_path).read_text()
    ours, d4rl = text.split("## Scores on the d4rl scale")
    d4rl = d4rl.split("\n## ")[0]  # the d4rl section alone, not the per-epoch tables after it
    assert "### hopper-medium-30" in ours and "### hopper-medium-30" not in d4rl
    assert "### maze2d-large-hard" in ours and "### maze2d-large-hard" in d4rl
    hopper_table = ours.split("### hopper-medium-30")[1].split("###")[0]
    assert "paper (D4RL scale)" in hopper_table and "| 96.7 |" in hopper_table  # the paper's active
    maze_table = ours.split("### maze2d-large-hard")[1].split("###")[0]
    assert "paper (D4RL scale)" not in maze_table


def test_a_variant_is_its_own_row_and_compares_with_finetune_of_the_same_variant(tmp_path):
    task = "maze2d-large-hard"
    write_run(tmp_path, task, "finetune", 0, [0, 50, 50])
    write_run(tmp_path, task, "finetune", 0, [0, 10, 20], variant="online0.5")
    write_run(tmp_path, task, "active", 0, [0, 20, 30], variant="online0.5")
    write_run(tmp_path, task, "A+U", 0, [0, 20, 30])
    by_label = group_runs(find_runs(tmp_path))[task]
    assert set(by_label) == {"finetune", "finetune+online0.5", "active+online0.5", "A+U"}
    rows = {line.split("|")[1].strip(): [x.strip() for x in line.strip("|").split("|")]
            for line in task_table(task, by_label, with_paper=True).splitlines()[2:]}
    assert list(rows) == ["finetune", "finetune+online0.5", "active+online0.5", "A+U"]
    assert rows["active+online0.5"][7] == "50.0"  # reaches finetune+online0.5's best 20 at 5k of 10k
    assert rows["active+online0.5"][8] == ""  # no paper number for a variant
    assert rows["A+U"][7] == "-"  # never reaches the preset finetune's 50


def test_a_variant_without_its_own_finetune_compares_with_the_variant_it_extends(tmp_path):
    task = "maze2d-medium-easy"
    write_run(tmp_path, task, "finetune", 0, [0, 80, 80])
    write_run(tmp_path, task, "finetune", 0, [0, 10, 20], variant="y25k")
    write_run(tmp_path, task, "active", 0, [0, 20, 30], variant="y25k-noterm")
    by_label = group_runs(find_runs(tmp_path))[task]
    rows = {line.split("|")[1].strip(): [x.strip() for x in line.strip("|").split("|")]
            for line in task_table(task, by_label, with_paper=False).splitlines()[2:]}
    assert rows["active+y25k-noterm"][7] == "50.0"  # finetune+y25k's best 20 at 5k of 10k, not "-"


def test_online_methods_compare_with_online_td3(tmp_path):
    task = "maze2d-medium-easy"
    write_run(tmp_path, task, "finetune", 0, [0, 90, 90])
    write_run(tmp_path, task, "online-td3", 0, [0, 5, 10, 20])
    write_run(tmp_path, task, "online-active", 0, [0, 25, 30, 30])
    by_label = group_runs(find_runs(tmp_path))[task]
    rows = {line.split("|")[1].strip(): [x.strip() for x in line.strip("|").split("|")]
            for line in task_table(task, by_label, with_paper=False).splitlines()[2:]}
    assert rows["online-active"][7] == "66.7"  # online-td3's best 20 at 15k; online-active at 5k
    assert rows["online-td3"][7] == "-"


def test_inconsistent_env_steps_are_an_error(tmp_path):
    write_run(tmp_path, "t", "active", 0, [0, 1, 2], steps_per_epoch=5000)
    write_run(tmp_path, "t", "active", 1, [0, 1, 2], steps_per_epoch=4000)
    with pytest.raises(ValueError, match="env steps"):
        curve_from_runs(group_runs(find_runs(tmp_path))["t"]["active"])


def test_no_runs_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no run directories"):
        find_runs(tmp_path)


def test_goal_outcomes_are_tabled_only_where_recorded(tmp_path):
    task = "maze2d-medium-easy"
    write_run(tmp_path, task, "finetune", 0, [0, 90, 0])  # an older run: no goal fields
    for seed, (reached, ended) in enumerate([(1.0, 0.0), (0.9, 0.5)]):
        d = write_run(tmp_path, task, "active", seed, [0, 50, 10])
        lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
        lines[-1].update(goal_reached_fraction=reached, goal_ended_fraction=ended)
        (d / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    by_label = group_runs(find_runs(tmp_path))[task]
    rows = [line.split(" | ") for line in goal_table(by_label).splitlines()[2:]]
    assert [r[0].strip("| ") for r in rows] == ["active"]  # finetune recorded none
    assert rows[0][1:] == ["2", "95.0 ± 5.0", "25.0 ± 25.0 |"]
    assert goal_table({"finetune": by_label["finetune"]}) == ""
    report = build_report(tmp_path).read_text()
    assert "goal outcome of the last evaluation" in report


def test_collection_table_summarises_the_trajectory_records(tmp_path):
    task = "maze2d-medium-easy"
    write_run(tmp_path, task, "finetune", 0, [0, 5, 5])  # no records kept: no row
    d = write_run(tmp_path, task, "active", 0, [0, 50, 10])
    epochs = [[(0.0, 40), (0.0, 60)],  # epoch 1: two trajectories, no reward
              [(12.0, 100), (0.0, 20), (3.0, 30), (0.0, 50)]]  # epoch 2: the first reward
    for e, trajs in enumerate(epochs, start=1):
        RunDir(d).record_trajectories(e, [{"episode_return": r, "length": n} for r, n in trajs])
    by_label = group_runs(find_runs(tmp_path))[task]
    rows = [line.split(" | ") for line in collection_table(by_label).splitlines()[2:]]
    assert [r[0].strip("| ") for r in rows] == ["active"]
    # 6 trajectories over 2 epochs, mean length 50, 2 of 6 rewarded, 15 reward (0.05 per step of
    # the 300 collected), first in epoch 2
    assert rows[0][1:] == ["1", "3.0", "50.0", "33.3", "15.0", "0.05", "2.0 |"]
    assert collection_table({"finetune": by_label["finetune"]}) == ""
    assert "what the collected data held" in build_report(tmp_path).read_text()


def test_evolution_figures_pick_the_presets_else_the_paired_variants(tmp_path):
    from activerl.report.build import _evolution_variants

    task = "maze2d-large-easy"
    write_run(tmp_path, task, "finetune", 0, [0, 1], variant="y25k")
    write_run(tmp_path, task, "active", 0, [0, 1], variant="y25k")
    write_run(tmp_path, task, "active", 0, [0, 1], variant="y25k-noterm")  # no finetune: unpaired
    by_label = group_runs(find_runs(tmp_path))[task]
    assert _evolution_variants(by_label, None) == ["y25k"]
    assert _evolution_variants(by_label, ("", "y25k-noterm")) == ["y25k-noterm"]  # "" absent here
    write_run(tmp_path, task, "finetune", 0, [0, 1])
    write_run(tmp_path, task, "active", 0, [0, 1])
    assert _evolution_variants(group_runs(find_runs(tmp_path))[task], None) == [""]
    # a learner other than TD3+BC names its runs "iql-active": the figure picks them by method
    write_run(tmp_path, "antmaze-umaze-30", "finetune", 0, [0, 1], variant="x", learner="iql")
    write_run(tmp_path, "antmaze-umaze-30", "active", 0, [0, 1], variant="x", learner="iql")
    assert _evolution_variants(group_runs(find_runs(tmp_path))["antmaze-umaze-30"], None) == ["x"]


def test_machines_line_counts_the_cpus_runs_were_made_on(tmp_path):
    def start(cpu, epoch=0, cores=None):
        machine = {"cpu": cpu} if cores is None else {"cpu": cpu, "cpus_usable": cores}
        return json.dumps({"start_epoch": epoch, "machine": machine, "offline_learner_machine": None}) + "\n"

    write_run(tmp_path, "maze2d-umaze", "finetune", 0, [0, 1])  # made before machine.jsonl existed
    (write_run(tmp_path, "maze2d-umaze", "finetune", 1, [0, 1]) / "machine.jsonl").write_text(start("Xeon"))
    (write_run(tmp_path, "maze2d-umaze", "active", 0, [0, 1]) / "machine.jsonl").write_text(start("Xeon"))
    (write_run(tmp_path, "maze2d-umaze", "active", 1, [0, 1]) / "machine.jsonl").write_text(
        start("Xeon") + start("EPYC", 1))  # resumed on another machine
    (write_run(tmp_path, "maze2d-umaze", "rnd", 0, [0, 1]) / "machine.jsonl").write_text(
        start("Xeon", cores=2))
    line = machines_line(find_runs(tmp_path))
    assert "EPYC + Xeon: 1 run;" in line and "Xeon: 2 runs" in line and "not recorded" in line
    assert "Xeon (2 cores): 1 run" in line  # the core count, where the run recorded it
    assert "Machines" in build_report(tmp_path).read_text()


def test_iqm_over_a_chosen_subset_of_tasks(tmp_path):
    for task in ("hopper-medium-30", "walker2d-medium-30", "hopper-random-30"):
        write_run(tmp_path, task, "bc", 0, [10.0], learner="bc")
        write_run(tmp_path, task, "offline", 0, [20.0])
    for task in ("hopper-medium-30", "walker2d-medium-30"):  # active only on the medium tasks
        write_run(tmp_path, task, "active", 0, [20.0, 50.0, 80.0])
    text = build_report(tmp_path, iqm_tasks=("*-medium-30",)).read_text()
    everywhere = text.split("### IQM over the locomotion tasks (ours scale")[1].split("###")[0]
    assert "| offline |" in everywhere and "| active |" not in everywhere
    medium = text.split("### IQM over the tasks matching `*-medium-30`")[1].split("###")[0]
    assert "hopper-medium-30, walker2d-medium-30" in medium
    assert "| active | 80.0 | [80.0, 80.0] | 2 |" in medium
    with pytest.raises(ValueError, match=r"\*-expert-30"):
        build_report(tmp_path, iqm_tasks=("*-expert-30",))


def test_epoch_table_lists_every_run_in_method_order_with_blanks_for_missing_epochs(tmp_path):
    write_run(tmp_path, "maze2d-umaze", "active", 1, [0.0, 12.34, 56.0])
    write_run(tmp_path, "maze2d-umaze", "active", 0, [0.0, 90.0, 5.0])
    write_run(tmp_path, "maze2d-umaze", "finetune", 0, [0.0, 7.0])  # one epoch fewer (still running)
    write_run(tmp_path, "maze2d-umaze", "offline", 0, [0.0])  # offline only: in the task table alone
    by_label = group_runs(find_runs(tmp_path))["maze2d-umaze"]
    lines = epoch_table(by_label).splitlines()
    assert lines[0] == "| method | seed | 0 | 1 | 2 |"
    # finetune before active (the paper's column order), seeds in order, the swing of seed 0 visible
    assert lines[2:] == ["| finetune | 0 | 0.0 | 7.0 |  |", "| active | 0 | 0.0 | 90.0 | 5.0 |",
                         "| active | 1 | 0.0 | 12.3 | 56.0 |"]
    text = build_report(tmp_path).read_text()
    assert "## Score at every epoch, run by run" in text and "| active | 1 | 0.0 | 12.3 | 56.0 |" in text
    assert epoch_table({"offline": by_label["offline"]}) == ""


def test_ablation_grids_rebuild_the_papers_tables_per_variant(tmp_path):
    task = "maze2d-large-easy"
    for seed in range(2):
        write_run(tmp_path, task, "active", seed, [0, 50, 80 + 10 * seed], variant="y25k-noterm")
    write_run(tmp_path, task, "I+U", 0, [0, 1, 3], variant="y25k-noterm")
    write_run(tmp_path, task, "active-var", 0, [0, 20, 40], variant="y25k-noterm")
    write_run(tmp_path, task, "active", 0, [0, 5, 6])  # presets: the full method alone, no grid
    write_run(tmp_path, "maze2d-medium-easy", "I+U", 0, [0, 1])  # no Table 2 for this task
    grouped = group_runs(find_runs(tmp_path))
    tables = dict(ablation_tables(task, grouped[task]))
    starts = "start x exploration (the paper's Table 2), variant y25k-noterm"
    metrics = "uncertainty metric (the paper's Table 4), variant y25k-noterm"
    assert set(tables) == {starts, metrics}
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[1:]]
            for line in tables[starts].splitlines()[2:]}
    assert list(rows) == ["I+R", "I+P", "I+U", "A+R", "A+P", "A+U"]
    assert rows["I+U"] == ["1", "10000", "3.0", "2.0", "3.0", "51.1"]
    assert rows["A+U"][:3] == ["2", "10000", "85.0 ± 5.0"]  # A+U is `active` of the same variant
    assert rows["I+R"] == ["", "", "", "", "", "45.5"]  # not run: blank, the paper's number kept
    metric_rows = tables[metrics].splitlines()[2:]
    # mean is a rescaled var: the var run stands for it, and says so
    assert [line.split("|")[1].strip() for line in metric_rows] == ["var", "mean (= var)", "min", "max"]
    assert metric_rows[1].split("|")[2:5] == metric_rows[0].split("|")[2:5]
    assert ablation_tables("maze2d-medium-easy", grouped["maze2d-medium-easy"]) == []
    report = build_report(tmp_path).read_text()
    assert f"### maze2d-large-easy: ablation, {starts}" in report


def test_curve_labels_pick_the_figures_rows_and_leave_the_tables_whole(tmp_path, monkeypatch):
    import activerl.report.build as build

    for method in ("finetune", "active", "rnd"):
        write_run(tmp_path, "maze2d-large-hard", method, 0, [0, 10, 20])
    write_run(tmp_path, "maze2d-large-hard", "offline", 0, [1.0])
    drawn = []
    monkeypatch.setattr(build, "learning_curves_figure", lambda curves, path, ylabel: drawn.append(curves))
    text = build.build_report(tmp_path, curve_labels=("fine*", "active")).read_text()
    assert [sorted(c["maze2d-large-hard"]) for c in drawn] == [["active", "finetune"]] * 2  # both scales
    assert "| rnd |" in text and "Figures: the rows matching `fine*`, `active`." in text
    drawn.clear()
    build.build_report(tmp_path)  # no patterns: every row, the offline line included
    assert sorted(drawn[0]["maze2d-large-hard"]) == ["active", "finetune", "offline", "rnd"]
    with pytest.raises(ValueError, match=r"'restricted'.*labels: active, finetune, offline, rnd"):
        build.build_report(tmp_path, curve_labels=("restricted",))


def test_episode_table_shows_the_fields_a_task_records(tmp_path):
    task = "go1-hard"
    for seed, (fell, distance) in enumerate([(0.25, 3.0), (0.75, 1.0)]):
        d = write_run(tmp_path, task, "active", seed, [10.0, 20.0], learner="bppo")
        lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
        lines[-1].update(eval_fell=fell, eval_distance=distance)
        (d / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    write_run(tmp_path, task, "finetune", 0, [10.0, 15.0], learner="bppo")  # recorded none: no row
    by_label = group_runs(find_runs(tmp_path))[task]
    table = episode_table(by_label)
    assert "distance from the spawn (m)" in table and "fell (% of episodes)" in table
    rows = [line for line in table.splitlines() if line.startswith("| bppo-")]
    assert rows == ["| bppo-active | 2 | 2.0 ± 1.0 | 50.0 ± 25.0 |"]  # columns sorted: distance, fell
    assert episode_table({"bppo-finetune": by_label["bppo-finetune"]}) == ""
    assert "how the last evaluation's episodes ended" in build_report(tmp_path).read_text()


def test_the_paper_column_names_the_papers_learner_for_each_task():
    from activerl.report.paper_numbers import paper_value

    assert paper_value("maze2d-large-easy", "active") == 197.3  # TD3+BC: the unprefixed labels
    assert paper_value("maze2d-large-easy", "iql-active") is None  # the paper ran no IQL there
    assert paper_value("antmaze-umaze-30", "iql-finetune") == 86.1  # antmaze: IQL
    assert paper_value("antmaze-umaze-30", "finetune") is None
    assert paper_value("antmaze-large-diverse-30", "bc-offline") == 0.0
