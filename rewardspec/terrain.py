"""Terrain geometry as pure functions of an array module ``xp`` (numpy, jax.numpy or torch).

Every backend builds the same boxes and asks the same functions for heights and
levels, so ``base_height``, ``foot_height`` and ``terrain_level`` agree exactly.

``plane``: flat ground at z = 0, level 0 everywhere.

``pit_stairs``: centred on the env origin.  With ``r = max(|x|, |y|)`` (square
rings) and ``h = pit_size / 2``: the pit floor ``r < h`` is level 0 at z = 0;
level ``k`` (1..num_levels) is the ring ``h + (k-1) w <= r < h + k w`` (``w`` =
step_width) at z = ``k * step_height``.  Beyond the last ring the top level
continues as a platform :data:`PLATFORM_WIDTH` wide, so climbing out is level
``num_levels``.  Ring boundaries belong to the higher level (up to float rounding).
"""

from __future__ import annotations

from typing import NamedTuple

from rewardspec.spec import Terrain

TERRAIN_TYPES = ("plane", "pit_stairs")

PLATFORM_WIDTH = 30.0
"""m, width of the flat top platform around the last stair ring."""

SPAWN_TREAD_MARGIN = 0.35
"""Spawn points avoid this fraction of the tread at each edge (and of the pit floor's half-size)."""


class Box(NamedTuple):
    """One static terrain box: centre and half-sizes (m, world frame), and its stair level."""

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    level: int


def num_levels(terrain: Terrain) -> int:
    """Highest level index (0 on a plane)."""
    return int(terrain.num_levels) if terrain.type == "pit_stairs" else 0


def height_interval(terrain: Terrain) -> float:
    """Height between two successive levels (m): ``step_height``, 0 on a plane."""
    return float(terrain.step_height) if terrain.type == "pit_stairs" else 0.0


def level_at(xp, x, y, terrain: Terrain):
    """Stair level under world points ``(x, y)`` as floats (same shape as ``x``)."""
    if terrain.type != "pit_stairs":
        return x * 0.0
    r = xp.maximum(xp.abs(x), xp.abs(y))
    level = xp.floor((r - 0.5 * terrain.pit_size) / terrain.step_width + 1.0)
    return xp.clip(level, 0.0, float(terrain.num_levels))


def height_at(xp, x, y, terrain: Terrain):
    """Terrain surface height (m) under world points ``(x, y)``."""
    return level_at(xp, x, y, terrain) * height_interval(terrain)


def boxes(terrain: Terrain) -> list[Box]:
    """Static boxes of the terrain (none on a plane; the floor plane at z = 0 is always present).

    Each ring is four boxes standing on the floor (north/south span the full
    width, east/west fill between them), so risers are solid.
    """
    if terrain.type != "pit_stairs":
        return []
    out = []
    half, w = 0.5 * terrain.pit_size, terrain.step_width
    for k in range(1, int(terrain.num_levels) + 1):
        a = half + (k - 1) * w
        b = a + (w if k < terrain.num_levels else PLATFORM_WIDTH)
        z = 0.5 * k * terrain.step_height
        mid, depth = 0.5 * (a + b), 0.5 * (b - a)
        out += [
            Box((0.0, mid, z), (b, depth, z), k),
            Box((0.0, -mid, z), (b, depth, z), k),
            Box((mid, 0.0, z), (depth, a, z), k),
            Box((-mid, 0.0, z), (depth, a, z), k),
        ]
    return out


def spawn_xy(xp, level, u, v, terrain: Terrain):
    """Spawn points on the tread of stair ``level`` from uniform samples ``u, v`` in [0, 1).

    ``level``, ``u``, ``v`` are arrays of one shape (``level`` may be float or int).
    Level 0 (and a plane): a point in the central part of the pit floor,
    ``x, y`` in ``+-(1 - 2 * margin) * pit_size / 2``.  Level ``k``: ``u`` walks the
    square centre line of the ring, ``v`` moves across the tread away from its
    edges.  Returns ``(x, y)``.
    """
    m = SPAWN_TREAD_MARGIN
    half = 0.5 * terrain.pit_size if terrain.type == "pit_stairs" else 0.0
    x0 = (2.0 * u - 1.0) * (1.0 - 2.0 * m) * half
    y0 = (2.0 * v - 1.0) * (1.0 - 2.0 * m) * half
    if terrain.type != "pit_stairs":
        return x0, y0
    lvl = level * 1.0
    w = terrain.step_width
    s = half + (lvl - 1.0) * w + w * (m + (1.0 - 2.0 * m) * v)  # half-size of the square walked
    t = u * 4.0
    side = xp.floor(t)
    p = (2.0 * (t - side) - 1.0) * s  # position along the side
    x = xp.where(side < 0.5, s, xp.where(side < 1.5, -p, xp.where(side < 2.5, -s, p)))
    y = xp.where(side < 0.5, p, xp.where(side < 1.5, s, xp.where(side < 2.5, -p, -s)))
    ring = lvl > 0.5
    return xp.where(ring, x, x0), xp.where(ring, y, y0)
