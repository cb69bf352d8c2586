"""Spawn placement of the A1 on the terrain, for any array module ``xp`` (numpy, torch, jax.numpy).

:func:`spawn_pose` turns a sampled spot and orientation into the trunk position
every backend resets to (``_common.sample_init_state`` and the MJX in-jit
sampler both call it), so all backends spawn identically.
"""

from __future__ import annotations

from rewardspec import terrain as terrain_geometry
from rewardspec.robot import a1
from rewardspec.robot.kinematics import const, leg_points_local, quat_rotate

STANCE_BAND = 0.02
"""m, feet within this height of the lowest foot carry the robot at spawn."""

SPAWN_FOOT_MARGIN = 0.03
"""m, stance foot spheres keep this clearance from tread edges at spawn (room for joint noise)."""

SPAWN_CORNER_MARGIN = 0.3
"""m, ring spawns keep the trunk this far from the ring's corners (feet never wrap around one)."""

SPAWN_TRUNK_MARGIN = 0.2
"""Ring spawns keep the trunk this fraction of the tread width from its edges (a stable terrain_level)."""


def _ring_pose(xp, spot_xy, feet, stance, probes, probe_r, terrain):
    """Move a ring spawn radially so the trunk and the stance feet stand on the spot's tread.

    The spot's side of the square ring gives the outward normal; ``d`` are radial
    offsets from the trunk (world axes, nominal pose).  The trunk's radial
    coordinate keeps the spot's relative place across the feasible band: every
    stance foot ``r + e`` inside both tread edges (``r`` foot radius, ``e``
    :data:`SPAWN_FOOT_MARGIN`), every leg probe low enough to reach the next riser
    (knee, thigh and calf probes of radius ``probe_r``) clear of it, the trunk
    :data:`SPAWN_TRUNK_MARGIN` of the tread inside.  Its tangential coordinate is
    scaled away from the corners.  An infeasible band (a leg spread wider than
    the tread) takes its middle; ``spawn_pose`` still lifts any foot out of the terrain.
    """
    x, y = spot_xy[..., 0], spot_xy[..., 1]
    ax, ay = xp.abs(x), xp.abs(y)
    on_x = ax >= ay  # on the sides x = +-r, else y = +-r
    r = xp.maximum(ax, ay)
    level = terrain_geometry.level_at(xp, x, y, terrain)
    w = terrain.step_width
    a = 0.5 * terrain.pit_size + (level - 1.0) * w  # inner half-size of the ring
    nx = xp.where(on_x, xp.sign(x), x * 0.0)  # outward normal of that side
    ny = xp.where(on_x, y * 0.0, xp.sign(y))

    def radial(p):
        return p[..., 0] * nx[..., None] + p[..., 1] * ny[..., None]

    big = 1e3
    d_feet, d_probe = radial(feet), radial(probes)
    edge = a1.FOOT_RADIUS + SPAWN_FOOT_MARGIN
    low = probes[..., 2] - xp.amin(feet[..., 2], axis=-1)[..., None] < terrain.step_height + probe_r + a1.CONTACT_TOL
    inner = xp.amax(xp.where(stance, edge - d_feet, d_feet * 0.0 - big), axis=-1)
    outer = xp.maximum(
        xp.amax(xp.where(stance, edge + d_feet, d_feet * 0.0 - big), axis=-1),
        xp.amax(xp.where(low, probe_r + a1.CONTACT_TOL + 0.005 + d_probe, d_probe * 0.0 - big), axis=-1),
    )
    lo = a + xp.clip(inner, SPAWN_TRUNK_MARGIN * w, None)
    hi = a + w - xp.clip(outer, SPAWN_TRUNK_MARGIN * w, None)
    m = terrain_geometry.SPAWN_TREAD_MARGIN
    frac = xp.clip((r - a - m * w) / ((1.0 - 2.0 * m) * w), 0.0, 1.0)  # the spot's place across its tread
    rad = xp.where(lo <= hi, lo + frac * (hi - lo), 0.5 * (lo + hi))
    along = xp.where(on_x, y, x) * xp.clip(a - SPAWN_CORNER_MARGIN, 0.0, None) / r
    return xp.stack([xp.where(on_x, rad * nx, along), xp.where(on_x, along, rad * ny)], axis=-1)


def spawn_pose(xp, spot_xy, quat, init, terrain):
    """Trunk position ``(..., 3)`` for a spawn drawn at ``spot_xy`` ``(..., 2)`` with orientation ``quat`` ``(..., 4)``.

    Placement uses the nominal pose (``init.joints``, no joint noise), like
    :func:`rewardspec.robot.a1.standing_height`.  On a ring of ``pit_stairs`` the
    trunk moves radially (and away from corners) so that it *and* the stance feet
    (within :data:`STANCE_BAND` of the lowest) stand on the spot's tread, with the
    legs clear of the next riser, see :func:`_ring_pose`; a trunk simply centred on
    the tread would put a foot inside the next riser or over the lower step in
    about 20 % of bipedal spawns.  z (``init.base_pos`` z None): the trunk is raised
    until no foot is inside the terrain, the highest-standing foot
    ``STAND_CLEARANCE`` above the surface under it, which on one tread is the FK
    standing height above it.  With ``init.base_pos`` z given: that z above the
    terrain under the trunk.
    """
    q0 = const(xp, quat, a1.default_dof_pos(init).tolist())
    legs = leg_points_local(xp, q0, a1.THIGH_PROBE_POINTS, a1.CALF_PROBE_POINTS)  # (4, P, 3), trunk frame
    rel = quat_rotate(xp, quat[..., None, None, :], legs)  # (..., 4, P, 3) from the trunk, world axes
    feet = rel[..., 0, :]
    fz = feet[..., 2]
    xy = spot_xy
    if terrain.type == "pit_stairs":
        p = legs.shape[-2]
        probes = rel[..., 1:, :].reshape(tuple(rel.shape[:-3]) + (4 * (p - 1), 3))
        probe_r = const(xp, quat, [r for _ in range(4) for r in a1.PROBE_RADII[1:]])
        stance = fz < xp.amin(fz, axis=-1)[..., None] + STANCE_BAND
        ring = terrain_geometry.level_at(xp, spot_xy[..., 0], spot_xy[..., 1], terrain) > 0.5
        moved = _ring_pose(xp, spot_xy, feet, stance, probes, probe_r, terrain)
        xy = xp.where(ring[..., None], moved, spot_xy)
    if init.base_pos[2] is not None:
        z = init.base_pos[2] + terrain_geometry.height_at(xp, xy[..., 0], xy[..., 1], terrain)
    else:
        feet_xy = xy[..., None, :] + feet[..., :2]
        ground = terrain_geometry.height_at(xp, feet_xy[..., 0], feet_xy[..., 1], terrain)
        z = xp.amax(ground - fz, axis=-1) + a1.FOOT_RADIUS + a1.STAND_CLEARANCE
    return xp.concatenate([xy, z[..., None]], axis=-1)
