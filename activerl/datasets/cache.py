"""Where generated datasets live.

`ACTIVERL_DATA_DIR` (default `~/.cache/activerl`) is the cache root. Minari datasets are stored
under `<root>/minari`, laid out as Minari expects, so any Minari client can read them with
`MINARI_DATASETS_PATH=<root>/minari` and `minari.load_dataset("activerl/maze2d-large-hard-v0")`.
"""

from __future__ import annotations

import os
from pathlib import Path

DATA_DIR_ENV = "ACTIVERL_DATA_DIR"
DEFAULT_DATA_DIR = Path("~/.cache/activerl")


def data_dir() -> Path:
    """The cache root, from `ACTIVERL_DATA_DIR` if set."""
    raw = os.environ.get(DATA_DIR_ENV)
    if raw is not None and not raw.strip():
        raise ValueError(f"`{DATA_DIR_ENV}` is set but empty; unset it or give a directory")
    return Path(raw).expanduser() if raw else DEFAULT_DATA_DIR.expanduser()


def minari_root(root: Path | None = None) -> Path:
    """The directory to use as `MINARI_DATASETS_PATH`."""
    return (data_dir() if root is None else Path(root)) / "minari"
