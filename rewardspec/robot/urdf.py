"""The A1 URDF: where it is (:func:`urdf_path`), its names, and a tiny reader (links, inertials, joints, shapes).

Used to build the MuJoCo model (:mod:`rewardspec.robot.a1`), to run the closed-form kinematics of
:mod:`rewardspec.robot.kinematics`, by :mod:`rewardspec.limits` (the trunk's mass), and by tests
that check every backend's masses, inertias, link lengths and joint limits against the file itself.
It imports nothing of the robot package, so each of those can read it.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from rewardspec.state import LEG_NAMES

_URDF_KIND = {"hip": "hip", "thigh": "upper", "calf": "lower"}

MJ_JOINT: dict[str, str] = {
    f"{leg}_{kind}": f"{leg}_{urdf_kind}_joint" for leg in LEG_NAMES for kind, urdf_kind in _URDF_KIND.items()
}
"""Canonical joint name (``FR_thigh``) -> URDF / MuJoCo joint name (``FR_upper_joint``)."""

TRUNK_BODY = "trunk"
"""The URDF's trunk link (and the MuJoCo body that carries the free joint)."""

FOOT_JOINT: dict[str, str] = {leg: f"{leg}_toe_fixed" for leg in LEG_NAMES}
"""Per leg, the URDF's fixed joint that places the foot in the calf link."""


@dataclass(frozen=True)
class Shape:
    """One ``<collision>`` primitive: ``kind`` in box/cylinder/sphere, URDF ``size`` and its origin."""

    kind: str
    size: tuple[float, ...]  # box: full extents xyz; cylinder: (radius, length); sphere: (radius,)
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclass(frozen=True)
class Link:
    """A URDF link's inertial data (``inertia`` is the full 3x3 matrix about the CoM) and collisions."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: np.ndarray
    collisions: tuple[Shape, ...]


@dataclass(frozen=True)
class Joint:
    """A URDF joint: kinematic origin in the parent frame, axis and (for revolute joints) limits."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class Robot:
    """Every link and joint of a URDF, by name, in file order."""

    name: str
    links: dict[str, Link]
    joints: dict[str, Joint]


def _vec(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return default if text is None else tuple(float(v) for v in text.split())


def _origin(elem) -> tuple[tuple[float, ...], tuple[float, ...]]:
    o = elem.find("origin") if elem is not None else None
    if o is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return _vec(o.get("xyz"), (0.0, 0.0, 0.0)), _vec(o.get("rpy"), (0.0, 0.0, 0.0))


def _shape(col) -> Shape | None:
    geom = col.find("geometry")
    xyz, rpy = _origin(col)
    for kind, keys in (("box", ("size",)), ("cylinder", ("radius", "length")), ("sphere", ("radius",))):
        g = geom.find(kind) if geom is not None else None
        if g is not None:
            size = _vec(g.get("size"), ()) if kind == "box" else tuple(float(g.get(k)) for k in keys)
            return Shape(kind, size, xyz, rpy)
    return None  # meshes are visual only in this robot


def _link(elem) -> Link:
    inertial = elem.find("inertial")
    mass, com, inertia = 0.0, (0.0, 0.0, 0.0), np.zeros((3, 3))
    if inertial is not None:
        mass = float(inertial.find("mass").get("value"))
        com, rpy = _origin(inertial)
        if any(rpy):
            raise ValueError(f"link {elem.get('name')}: rotated inertial frames are not supported")
        i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        inertia = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ]
        )
    shapes = tuple(s for s in (_shape(c) for c in elem.findall("collision")) if s is not None)
    return Link(elem.get("name"), mass, com, inertia, shapes)


def _joint(elem) -> Joint:
    xyz, rpy = _origin(elem)
    limit = elem.find("limit")
    lim = {k: float(limit.get(k, "nan")) for k in ("lower", "upper", "effort", "velocity")} if limit is not None else {}
    return Joint(
        name=elem.get("name"),
        type=elem.get("type"),
        parent=elem.find("parent").get("link"),
        child=elem.find("child").get("link"),
        xyz=xyz,
        rpy=rpy,
        axis=_vec(elem.find("axis").get("xyz") if elem.find("axis") is not None else None, (1.0, 0.0, 0.0)),
        lower=lim.get("lower", float("nan")),
        upper=lim.get("upper", float("nan")),
        effort=lim.get("effort", float("nan")),
        velocity=lim.get("velocity", float("nan")),
    )


@functools.lru_cache(maxsize=4)
def parse(path: str) -> Robot:
    """Parse the URDF at ``path`` (cached)."""
    root = ET.parse(path).getroot()
    links = {e.get("name"): _link(e) for e in root.findall("link")}
    joints = {e.get("name"): _joint(e) for e in root.findall("joint")}
    return Robot(root.get("name"), links, joints)


def urdf_path() -> str:
    """Absolute path of ``a1/a1.urdf`` inside the installed ``pybullet_data`` package."""
    import pybullet_data

    path = os.path.join(pybullet_data.getDataPath(), "a1", "a1.urdf")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"A1 URDF not found at {path} (is the pybullet wheel installed?)")
    return path


def urdf() -> Robot:
    """The parsed A1 URDF (cached)."""
    return parse(urdf_path())
