"""activerl: active offline reinforcement learning.

Given an offline dataset and a small budget of environment steps, decide where to start new
trajectories, how to explore and when to stop, then improve the offline policy on the
augmented data (Dukkipati et al., "Active Reinforcement Learning Strategies for Offline
Policy Improvement").
"""

__version__ = "0.1.0"

# Registers every task's environment with Gymnasium (`gym.make("activerl/maze2d-large-hard-v0")`),
# as `import gymnasium_robotics` does for its own; it loads no simulator (activerl/tasks/registry.py).
import activerl.tasks  # noqa: E402, F401
