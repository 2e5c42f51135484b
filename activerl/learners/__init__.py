"""Offline RL learners in JAX, one file each; importing this package registers them."""

from activerl.learners.protocol import LearnerDef, get_learner, learner_names, register

__all__ = ["LearnerDef", "get_learner", "learner_names", "register"]
