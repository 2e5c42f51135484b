import pytest

from activerl.experiment.run_dir import RunDir
from tests.benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def known():
    return load_benchmark("maze2d_known_region")


def _epoch(tmp_path, epoch, trajectories):
    records = [{"episode_return": 0.0, "length": 5, **t} for t in trajectories]
    RunDir(tmp_path).record_trajectories(epoch, records)


def test_candidate_ratios_are_per_epoch_medians_over_trajectories(known, tmp_path):
    t = lambda med, top, thr: {"candidates_median_uncertainty": med, "candidates_max_uncertainty": top,  # noqa: E731
                               "threshold": thr}
    _epoch(tmp_path, 1, [t(30.0, 60.0, 2.0), t(20.0, 80.0, 2.0), t(40.0, 100.0, 2.0)])
    _epoch(tmp_path, 2, [t(2.0, 4.0, 2.0), t(1.0, 2.0, 2.0), t(None, None, 2.0)])
    _epoch(tmp_path, 3, [t(None, None, 2.0)])  # every start from rho: no row
    rows = known.candidate_ratios(tmp_path)
    assert rows == [(1, 15.0, 40.0, 3), (2, 0.75, 1.5, 2)]


def test_candidate_ratios_refuse_a_run_that_started_from_rho(known, tmp_path):
    _epoch(tmp_path, 1, [{"candidates_median_uncertainty": None, "candidates_max_uncertainty": None,
                          "threshold": 1.0}])
    with pytest.raises(ValueError, match="summary.npz"):
        known.candidate_ratios(tmp_path)
