"""The epsilon x beta heat map: cells come from each active run's own exploration settings, other
methods and runs without a score are left out, and a task gets a map only over two x two values."""

from __future__ import annotations

from pathlib import Path

from activerl.report.exploration_grid import (
    exploration_cells,
    exploration_heatmap_figure,
    exploration_table,
    spans_a_grid,
)
from activerl.report.runs import RunRecord


def _run(method: str, eps: float, beta: float, seed: int, final: float | None) -> RunRecord:
    config = {"agent": {"epsilon": eps, "noise_scale": beta}, "variant": f"e{eps}-b{beta}"}
    return RunRecord(Path(f"/runs/{method}/{eps}/{beta}/{seed}"), "maze2d-medium-easy", "td3bc", method, seed,
                     config, ({"env_steps": 0, "score_mean": 0.0}, {"env_steps": 5000, "score_mean": final}))


def _grid() -> dict:
    runs = [_run("active", e, b, s, 10 * e + b + s) for e in (0.1, 0.5) for b in (0.1, 0.3) for s in (0, 1)]
    runs += [_run("finetune", 0.5, 0.3, 0, 99.0), _run("active", 0.25, 0.3, 0, None)]
    by_label: dict = {}
    for r in runs:
        by_label.setdefault(f"{r.method}+{r.config['variant']}", []).append(r)
    return by_label


def test_cells_hold_each_active_runs_final_score_under_its_own_settings():
    cells = exploration_cells(_grid())
    assert set(cells) == {(0.1, 0.1), (0.1, 0.3), (0.5, 0.1), (0.5, 0.3)}  # finetune and the unscored run out
    assert sorted(cells[(0.5, 0.3)]) == [5.3, 6.3]
    assert spans_a_grid(cells)
    assert not spans_a_grid({k: v for k, v in cells.items() if k[0] == 0.1})  # one epsilon: a line
    table = exploration_table(cells)
    assert "| 0.5 | 5.6 ± 0.5 (2) | 5.8 ± 0.5 (2) |" in table


def test_the_heat_map_is_drawn(tmp_path):
    path = tmp_path / "grid.png"
    exploration_heatmap_figure({"maze2d-medium-easy": exploration_cells(_grid())}, path, "score")
    assert path.stat().st_size > 5_000
