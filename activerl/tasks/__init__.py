"""Tasks: named environments with their offline data, rho-hat and reference returns.

`get_task`, `task_names` and `normalized_score` are imported lazily: the dataset generators
import `activerl.tasks.maze_layouts`, and an eager registry import here would be circular.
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
