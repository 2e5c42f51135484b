"""The Go1 terrain env: layouts, height samples against ray casts, reset_to, termination, bad input."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from activerl.tasks.go1_env import OBS_DIM, SIM_DIM, STATE_SLICES, Go1TerrainEnv
from activerl.tasks.go1_terrain import BORDER, GRID, HORIZONTAL, LAYOUTS, make_terrain
from activerl.tasks.go1_trot import TrotPolicy

DOWN = np.array([0.0, 0.0, -1.0])
GROUND = np.array([1, 0, 0, 0, 0, 0], np.uint8)  # geom group 0: the terrain; the robot's are 2 and 3


@pytest.fixture(scope="module")
def medium():
    return Go1TerrainEnv("go1-medium")


@pytest.fixture(scope="module")
def hard():
    return Go1TerrainEnv("go1-hard")


def cells_of(env, kind):
    return [i * GRID + j for i in range(GRID) for j in range(GRID) if env.terrain.kinds[i, j] == kind]


def yawed(state, yaw):
    s = state.copy()
    s[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    return s


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_layout_cell_counts(name):
    terrain = make_terrain(name)
    kinds, counts = np.unique(terrain.kinds, return_counts=True)
    assert dict(zip(kinds.tolist(), counts.tolist(), strict=True)) == LAYOUTS[name]
    again = make_terrain(name)
    assert np.array_equal(terrain.kinds, again.kinds) and np.array_equal(terrain.heights, again.heights)


def test_up_is_a_pyramid_and_down_a_pit():
    terrain = make_terrain("go1-medium")
    for kind, sign in (("up", 1.0), ("down", -1.0)):
        i, j = np.argwhere(terrain.kinds == kind)[0]
        centre = terrain.cell_centres(np.array([i * GRID + j]))[0]
        # 9 steps of 0.05 + 0.18 * 0.5 m up to (down to) the platform; the cell's rim stays at 0
        assert terrain.sample(centre[:1], centre[1:])[0] == pytest.approx(sign * 1.26)
        assert terrain.sample(centre[:1] - 3.95, centre[1:])[0] == 0.0
    assert np.all(make_terrain("go1-easy").heights == 0.0)


def test_heights_match_ray_casts(hard):
    m, d = hard.model, hard.data
    mujoco.mj_forward(m, d)
    trunk = m.body("trunk").id
    geom = np.zeros(1, np.int32)

    def ray(x, y):
        return 5.0 - mujoco.mj_ray(m, d, np.array([x, y, 5.0]), DOWN, GROUND, 1, trunk, geom)

    heights = hard.terrain.heights
    rng = np.random.default_rng(0)
    # The heightfield's vertices are the grid's samples...
    ix, iy = rng.integers(0, heights.shape[0], (2, 100))
    at_vertices = [ray(HORIZONTAL * i - BORDER, HORIZONTAL * j - BORDER) for i, j in zip(ix, iy, strict=True)]
    np.testing.assert_allclose(at_vertices, heights[ix, iy], atol=1e-5)
    # ...and between them the lookup and the surface both lie within the square's four samples.
    points = rng.uniform(-1.0, GRID * 8.0 + 1.0, (500, 2))
    rays = np.array([ray(*p) for p in points])
    looked_up = hard.terrain.sample(points[:, 0], points[:, 1])
    i, j = np.floor((points + BORDER) / HORIZONTAL).astype(int).T
    corners = np.stack([heights[i, j], heights[i + 1, j], heights[i, j + 1], heights[i + 1, j + 1]])
    relief = corners.max(axis=0) - corners.min(axis=0)
    assert np.all(np.abs(rays - looked_up) <= relief + 1e-5)
    level = relief == 0
    assert level.mean() > 0.3
    np.testing.assert_allclose(rays[level], looked_up[level], atol=1e-5)


def test_observed_heights_turn_with_the_heading(hard):
    """The 187 observed heights, at a turned robot over stairs, against rays at the rotated points."""
    m, d = hard.model, hard.data
    cell = cells_of(hard, "up")[0]
    yaw = 0.5
    state = hard.place(yawed(hard.spawn_state(0), yaw), [cell], offsets=[[2.2, -1.3]])[0]
    obs = hard.observations(state)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    mujoco.mj_forward(m, d)
    px = np.repeat(np.arange(-8, 9) * 0.1, 11)
    py = np.tile(np.arange(-5, 6) * 0.1, 17)
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = state[0] + c * px - s * py, state[1] + s * px + c * py
    geom = np.zeros(1, np.int32)
    trunk = m.body("trunk").id
    rays = np.array([5.0 - mujoco.mj_ray(m, d, np.array([a, b, 5.0]), DOWN, GROUND, 1, trunk, geom)
                     for a, b in zip(x, y, strict=True)])
    expected = np.clip(state[2] - 0.5 - rays, -1, 1) * 5
    close = np.abs(obs[48:] - expected) < 0.05  # 1 cm of height
    assert close.mean() > 0.7  # the rest lie beside step edges (0.1 m ramps every 0.31 m)
    assert np.ptp(obs[48:]) > 1.0  # over stairs, not flat ground


def test_reset_to_is_exact(medium):
    env = medium
    env.reset(seed=3, options={"cell": cells_of(env, "obstacles")[0]})
    policy = TrotPolicy(env, noise=0.3, seed=1)
    states, actions, outputs = [], [], []
    for _ in range(40):
        states.append(env.sim_state())
        a = policy.act()
        actions.append(a)
        obs, r, term, trunc, _ = env.step(a)
        outputs.append((obs, r, term))
    k = 15
    other = Go1TerrainEnv("go1-medium")
    obs, _ = other.reset_to(states[k])
    np.testing.assert_array_equal(obs, outputs[k - 1][0])
    np.testing.assert_array_equal(other.sim_state(), states[k])
    for t in range(k, 40):
        obs, r, term, _, _ = other.step(actions[t])
        np.testing.assert_array_equal(obs, outputs[t][0])
        assert (r, term) == outputs[t][1:]
        if t + 1 < 40:
            np.testing.assert_array_equal(other.sim_state(), states[t + 1])
    # The batched observation is the same number too.
    np.testing.assert_array_equal(env.observations(np.stack(states[k:k + 3]))[0], outputs[k - 1][0])


def test_spawn_is_seeded_and_on_a_cell_centre(medium):
    a, _ = medium.reset(seed=7)
    s = medium.sim_state()
    b, _ = medium.reset(seed=7)
    np.testing.assert_array_equal(a, b)
    centres = medium.terrain.cell_centres(np.arange(GRID * GRID))
    assert np.min(np.abs(centres - s[:2]).sum(axis=1)) == 0.0
    assert s.shape == (SIM_DIM,) and not np.any(s[STATE_SLICES["qvel"]])


def test_place_moves_a_state_over_a_cell(medium):
    flat = medium.spawn_state(cells_of(medium, "flat")[0])
    flat[STATE_SLICES["qvel"]][:3] = [0.4, 0.1, 0.0]
    up, down = cells_of(medium, "up")[0], cells_of(medium, "down")[0]
    placed = medium.place(np.stack([flat, flat]), [up, down])
    np.testing.assert_allclose(placed[:, 2], flat[2] + np.array([1.26, -1.26]))
    np.testing.assert_array_equal(placed[:, 3:], np.stack([flat[3:], flat[3:]]))
    np.testing.assert_array_equal(placed[:, :2], medium.terrain.cell_centres(np.array([up, down])))
    obs = medium.observations(placed)
    # On the platforms the robot sees level ground at its own clearance, as on the flat cell.
    np.testing.assert_allclose(obs, np.stack([medium.observations(flat)] * 2), atol=1e-6)
    # Near the platform's edge the scan sees the steps down; the proprioceptive part is unchanged.
    edge = medium.place(flat, [up], offsets=[[1.5, 0.0]])[0]
    assert edge[2] == placed[0, 2]
    seen = medium.observations(edge)
    assert np.ptp(seen[48:]) > 1.0
    np.testing.assert_array_equal(seen[:48], obs[0, :48])
    np.testing.assert_array_equal(seen, medium.reset_to(edge)[0])


def test_standing_continues_and_trunk_contact_terminates(medium):
    env = medium
    env.reset(options={"cell": cells_of(env, "flat")[0]})
    for _ in range(50):
        _, r, term, trunc, _ = env.step(np.zeros(12))
        assert not term and not trunc and r >= 0
    lying = env.spawn_state(cells_of(env, "flat")[0])
    lying[2] = 0.05  # the trunk box's half height is 0.057: it rests on the ground
    lying[7:19] = env.model.key("down").qpos[7:]
    env.reset_to(lying)
    assert env.step(np.zeros(12))[2]


def test_leaving_the_heightfield_terminates(medium):
    state = medium.spawn_state(0)
    state[0] = -BORDER + 0.01  # at the field's edge, walking off it
    state[19] = -1.0
    medium.reset_to(state)
    assert medium.step(np.zeros(12))[2]


def test_truncates_at_the_horizon():
    env = Go1TerrainEnv("go1-easy", horizon=3)
    env.reset(seed=0)
    assert [env.step(np.zeros(12))[3] for _ in range(3)] == [False, False, True]


def test_trot_walks_on_flat_ground():
    env = Go1TerrainEnv("go1-easy")
    env.reset(seed=0)
    policy = TrotPolicy(env, speed=0.5)
    x0 = env.sim_state()[:2]
    for t in range(1000):
        _, _, term, trunc, _ = env.step(policy.act())
        assert not term, f"fell at step {t}"
    assert trunc
    dx, dy = env.sim_state()[:2] - x0
    assert 0.4 < dx / 20.0 < 0.6 and abs(dy) < 0.5


def test_bad_input(medium):
    with pytest.raises(ValueError, match="unknown Go1 terrain 'go1-extreme'"):
        Go1TerrainEnv("go1-extreme")
    with pytest.raises(ValueError, match=r"shape \(75,\).*got shape \(37,\)"):
        medium.reset_to(np.zeros(37))
    state = medium.spawn_state(0)
    state[20] = np.nan
    with pytest.raises(ValueError, match=r"finite, got nan at index 20 \(qvel\)"):
        medium.reset_to(state)
    state = medium.spawn_state(0)
    state[3] = 0.5
    with pytest.raises(ValueError, match="quaternion"):
        medium.reset_to(state)
    state = medium.spawn_state(0)
    state[19] = 1e11  # beyond MuJoCo's bound on velocities: it would reset its data silently
    medium.reset_to(state)
    with pytest.raises(RuntimeError, match="unstable at step 0 .*mjWARN_BADQVEL"):
        medium.step(np.zeros(12))
    medium.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        medium.step(np.full(12, np.nan))
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        medium.step(np.zeros(3))
    with pytest.raises(ValueError, match="cell must be an integer"):
        medium.reset(options={"cell": 49})
    with pytest.raises(ValueError, match="unknown reset options"):
        medium.reset(options={"start": 0})
    with pytest.raises(ValueError, match=r"sim_states.*\[N, 75\]"):
        medium.place(np.zeros((2, 74)), [0, 1])
    with pytest.raises(ValueError, match="cells must be integers"):
        medium.place(np.stack([medium.spawn_state(0)]), [49])
