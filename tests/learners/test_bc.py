import jax
import numpy as np
import pytest

from activerl.learners import get_learner

from .contract import N_STEPS, make_dataset, make_problem, tiny_config

CONSTANT = np.array([1.5, -0.2], np.float32)  # inside the contract's bounds [-0.5, 2.0]


@pytest.mark.parametrize("stochastic", [False, True])
def test_bc_on_a_constant_action_dataset_returns_that_action(stochastic):
    bc = get_learner("bc")
    t = make_dataset(constant_action=CONSTANT)
    spec, buffer = make_problem(t)
    state = bc.init(jax.random.PRNGKey(0), spec, tiny_config("bc", stochastic=stochastic))
    key = jax.random.PRNGKey(1)
    for _ in range(400):  # 1,200 updates, reusing the contract's compiled train
        key, k = jax.random.split(key)
        state, _ = bc.train(state, buffer, N_STEPS, k)
    actions = np.asarray(bc.act(state, t.observations[:8]))
    np.testing.assert_allclose(actions, np.broadcast_to(CONSTANT, actions.shape), atol=0.05)
