"""Pair measured joint states with body states by stamp, and build ``/tf`` messages.

Joint states come every tick (1 kHz), body states (the controller's estimate, or the
simulator's truth) every few ticks (100 Hz), on separate topics and so in no fixed order
between them. :class:`TfPairer` emits one transform set per body state, with the joint state of
the same stamp, or -- for an estimator whose stamps are not tick stamps -- the newest joint
state not after it, once a later joint state shows that no exact one will come.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

from monopod_msgs_py import convert
from monopod_viz import kinematics

MAX_JOINT_HISTORY = 2000   # two seconds of 1 kHz ticks waiting for their body state
MAX_PENDING_BODIES = 200


@dataclass(frozen=True)
class Pose:
    """Body state and joint values of one stamp: all the transform tree needs."""

    stamp_ns: int
    x: float
    z: float
    angle: float
    length: float

    def transforms(self) -> list[kinematics.Transform]:
        """The moving ones: odom -> base_link -> leg -> foot (``/tf``)."""
        return kinematics.moving(self.x, self.z, self.angle, self.length)


class TfPairer:
    """Matches body states to joint states by stamp (see module docstring)."""

    def __init__(self) -> None:
        self._joints: OrderedDict[int, tuple[float, float]] = OrderedDict()
        self._bodies: OrderedDict[int, tuple[float, float]] = OrderedDict()

    def add_joints(self, stamp_ns: int, angle: float, length: float) -> list[Pose]:
        """A joint state; the poses it completes (oldest first)."""
        self._joints[stamp_ns] = (angle, length)
        while len(self._joints) > MAX_JOINT_HISTORY:
            self._joints.popitem(last=False)
        out = []
        for ns in [b for b in self._bodies if b <= stamp_ns]:
            pose = self._pose(ns, self._bodies[ns], exact_only=ns == stamp_ns)
            del self._bodies[ns]
            if pose is not None:
                out.append(pose)
        return out

    def add_body(self, stamp_ns: int, x: float, z: float) -> list[Pose]:
        """A body state; its pose if the joint state of that stamp (or a later one) is in."""
        if stamp_ns in self._joints or (self._joints and next(reversed(self._joints)) > stamp_ns):
            pose = self._pose(stamp_ns, (x, z), exact_only=False)
            return [pose] if pose is not None else []
        self._bodies[stamp_ns] = (x, z)
        while len(self._bodies) > MAX_PENDING_BODIES:
            self._bodies.popitem(last=False)
        return []

    def _pose(self, ns: int, xz: tuple[float, float], exact_only: bool) -> Pose | None:
        joints = self._joints.get(ns)
        if joints is None and not exact_only:
            older = [k for k in self._joints if k <= ns]
            joints = self._joints[older[-1]] if older else None
        if joints is None:
            return None
        return Pose(ns, xz[0], xz[1], joints[0], joints[1])


def tf_message(pose: Pose):
    """The ``/tf`` message of one pose (every transform stamped with its stamp)."""
    return _message(pose.transforms(), pose.stamp_ns)


def static_tf_message(stamp_ns: int):
    """The ``/tf_static`` message (the URDF's fixed joints), stamped ``stamp_ns``: the run's
    first tick, so that a bag holds no stamp outside the run (tf2 ignores static stamps)."""
    return _message(kinematics.fixed(), stamp_ns)


def _message(transforms: list[kinematics.Transform], stamp_ns: int):
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
    stamp = convert.ns_to_time(stamp_ns)
    out = []
    for t in transforms:
        msg = TransformStamped(child_frame_id=t.child)
        msg.header.stamp = stamp
        msg.header.frame_id = t.parent
        tr, q = msg.transform.translation, msg.transform.rotation
        tr.x, tr.y, tr.z = t.translation
        q.x, q.y, q.z, q.w = t.rotation
        out.append(msg)
    return TFMessage(transforms=out)


def transforms_of(msg) -> list[kinematics.Transform]:
    """Inverse of :func:`tf_message`: the transforms a ``TFMessage`` carries."""
    out = []
    for t in msg.transforms:
        tr, q = t.transform.translation, t.transform.rotation
        out.append(kinematics.Transform(t.header.frame_id, t.child_frame_id,
                                        (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)))
    return out
