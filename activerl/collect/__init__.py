"""The active agent mu = (I, pi, beta) and the budget-exact Collector."""

from activerl.collect.agent import ActiveAgent
from activerl.collect.collector import Collector, TrajectoryRecord
from activerl.collect.config import AgentConfig

__all__ = ["ActiveAgent", "AgentConfig", "Collector", "TrajectoryRecord"]
