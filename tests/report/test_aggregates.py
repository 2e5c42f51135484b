"""The report's aggregates: rliable's numbers where it imports, our fallback's (rliable's definitions)
where it does not, and the report sections built from them."""

import sys

import numpy as np
import pytest

from activerl.report import aggregates
from activerl.report.build import build_report
from activerl.report.stats import iqm, iqm_with_ci
from tests.report.test_report import write_run

REPS = 200  # resamples where intervals are compared; the report's default is aggregates.REPS


@pytest.fixture
def fast(monkeypatch):
    monkeypatch.setattr(aggregates, "REPS", REPS)


@pytest.fixture
def faster(monkeypatch):
    """For whole reports, whose intervals are only looked at for their shape."""
    monkeypatch.setattr(aggregates, "REPS", 50)


@pytest.fixture
def rliable(fast):
    """rliable's (library, metrics); the test is skipped where it does not import."""
    modules = aggregates.rliable_modules()
    if modules is None:
        pytest.skip(f"rliable not usable: {aggregates._import_rliable()[1]}")
    return modules


@pytest.fixture
def without_rliable(fast, monkeypatch):
    """As if rliable were not installed."""
    aggregates._import_rliable.cache_clear()
    monkeypatch.setitem(sys.modules, "rliable", None)
    yield
    aggregates._import_rliable.cache_clear()  # before monkeypatch restores rliable: re-imported next time


@pytest.fixture
def no_score_figures(monkeypatch):
    """The learning-curve and bar figures are not under test here; drawing them takes seconds."""
    import activerl.report.build as build

    monkeypatch.setattr(build, "learning_curves_figure", lambda *args: None)
    monkeypatch.setattr(build, "bar_figure", lambda *args: None)


@pytest.fixture(params=["rliable", "fallback"])
def backend(request):
    return request.getfixturevalue("rliable" if request.param == "rliable" else "without_rliable")


def seeded(func):
    np.random.seed(aggregates.SEED)
    return func()


def columns(matrix):
    return list(matrix.T)


def test_fallback_iqm_is_rliables_definition():
    metrics = pytest.importorskip("rliable.metrics")  # needs only scipy, not arch
    rng = np.random.default_rng(0)
    for shape in [(1, 1), (2, 3), (3, 3), (5, 3), (4, 4), (7, 2), (10, 5)]:  # counts 1..50, most not 4k
        m = rng.normal(size=shape)
        assert iqm(m) == pytest.approx(metrics.aggregate_iqm(m), abs=1e-12), shape
    # whole values trimmed: of 6 values int(6 / 4) = 1 goes from each end
    assert iqm([0, 1, 2, 3, 4, 100]) == pytest.approx(2.5)


def test_fallback_interval_is_close_to_rliables(rliable):
    library, metrics = rliable
    m = np.array([[10.0, 52, 3], [14, 60, 8], [9, 41, 2], [20, 75, 5], [12, 50, 4]])  # [seeds, tasks]
    _, ours_lo, ours_hi = iqm_with_ci(columns(m), reps=4000)
    _, ci = seeded(lambda: library.get_interval_estimates(
        {"x": m}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=4000))
    theirs_lo, theirs_hi = ci["x"][:, 0]
    assert ours_lo == pytest.approx(theirs_lo, abs=1.0) and ours_hi == pytest.approx(theirs_hi, abs=1.0)
    assert ours_hi - ours_lo > 3.0  # a real interval, not two collapsed ones


