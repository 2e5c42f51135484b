"""Optional TensorBoard event files beside metrics.jsonl (which is always written).

Only needs `tensorboardX` (the `tensorboard` extra); every numeric metric of an epoch line
becomes a scalar indexed by the online environment steps used so far.
"""

from __future__ import annotations

from pathlib import Path


class TensorBoardLog:
    def __init__(self, log_dir: str | Path):
        try:
            from tensorboardX import SummaryWriter
        except ImportError as e:
            raise ImportError(
                "TensorBoard logging needs tensorboardX: pip install 'activerl[tensorboard]'"
            ) from e
        self._writer = SummaryWriter(str(log_dir))

    def log_epoch(self, line: dict) -> None:
        step = int(line["env_steps"])
        for key, value in _flatten(line).items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and key != "env_steps":
                self._writer.add_scalar(key, value, step)
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}/"))
        else:
            out[f"{prefix}{k}"] = v
    return out
