import pytest

from activerl.learners import get_learner, learner_names

from .contract import check_learner


def test_registry_has_the_papers_learners():
    assert set(learner_names()) >= {"bc", "bppo", "cql", "iql", "sac", "td3bc"}
    with pytest.raises(ValueError, match="unknown learner 'td3_bc'; known: bc, bppo, cql, iql"):
        get_learner("td3_bc")


@pytest.mark.parametrize("name", learner_names())
def test_learner_contract(name, tmp_path):
    check_learner(name, tmp_path)
