"""Terrain geometry: levels and heights, the MuJoCo boxes, spawn points, numpy == torch == jax."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import torch

from rewardspec import limits
from rewardspec import terrain as T
from rewardspec.robot import a1
from rewardspec.spec import Terrain

PIT = Terrain("pit_stairs", num_levels=10, step_height=0.15, step_width=0.4, pit_size=2.0)


def test_levels_and_heights_at_known_points():
    x = np.array([0.0, 0.99, 1.0, 1.39, 1.41, 4.99, 5.0, 40.0, -1.2, 0.3])
    y = np.array([0.0, 0.5, 0.0, -1.0, 0.0, 0.0, 0.0, 3.0, 0.0, -2.3])
    want = np.array([0, 0, 1, 1, 2, 10, 10, 10, 1, 4])  # ring boundaries belong to the higher level
    np.testing.assert_array_equal(T.level_at(np, x, y, PIT), want)
    np.testing.assert_allclose(T.height_at(np, x, y, PIT), want * 0.15)
    assert T.height_interval(PIT) == 0.15 and T.num_levels(PIT) == 10
    plane = Terrain()
    assert not T.level_at(np, x, y, plane).any() and not T.height_at(np, x, y, plane).any()
    assert T.height_interval(plane) == 0.0 and T.num_levels(plane) == 0 and T.boxes(plane) == []


def test_numpy_torch_and_jax_agree():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-7, 7, (2, 1000)).astype(np.float32)
    u, v = rng.uniform(size=(2, 1000)).astype(np.float32)
    lv = rng.integers(0, 11, 1000).astype(np.float32)
    ref = [T.level_at(np, x, y, PIT), T.height_at(np, x, y, PIT), *T.spawn_xy(np, lv, u, v, PIT)]
    for xp, conv in ((torch, torch.from_numpy), (jnp, jnp.asarray)):
        got = [
            T.level_at(xp, conv(x), conv(y), PIT),
            T.height_at(xp, conv(x), conv(y), PIT),
            *T.spawn_xy(xp, conv(lv), conv(u), conv(v), PIT),
        ]
        for r, g in zip(ref, got, strict=True):
            assert str(g.dtype).endswith("float32")
            np.testing.assert_allclose(np.asarray(g), r, atol=1e-6)


def test_mujoco_boxes_have_the_surface_height_at():
    m = a1.build_model(None, PIT)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(1)
    geom = np.zeros(1, np.int32)
    for x, y in rng.uniform(-7, 7, (400, 2)):
        dist = mujoco.mj_ray(m, d, np.array([x, y, 5.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geom)
        assert 5.0 - dist == pytest.approx(float(T.height_at(np, x, y, PIT)), abs=1e-9), (x, y)
    assert len(T.boxes(PIT)) == 40 and {b.level for b in T.boxes(PIT)} == set(range(1, 11))


@pytest.mark.parametrize("terrain", [PIT, Terrain("pit_stairs", num_levels=3, step_width=0.3, pit_size=3.0)])
def test_spawn_points_lie_inside_the_requested_tread(terrain):
    rng = np.random.default_rng(2)
    n = 4000
    lv = rng.integers(0, terrain.num_levels + 1, n)
    x, y = T.spawn_xy(np, lv, rng.uniform(size=n), rng.uniform(size=n), terrain)
    np.testing.assert_array_equal(T.level_at(np, x, y, terrain), lv)
    r = np.maximum(np.abs(x), np.abs(y))
    half, w = terrain.pit_size / 2, terrain.step_width
    inner = np.where(lv > 0, half + (lv - 1) * w, 0.0)
    outer = np.where(lv > 0, inner + w, half)
    m = T.SPAWN_TREAD_MARGIN
    assert (r >= inner + np.where(lv > 0, m * w, 0.0) - 1e-9).all()
    assert (r <= outer - np.where(lv > 0, m * w, m * 2 * half) + 1e-9).all()
    for k in (1, terrain.num_levels):  # every side of a ring is used
        sel = lv == k
        assert (x[sel] > 0).any() and (x[sel] < 0).any() and (y[sel] > 0).any() and (y[sel] < 0).any()


@pytest.mark.parametrize(
    "terrain, message",
    [
        (Terrain("stairs"), "terrain.type must be one of"),
        (Terrain("pit_stairs", step_height=0.0), "terrain.step_height must be > 0"),
        (Terrain("pit_stairs", num_levels=0), "terrain.num_levels must be an integer >= 1"),
        (Terrain("pit_stairs", max_init_level=11), "terrain.max_init_level must be in"),
        (Terrain(friction=-1.0), "terrain.friction must be > 0"),
    ],
)
def test_bad_terrain_is_a_one_line_error(terrain, message):
    with pytest.raises(ValueError, match=message):
        limits.check(terrain=terrain)
