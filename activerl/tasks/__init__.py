"""Tasks: named environments with their offline data, rho-hat and reference returns.

Each family keeps its own dataset generator and expert here (`maze_generator`, `maze_expert`,
`locomotion_generator`, `behavior_policy`). Importing this package registers every task's
environment with Gymnasium as `activerl/<task>-v0`, its spec naming the task's Minari dataset
(see `activerl.tasks.registry`). The registry loads no family's simulator, so a light module
(`activerl.tasks.maze_layouts`, which the report's plots use) stays light; `normalized_score` is
imported lazily for the same reason (its module loads `Task` and the data layer).
"""

from activerl.tasks.registry import get_task, gym_id, task_names

__all__ = ["get_task", "gym_id", "normalized_score", "task_names"]


def __getattr__(name):
    if name == "normalized_score":
        from activerl.tasks.scores import normalized_score

        return normalized_score
    raise AttributeError(f"module 'activerl.tasks' has no attribute {name!r}")
