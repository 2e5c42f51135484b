"""Offline RL learners in JAX, one file each; importing this package registers them.

    from activerl.learners import get_learner
    td3bc = get_learner("td3bc")
    state = td3bc.init(key, spec, td3bc.config_cls())
    state, metrics = td3bc.train(state, buffer.arrays(), 1000, key)
"""

from activerl.learners import bc, bppo, cql, iql, sac, td3bc  # noqa: F401  (registers)
from activerl.learners.protocol import LearnerDef, get_learner, learner_names, register

__all__ = ["LearnerDef", "get_learner", "learner_names", "register"]
