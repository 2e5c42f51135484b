"""A model's state uncertainty over a maze, as a grid of pixels at zero velocity.

The computation only: the experiment loop saves one grid per epoch for the dataset-evolution
figure, and `activerl.report.uncertainty_map` draws one. `score_states` is the chunked scoring
both use, also for any other states.
"""

from __future__ import annotations

import numpy as np

from activerl.tasks.maze_layouts import MazeLayout
from activerl.uncertainty.protocol import UncertaintyDef, score_in_chunks

SCORE_CHUNK = 4096  # states per scoring call; every call has this shape, so it compiles once


def uncertainty_grid(layout: MazeLayout, model_def: UncertaintyDef, state, resolution: int = 16
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State uncertainty at the centres of `resolution` x `resolution` pixels per maze cell,
    at zero velocity. Returns (X, Y, U), each [nrows * resolution, ncols * resolution], in
    PointMaze coordinates; U is NaN on wall cells. The model must take maze2d observations
    [x, y, vx, vy]."""
    if resolution <= 0:
        raise ValueError(f"Expect `resolution` to be positive, actually: {resolution}")
    if state.spec.obs_dim != 4:
        raise ValueError(f"an uncertainty map needs maze2d observations [x, y, vx, vy]; the model takes "
                         f"obs_dim = {state.spec.obs_dim}")
    xmin, xmax, ymin, ymax = layout.extent
    nrows, ncols = layout.shape
    xs = xmin + (np.arange(ncols * resolution) + 0.5) / resolution
    ys = ymin + (np.arange(nrows * resolution) + 0.5) / resolution
    gx, gy = np.meshgrid(xs, ys)  # [ny, nx]
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    obs = np.concatenate([pts, np.zeros_like(pts)], axis=-1)  # [N, 4]
    u = score_states(model_def, state, obs).astype(np.float64)
    u[layout.in_wall(pts)] = np.nan
    return gx, gy, u.reshape(gx.shape)


def score_states(model_def: UncertaintyDef, state, observations: np.ndarray) -> np.ndarray:
    """State uncertainty of observations [N, obs_dim] -> [N], scored in zero-padded chunks of
    SCORE_CHUNK states (one compiled shape, whatever N)."""
    return score_in_chunks(model_def.state_uncertainty, state, observations, SCORE_CHUNK, pad=True)
