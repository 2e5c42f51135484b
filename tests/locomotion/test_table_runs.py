import pytest

from tests.benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def table():
    return load_benchmark("locomotion_table")


@pytest.mark.parametrize("variant, learner, method, expected", [
    ("ln", "bc", "offline", ""),            # BC has no critic: the protocol's run serves the row
    ("ln", "td3bc", "offline", "ln"),       # LayerNorm changes the offline TD3+BC phase
    ("ln", "td3bc", "active", "ln"),
    ("alpha1", "td3bc", "offline", ""),     # a fine-tuning-only variant leaves Offline alone
    ("alpha1", "td3bc", "finetune", "alpha1"),
    ("", "td3bc", "rnd", ""),
    ("ln-noterm", "td3bc", "active", "ln-noterm"),  # only the active column stops differently
    ("ln-noterm", "td3bc", "finetune", "ln"),       # the rest of its row is the `ln` row
    ("ln-noterm", "td3bc", "offline", "ln"),
    ("ln-noterm", "bc", "offline", ""),
    ("ln-recent0", "td3bc", "active", "ln-recent0"),  # the active column refits on uniform batches
    ("ln-recent0", "td3bc", "rnd", "ln"),
])
def test_a_variant_runs_only_the_columns_it_changes(table, variant, learner, method, expected):
    assert table.run_variant(variant, learner, method) == expected
