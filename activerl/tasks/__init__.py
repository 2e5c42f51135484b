"""Tasks: named environments with their offline data, rho-hat and reference returns.

Each family keeps its own dataset generator and expert here (`maze_generator`, `maze_expert`,
`locomotion_generator`, `behavior_policy`). `get_task`, `task_names` and `normalized_score` are
imported lazily, so that a light module (`activerl.tasks.maze_layouts`, which the report's plots
use) does not load every family's simulator.
"""

__all__ = ["get_task", "normalized_score", "task_names"]


def __getattr__(name):
    if name in ("get_task", "task_names"):
        from activerl.tasks import registry

        return getattr(registry, name)
    if name == "normalized_score":
        from activerl.tasks.scores import normalized_score

        return normalized_score
    raise AttributeError(f"module 'activerl.tasks' has no attribute {name!r}")
