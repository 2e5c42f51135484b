"""The benchmark tables' grid files make the committed runs: every committed run directory under a
grid's `runs_dir` is a trial of the grid, and its config.json equals the trial's config."""

import json
import tomllib
from pathlib import Path

import pytest

from activerl.experiment.config import ExperimentConfig
from activerl.experiment.grid import parse_grid
from activerl.experiment.run_dir import run_path_for

REPO = Path(__file__).resolve().parents[2]


def differing_fields(a: ExperimentConfig, b: ExperimentConfig) -> dict:
    fa, fb = a.flat_dict(), b.flat_dict()
    return {k: (fa.get(k), fb.get(k)) for k in sorted(fa.keys() | fb.keys()) if fa.get(k) != fb.get(k)}


@pytest.mark.parametrize("name, min_runs", [("maze2d", 180), ("locomotion", 100)])
def test_grid_makes_the_committed_runs(name, min_runs):
    path = REPO / "benchmarks" / "grids" / f"{name}.toml"
    doc = tomllib.loads(path.read_text())
    runs_dir = REPO / doc["runs_dir"]
    committed = sorted(runs_dir.glob("*/*/seed*/config.json"))
    # the tables' scripts take --seeds: make the grid under every seed a committed run has
    seeds = sorted({int(p.parent.name.removeprefix("seed")) for p in committed})
    grid = parse_grid({**doc, "seeds": seeds}, str(path))
    made = {run_path_for(runs_dir, t.config) / "config.json": t.config for t in grid.trials}

    matched, mismatched = 0, {}
    for config_path in committed:
        if config_path not in made:
            continue
        source = str(config_path.relative_to(REPO))
        ran = ExperimentConfig.from_dict(json.loads(config_path.read_text()), source=source)
        if ran == made[config_path]:
            matched += 1
        else:
            mismatched[source] = differing_fields(ran, made[config_path])
    not_made = [str(p.parent.relative_to(REPO)) for p in committed if p not in made]
    assert not mismatched, f"{path.name}: committed configs (ran, grid) that differ: {mismatched}"
    assert not not_made, f"{path.name}: committed runs the grid does not make: {not_made}"
    assert matched >= min_runs, f"{path.name}: only {matched} committed runs matched"
