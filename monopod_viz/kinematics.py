"""Transforms of the monopod's frames from its measured joint states and its body state.

The tree (``docs/contract.md``; ROS x forward, z up, sagittal plane x-z)::

    odom --(body state: x, z; no pitch)--> base_link --(leg_angle: gamma about -y)--> leg
         --(leg_length: l along -z)--> foot --(identity, fixed)--> foot_sensor

The first three move (``/tf``, :func:`moving`); ``foot -> foot_sensor`` is the URDF's fixed
joint (``/tf_static``, :func:`fixed`), as robot_state_publisher splits them.

so the foot is at ``(x + l sin gamma, z - l cos gamma)`` in ``odom``, and ``foot_sensor``'s
+z points from the foot to the hip. Joint names and axes match
:mod:`monopod_viz.description`'s URDF. Pure numpy/math: no ROS import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from monopod_msgs_py import topics

IDENTITY_Q = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Transform:
    """One parent -> child transform (as in geometry_msgs/TransformStamped, without the stamp).

    Attributes
    ----------
    parent, child : str
        Frame ids.
    translation : tuple of float
        Child origin in the parent frame (x, y, z) [m].
    rotation : tuple of float
        Child orientation in the parent frame as a unit quaternion (x, y, z, w).
    """

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float] = IDENTITY_Q

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix mapping child coordinates to parent coordinates."""
        x, y, z, w = self.rotation
        out = np.eye(4)
        out[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                       [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                       [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        out[:3, 3] = self.translation
        return out


def body(x: float, z: float) -> Transform:
    """``odom`` -> ``base_link`` for a body at (x, z) [m] (the body does not pitch)."""
    return Transform(topics.FRAME_ODOM, topics.FRAME_BASE, (float(x), 0.0, float(z)))


def leg(angle: float, length: float) -> tuple[Transform, Transform]:
    """``base_link`` -> ``leg`` -> ``foot`` for joint values gamma, l.

    Parameters
    ----------
    angle : float
        Leg angle gamma [rad] from the downward vertical, > 0 with the foot ahead of the hip.
    length : float
        Leg length l [m], hip to foot.
    """
    half = 0.5 * float(angle)
    # A rotation by gamma about -y takes the leg's -z (hip -> foot) to (sin g, 0, -cos g).
    hip = Transform(topics.FRAME_BASE, topics.FRAME_LEG, (0.0, 0.0, 0.0),
                    (0.0, -math.sin(half), 0.0, math.cos(half)))
    slide = Transform(topics.FRAME_LEG, topics.FRAME_FOOT, (0.0, 0.0, -float(length)))
    return hip, slide


def fixed() -> list[Transform]:
    """The fixed joints: ``foot`` -> ``foot_sensor`` (identity; ``/tf_static``)."""
    return [Transform(topics.FRAME_FOOT, topics.FRAME_FOOT_SENSOR, (0.0, 0.0, 0.0))]


def moving(x: float, z: float, angle: float, length: float) -> list[Transform]:
    """The moving transforms, odom first (the order a ``/tf`` message carries them in)."""
    return [body(x, z), *leg(angle, length)]


def tree(x: float, z: float, angle: float, length: float) -> list[Transform]:
    """The whole tree: :func:`moving` then :func:`fixed`."""
    return moving(x, z, angle, length) + fixed()


def foot_position(x: float, z: float, angle: float, length: float) -> tuple[float, float]:
    """Foot (x, z) in ``odom`` [m], closed form of :func:`tree`."""
    return x + length * math.sin(angle), z - length * math.cos(angle)


def lookup(transforms: Iterable[Transform], target: str, source: str) -> np.ndarray:
    """4x4 pose of frame ``source`` in frame ``target`` (``target`` an ancestor of ``source``).

    Walks child -> parent links as a tf2 buffer would; raises ``LookupError`` when ``source``
    does not descend from ``target``.
    """
    parent_of = {t.child: t for t in transforms}
    out = np.eye(4)
    frame = source
    for _ in range(len(parent_of) + 1):
        if frame == target:
            return out
        link = parent_of.get(frame)
        if link is None:
            break
        out = link.matrix() @ out
        frame = link.parent
    raise LookupError(f"no transform chain from {source} up to {target}")


def origin_in(transforms: Sequence[Transform], target: str, source: str) -> np.ndarray:
    """Origin of ``source`` in ``target`` coordinates, shape (3,) [m]."""
    return lookup(transforms, target, source)[:3, 3].copy()
