"""The compact run record (summary.npz): its columns, positions and grids read back as written, a
resumed epoch replaces its predecessor, a bad file is named, and a tiny run's committed files alone
(a clean clone) hold what `activerl report` and the analysis scripts read."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from activerl.experiment.run_dir import (
    GRID_EPOCHS,
    GRID_LEVELS,
    MAX_POSITIONS,
    POSITION_QUANTUM,
    RunDir,
    decode_positions,
    encode_positions,
    run_path_for,
)
from tests.test_run_record_budget import RUN_BUDGET_BYTES

REPO = Path(__file__).parents[2]
COMMITTED = ("config.json", "metrics.jsonl", "machine.jsonl", "summary.npz")


def _record(ret, length, **kw):
    return {"episode_return": ret, "length": length, "stop_reason": "known", "threshold": 2.5,
            "candidates_max_uncertainty": 9.0, "candidates_median_uncertainty": 4.0, **kw}


def _walk(rng, lengths):
    """Positions of trajectories of these lengths (small steps, as a ball moves), and their starts."""
    steps = rng.uniform(-0.05, 0.05, (sum(lengths), 2))
    starts = np.zeros(sum(lengths), bool)
    starts[np.cumsum([0, *lengths[:-1]])] = True
    steps[starts] = rng.uniform(-3, 3, (len(lengths), 2))  # each trajectory starts somewhere new
    xy = np.cumsum(steps, axis=0).astype(np.float32)
    return xy, starts


# --- Columns ---


def test_trajectory_columns_read_back_with_none_as_nan_and_travel_where_there_was_some(tmp_path):
    run = RunDir(tmp_path)
    run.record_trajectories(1, [_record(3.0, 40), _record(0.0, 60, candidates_max_uncertainty=None,
                                                         candidates_median_uncertainty=None,
                                                         stop_reason="horizon")])
    run.record_trajectories(2, [_record(1.5, 100, travel_target=[1.0, 2.0, 0.0, 0.0], travel_reached=True,
                                        travel_steps=30), _record(0.0, 0, travel_reached=None)])
    t = run.load_trajectories()
    assert list(t["epoch"]) == [1, 1, 2, 2] and list(t["length"]) == [40, 60, 100, 0]
    assert list(t["episode_return"]) == [3.0, 0.0, 1.5, 0.0] and t["episode_return"].dtype == np.float64
    assert list(t["stop_reason"]) == ["known", "horizon", "known", "known"]
    assert np.isnan(t["candidates_max_uncertainty"][1]) and t["candidates_max_uncertainty"][0] == 9.0
    assert list(t["travel_reached"]) == [-1, -1, 1, -1] and list(t["travel_steps"]) == [0, 0, 30, 0]
    # epoch 1 travelled nowhere: its rows are NaN beside epoch 2's target
    assert np.isnan(t["travel_target"][[0, 1, 3]]).all() and list(t["travel_target"][2]) == [1, 2, 0, 0]
    assert "travel_target" not in run.load_trajectories(1) and "start_observation" not in t
    with pytest.raises(FileNotFoundError, match="epoch 3"):
        run.load_trajectories(3)


def test_a_record_without_what_the_report_needs_is_refused(tmp_path):
    with pytest.raises(ValueError, match="`episode_return`"):
        RunDir(tmp_path).record_trajectories(1, [{"length": 5}])


def test_a_resumed_epoch_replaces_the_one_before_and_truncation_drops_later_ones(tmp_path):
    run = RunDir(tmp_path)
    run.write_metrics([{"epoch": e} for e in range(4)])
    for epoch in (1, 3):  # both in GRID_EPOCHS
        run.record_trajectories(epoch, [_record(float(epoch), 10)])
        run.save_uncertainty_grid(epoch, np.full((2, 2), float(epoch)), 8)
    run.truncate_metrics(1)  # a resume from epoch 1's checkpoint
    assert list(run.load_trajectories()["epoch"]) == [1] and run.load_uncertainty_grid(3) is None
    assert run.load_uncertainty_grid(1)[0] == pytest.approx(np.ones((2, 2)))
    run.record_trajectories(1, [_record(7.0, 10), _record(8.0, 20)])
    assert list(run.load_trajectories()["episode_return"]) == [7.0, 8.0]


def test_a_damaged_or_foreign_summary_is_named(tmp_path):
    run = RunDir(tmp_path)
    run.record_trajectories(1, [_record(1.0, 5)])
    data = bytearray(run.summary_path.read_bytes())
    data[len(data) // 2:] = bytes(len(data) - len(data) // 2)
    run.summary_path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="summary.npz is not a readable run summary"):
        run.load_trajectories()
    np.savez(run.summary_path, format=np.int32(99))
    with pytest.raises(ValueError, match="field `format` is 99"):
        run.load_trajectories()


# --- Positions ---


def test_positions_keep_every_start_exactly_and_every_kth_step_near_where_it_was():
    rng = np.random.default_rng(0)
    lengths = [700, 5, 1, 1300, 994]  # 3000 steps
    xy, starts = _walk(rng, lengths)
    start_obs = np.concatenate([xy[starts], rng.normal(size=(len(lengths), 2))], axis=1).astype(np.float32)
    p = decode_positions(encode_positions(xy, starts, start_obs, source="test"))
    k = -(-len(xy) // MAX_POSITIONS)
    assert k > 1 and p.steps == len(xy)
    offset = np.concatenate([np.arange(n) for n in lengths])
    kept = offset % k == 0
    assert np.array_equal(p.starts, starts[kept]) and len(p.xy) == sum(-(-n // k) for n in lengths)
    assert np.array_equal(p.xy[p.starts], start_obs[:, :2])  # exact
    assert np.abs(p.xy - xy[kept]).max() <= POSITION_QUANTUM / 2 + 1e-6  # no drift along a trajectory


def test_positions_that_jump_further_than_a_byte_still_read_back():
    xy = np.array([[0.0, 0.0], [100.0, -50.0], [-600.0, 3.0]], np.float32)
    starts = np.array([True, False, False])
    encoded = encode_positions(xy, starts, xy[:1], source="test")
    assert encoded["delta"].dtype == np.int32  # 700 maze units in quanta of 1/64 exceed int16
    assert np.abs(decode_positions(encoded).xy - xy).max() <= POSITION_QUANTUM / 2


def test_positions_name_what_does_not_line_up():
    xy, starts = _walk(np.random.default_rng(1), [10, 10])
    with pytest.raises(ValueError, match="2 trajectory starts but 1 start observations"):
        encode_positions(xy, starts, xy[:1], source="run epoch 3")
    with pytest.raises(ValueError, match="run epoch 3: the start observations are not at"):
        encode_positions(xy, starts, xy[starts] + 1.0, source="run epoch 3")
    with pytest.raises(ValueError, match="True at index 0"):
        encode_positions(xy, ~starts, xy[starts], source="run epoch 3")


# --- Grids ---


def test_a_grid_keeps_its_walls_and_its_logarithm_within_half_a_level(tmp_path):
    rng = np.random.default_rng(2)
    grid = np.exp(rng.uniform(-8, 6, (72, 96)))
    grid[:, :8] = np.nan  # a wall
    grid[0, 10] = 0.0  # below any log scale: kept as the smallest value
    run = RunDir(tmp_path)
    run.save_uncertainty_grid(GRID_EPOCHS[1], grid, 8)
    run.save_uncertainty_grid(2, grid, 8)  # not an epoch the figures draw: not kept
    got, resolution = run.load_uncertainty_grid(GRID_EPOCHS[1])
    assert resolution == 8 and run.load_uncertainty_grid(2) is None
    assert np.array_equal(np.isnan(got), np.isnan(grid))
    positive = grid[np.isfinite(grid) & (grid > 0)]
    half_level = np.log(positive.max() / positive.min()) / (GRID_LEVELS - 1) / 2
    free = np.isfinite(grid)
    error = np.abs(np.log(got[free]) - np.log(np.maximum(grid[free], positive.min())))
    assert error.max() <= half_level + 1e-5
    with pytest.raises(ValueError, match="resolution 8, actually: 4"):
        run.save_uncertainty_grid(GRID_EPOCHS[0], grid, 4)


# --- Candidate uncertainties ---


def test_candidate_uncertainties_read_back_per_epoch_and_go_with_a_truncation(tmp_path):
    run = RunDir(tmp_path)
    run.write_metrics([{"epoch": e} for e in range(3)])
    u = np.random.default_rng(3).exponential(size=(3, 64)).astype(np.float32)
    for epoch in range(3):
        run.save_candidate_uncertainty(epoch, u[epoch])
    assert all(np.array_equal(run.load_candidate_uncertainty(e), u[e]) for e in range(3))
    assert run.load_candidate_uncertainty(3) is None
    assert RunDir(tmp_path / "none").load_candidate_uncertainty(0) is None
    run.save_candidate_uncertainty(1, u[0])  # a resumed epoch replaces what it had
    run.truncate_metrics(1)
    assert np.array_equal(run.load_candidate_uncertainty(1), u[0])
    assert run.load_candidate_uncertainty(2) is None
    with pytest.raises(ValueError, match="Expect 64 candidate uncertainties at every epoch .* 10 at"):
        run.save_candidate_uncertainty(2, u[2, :10])
    with pytest.raises(ValueError, match="epoch 2: expect 1 to 256 candidate uncertainties"):
        run.save_candidate_uncertainty(2, np.zeros(300))


# --- A tiny run, as a clean clone holds it ---


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from activerl.experiment.loop import run_experiment
    from tests.experiment.test_loop import tiny_config

    root = tmp_path_factory.mktemp("made")
    cfg = tiny_config()
    run_experiment(cfg, root)
    made = RunDir(run_path_for(root, cfg))
    clone_root = tmp_path_factory.mktemp("clone")
    clone = RunDir(run_path_for(clone_root, cfg))
    clone.root.mkdir(parents=True)
    for name in COMMITTED:
        shutil.copy(made.root / name, clone.root / name)
    return cfg, made, clone, clone_root


def test_a_tiny_runs_committed_files_are_four_and_fit_the_budget(tiny_run):
    cfg, made, clone, _ = tiny_run
    assert sum((clone.root / name).stat().st_size for name in COMMITTED) <= RUN_BUDGET_BYTES
    others = sorted(p.relative_to(made.root).parts[0] for p in made.root.iterdir() if p.name not in COMMITTED)
    assert others == [".lock", "checkpoint", "collected"]  # .lock: the run's writer lock
    try:  # and git ignores the rest, wherever a run lies under benchmarks/runs/
        rel = Path("benchmarks/runs/maze2d") / made.root.relative_to(made.root.parents[2])
        paths = [str(rel / "collected" / "epoch_001.npz"), str(rel / "checkpoint" / "LATEST"),
                 str(rel / ".lock"), *(str(rel / name) for name in COMMITTED)]
        ignored = subprocess.run(["git", "check-ignore", "--no-index", *paths], cwd=REPO,
                                 capture_output=True, text=True).stdout.split()
    except OSError:
        pytest.skip("no git to check .gitignore with")
    assert ignored == paths[:3]


def test_a_tiny_runs_summary_holds_its_collection(tiny_run):
    cfg, made, clone, _ = tiny_run
    t = clone.load_trajectories()
    for epoch in range(1, cfg.epochs + 1):
        full = made.load_collected(epoch)
        records = _json(made, epoch)
        mine = t["epoch"] == epoch
        assert t["length"][mine].sum() == cfg.steps_per_epoch == len(full)
        assert list(t["episode_return"][mine]) == [r["episode_return"] for r in records]
        assert list(t["stop_reason"][mine]) == [r["stop_reason"] for r in records]
        starts = full.episode_starts()
        assert np.array_equal(t["start_observation"][mine], full.observations[starts])
        p = clone.load_positions(epoch)
        assert p.steps == len(full) and p.starts.sum() == len(starts) == mine.sum()
        assert np.array_equal(p.xy[p.starts], full.observations[starts, :2])
    assert clone.load_candidate_uncertainty(0) is None  # a maze's rho-hat is its dataset: not scored whole
    kept = [e for e in range(cfg.epochs + 1) if e in GRID_EPOCHS]
    assert all(clone.load_uncertainty_grid(e) is not None for e in kept)
    assert all(clone.load_uncertainty_grid(e) is None for e in range(cfg.epochs + 1) if e not in kept)


def test_the_report_rebuilds_a_tiny_run_from_its_committed_files(tiny_run):
    from activerl.report.build import build_report

    cfg, _, _, clone_root = tiny_run
    report = build_report(clone_root, clone_root / "report", evolution_epochs=(1, 2),
                          evolution_variants=("",)).read_text()
    assert f"### {cfg.task}: what the collected data held" in report
    assert "### Dataset evolution" in report
    assert (clone_root / "report" / f"evolution-{cfg.task}-active.png").is_file()


def _json(run: RunDir, epoch: int) -> list[dict]:
    import json

    return json.loads((run.collected_dir / f"epoch_{epoch:03d}.json").read_text())["trajectories"]