def test_rliable_path_gives_rliables_numbers(rliable):
    library, metrics = rliable
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(5, 3)), rng.normal(size=(4, 3))
    point, ci = seeded(lambda: library.get_interval_estimates(
        {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=REPS))
    assert aggregates.iqm_estimate(columns(x)) == aggregates.Estimate(point["x"][0], *ci["x"][:, 0])
    point, ci = seeded(lambda: library.get_interval_estimates(
        {"x": [x, y]}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=REPS))
    assert aggregates.improvement_estimate(columns(x), columns(y)) == aggregates.Estimate(
        point["x"][0], *ci["x"][:, 0])
    taus = np.linspace(-2, 2, 21)
    profiles, cis = seeded(lambda: library.create_performance_profile({"x": x}, taus, reps=REPS))
    ours = aggregates.performance_profile(columns(x), taus)
    for got, want in zip(ours, (profiles["x"], *cis["x"]), strict=True):
        np.testing.assert_array_equal(got, want)


def test_different_seed_counts_keep_every_seed_and_agree_with_the_fallback(rliable):
    library, metrics = rliable
    rng = np.random.default_rng(2)
    ragged = [rng.normal(size=n) for n in (3, 5, 6)]
    point, ci = seeded(lambda: library.get_interval_estimates(
        {"x": ragged}, lambda *c: np.array([metrics.aggregate_iqm(np.concatenate(c))]), reps=REPS))
    got = aggregates.iqm_estimate(ragged)
    assert got == aggregates.Estimate(point["x"][0], *ci["x"][:, 0])
    assert got.value == pytest.approx(iqm(np.concatenate(ragged)))  # all 14 runs pooled
    poi = aggregates.improvement_estimate(ragged, [s + 0.3 for s in ragged])
    ours_lo, ours_hi = iqm_with_ci(ragged, reps=REPS)[1:]
    assert got.low == pytest.approx(ours_lo, abs=0.25) and got.high == pytest.approx(ours_hi, abs=0.25)
    assert poi.low < poi.value < 0.5 < poi.high


def test_probability_of_improvement_is_one_on_domination_and_one_half_on_identical_scores(backend):
    rng = np.random.default_rng(3)
    finetune = [rng.normal(size=4) for _ in range(3)]
    active = [s.max() + 1 + rng.random(4) for s in finetune]  # every run above every finetune run
    assert aggregates.improvement_estimate(active, finetune) == aggregates.Estimate(1.0, 1.0, 1.0)
    assert aggregates.improvement_estimate(finetune, active).value == 0.0
    same = aggregates.improvement_estimate(finetune, finetune)
    assert same.value == 0.5 and same.low < 0.5 < same.high


def test_estimates_are_reproducible_and_leave_numpys_generator_alone(backend):
    scores = [np.array([1.0, 5, 2, 8]), np.array([3.0, 3, 9, 4])]
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = aggregates.iqm_estimate(scores), aggregates.improvement_estimate(scores, scores[::-1])
    np.testing.assert_array_equal(np.random.get_state()[1], before)
    assert (aggregates.iqm_estimate(scores), aggregates.improvement_estimate(scores, scores[::-1])) == first


def make_family(root, seeds=3):
    """Two maze2d tasks: active above finetune on every seed, rnd between, an offline line."""
    for task in ("maze2d-large-hard", "maze2d-medium-easy"):
        for seed in range(seeds):
            write_run(root, task, "finetune", seed, [0, 5 + seed, 10 + seed])
            write_run(root, task, "rnd", seed, [0, 15 + seed, 20 + seed])
            write_run(root, task, "active", seed, [0, 30 + seed, 60 + seed])
        write_run(root, task, "offline", 0, [1.0])


@pytest.mark.parametrize("which", ["rliable", "fallback"])
def test_report_shows_each_familys_aggregates(tmp_path, request, which, no_score_figures):
    request.getfixturevalue("rliable" if which == "rliable" else "without_rliable")
    request.getfixturevalue("faster")
    make_family(tmp_path / "runs")
    write_run(tmp_path / "runs", "hopper-medium-30", "active", 0, [0, 50])  # a family of one task: none
    text = build_report(tmp_path / "runs", tmp_path / "a").read_text()
    assert ("rliable 1.2" in text) == (which == "rliable")
    assert ("activerl's own implementation" in text) == (which == "fallback")
    tasks = "maze2d-large-hard, maze2d-medium-easy"
    iqms = text.split(f"### IQM over the maze2d tasks (ours scale: {tasks})")[1].split("###")[0]
    row = next(line for line in iqms.splitlines() if line.startswith("| active |"))  # the final's table
    value, ci, n_tasks = (c.strip() for c in row.strip("|").split("|")[1:])
    low, high = (float(v) for v in ci.strip("[]").split(","))
    assert value == "61.0" and 60.0 <= low < 61.0 < high <= 62.0 and n_tasks == "2"  # finals 60, 61, 62
    poi = text.split("### Probability of improvement over the maze2d tasks (ours scale)")[1].split("###")[0]
    assert "| active | finetune | 1.00 | [1.00, 1.00] | 1.00 | [1.00, 1.00] | 2 |" in poi
    assert "![performance profile](performance-profile-maze2d-ours.png)" in text
    assert (tmp_path / "a" / "performance-profile-maze2d-ours.png").stat().st_size > 0
    assert "IQM over the locomotion tasks" not in text
    again = build_report(tmp_path / "runs", tmp_path / "b").read_text()
    assert again == text


def test_profile_draws_the_four_methods_present_and_follows_curve_labels(tmp_path, faster, monkeypatch,
                                                                         no_score_figures):
    import activerl.report.build as build

    make_family(tmp_path)
    drawn = []
    monkeypatch.setattr(build, "performance_profile_figure",
                        lambda profiles, taus, path, xlabel, title: drawn.append(list(profiles)))
    build.build_report(tmp_path)
    assert drawn == [["offline", "finetune", "rnd", "active"]] * 2  # both scales
    drawn.clear()
    build.build_report(tmp_path, curve_labels=("active", "fine*"))
    assert drawn == [["finetune", "active"]] * 2
