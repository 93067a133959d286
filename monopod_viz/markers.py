"""visualization_msgs markers of the scene, for RViz / Foxglove and for bags.

Two sets, so that a hardware driver still gets a 3-D view:

* :func:`sim_markers` -- what only the simulator knows (``/monopod/markers``): the terrain
  profile around the robot coloured by soil, the permanent footprints at their current depth
  (they deepen stride by stride), the actual (true) touchdown points and the true body, leg
  and foot;
* :func:`robot_markers` -- what the robot's own measurements give (``/monopod/robot_markers``,
  :mod:`monopod_viz.node`): the ground reaction force arrow in ``foot_sensor``, the estimated
  body position, the controller's predicted touchdown points and the measured ones.

Markers are replaced by (ns, id), so each message is a complete picture of the instant (a
viewer that seeks in a bag needs no history). Only message packages are imported (no rclpy).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from monopod_msgs_py import convert, topics

# Soil colour by stiffness k_g (section 5 presets): soft 8e4 sandy, stiff 4e5 grey rock.
SOFT_KG, STIFF_KG = 8.0e4, 4.0e5
SOFT_RGB, STIFF_RGB = (0.86, 0.66, 0.36), (0.42, 0.40, 0.40)
FOOTPRINT_FULL_DEPTH_M = 0.02      # footprint colour saturates at this permanent depth
FORCE_SCALE_M_PER_N = 0.002        # force arrow length per newton
MIN_FORCE_N = 0.5                  # below this the arrow is hidden (flight)

TRUTH_RGBA = (0.2, 0.4, 0.9, 0.45)
ESTIMATE_RGBA = (0.1, 0.8, 0.2, 0.8)
PREDICTED_RGBA = (0.9, 0.1, 0.9, 0.9)
MEASURED_RGBA = (0.1, 0.7, 0.9, 0.9)
ACTUAL_RGBA = (0.05, 0.05, 0.05, 0.9)
FORCE_RGBA = (0.95, 0.15, 0.1, 1.0)


def color(rgba: Sequence[float]) -> ColorRGBA:
    """A ``std_msgs/ColorRGBA`` from (r, g, b[, a])."""
    r, g, b, *a = rgba
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a[0]) if a else 1.0)


def soil_rgb(k_g: np.ndarray | float) -> np.ndarray:
    """Colour of soil of stiffness ``k_g`` [N/m^1.5]: log-interpolated soft -> stiff, (n, 3)."""
    k = np.atleast_1d(np.asarray(k_g, dtype=float))
    u = np.clip(np.log(np.maximum(k, 1.0) / SOFT_KG) / math.log(STIFF_KG / SOFT_KG), 0.0, 1.0)
    return np.outer(1.0 - u, SOFT_RGB) + np.outer(u, STIFF_RGB)


def footprint_rgb(depth_m: np.ndarray) -> np.ndarray:
    """Footprint colour by permanent depth: yellow (shallow) -> dark red (deep), (n, 3)."""
    u = np.clip(np.asarray(depth_m, dtype=float) / FOOTPRINT_FULL_DEPTH_M, 0.0, 1.0)
    return np.outer(1.0 - u, (0.95, 0.85, 0.1)) + np.outer(u, (0.55, 0.05, 0.05))


def _marker(ns: str, kind: int, stamp_ns: int, frame: str, scale: Sequence[float],
            rgba: Sequence[float], ident: int = 0) -> Marker:
    m = Marker(ns=ns, id=ident, type=kind, action=Marker.ADD, color=color(rgba))
    m.header.stamp = convert.ns_to_time(stamp_ns)
    m.header.frame_id = frame
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(s) for s in scale)
    m.frame_locked = False
    return m


def _sphere(ns: str, stamp_ns: int, x: float, z: float, size: float,
            rgba: Sequence[float]) -> Marker:
    m = _marker(ns, Marker.SPHERE, stamp_ns, topics.FRAME_ODOM, (size,) * 3, rgba)
    m.pose.position.x, m.pose.position.z = float(x), float(z)
    return m


def points(xs: Sequence[float], zs: Sequence[float]) -> list[Point]:
    """``geometry_msgs/Point`` list in the x-z plane."""
    return [Point(x=float(x), z=float(z)) for x, z in zip(xs, zs)]


def colors(rgb: np.ndarray, alpha: float = 1.0) -> list[ColorRGBA]:
    """``std_msgs/ColorRGBA`` list from an (n, 3) array."""
    return [ColorRGBA(r=float(r), g=float(g), b=float(b), a=alpha) for r, g, b in rgb]


def sim_markers(stamp_ns: int, body_xz: tuple[float, float], foot_xz: tuple[float, float],
                ground: list[Point], ground_colors: list[ColorRGBA], prints: list[Point],
                print_colors: list[ColorRGBA], cell_m: float,
                touchdowns: list[Point]) -> MarkerArray:
    """The simulator's markers of one instant (all in ``odom``).

    Parameters
    ----------
    stamp_ns : int
        Sim time of the instant [ns].
    body_xz, foot_xz : (float, float)
        True body and foot positions [m].
    ground, ground_colors : list
        Terrain surface points around the robot and their soil colours (:func:`soil_rgb`).
    prints, print_colors : list
        Footprint cells at their permanent bottom and their depth colours.
    cell_m : float
        Terrain cell size [m] (footprint cube size).
    touchdowns : list of Point
        True touchdown points so far (those in view).
    """
    odom = topics.FRAME_ODOM
    body = _sphere("truth/body", stamp_ns, *body_xz, 0.06, TRUTH_RGBA)
    foot = _sphere("truth/foot", stamp_ns, *foot_xz, 0.03, TRUTH_RGBA)
    leg = _marker("truth/leg", Marker.LINE_LIST, stamp_ns, odom, (0.008, 0, 0), TRUTH_RGBA)
    leg.points = points((body_xz[0], foot_xz[0]), (body_xz[1], foot_xz[1]))
    terrain = _marker("terrain", Marker.LINE_STRIP, stamp_ns, odom, (0.012, 0, 0),
                      (1, 1, 1, 1))
    terrain.points, terrain.colors = ground, ground_colors
    cubes = _marker("footprints", Marker.CUBE_LIST, stamp_ns, odom, (cell_m, 0.06, cell_m),
                    (1, 1, 1, 1))
    cubes.points, cubes.colors = prints, print_colors
    actual = _marker("touchdown/actual", Marker.SPHERE_LIST, stamp_ns, odom, (0.025,) * 3,
                     ACTUAL_RGBA)
    actual.points = touchdowns
    return MarkerArray(markers=[body, foot, leg, terrain, cubes, actual])


def robot_markers(stamp_ns: int, force_axial: float, force_lateral: float,
                  estimate_xz: tuple[float, float] | None, predicted: list[Point],
                  measured: list[Point],
                  force_scale_m_per_N: float = FORCE_SCALE_M_PER_N) -> MarkerArray:
    """The robot-side markers of one instant.

    Parameters
    ----------
    stamp_ns : int
        Stamp of the sensor tick [ns].
    force_axial, force_lateral : float
        Measured foot force in ``foot_sensor`` (z along the leg toward the hip, x lateral) [N].
    estimate_xz : (float, float) or None
        Estimated body position in ``odom`` [m] (None before the first estimate).
    predicted, measured : list of Point
        Predicted touchdown points (controller) and measured ones (foot at touchdown, from
        the estimate and the encoders), in ``odom``.
    force_scale_m_per_N : float
        Arrow length per newton [m/N].
    """
    arrow = _marker("force", Marker.ARROW, stamp_ns, topics.FRAME_FOOT_SENSOR,
                    (0.012, 0.025, 0.03), FORCE_RGBA)
    # Arrow from the foot along the force the ground exerts on it (foot_sensor frame).
    arrow.points = [Point(), Point(x=float(force_lateral) * force_scale_m_per_N,
                                   z=float(force_axial) * force_scale_m_per_N)]
    if math.hypot(force_axial, force_lateral) < MIN_FORCE_N:
        arrow.color.a = 0.0
    out = [arrow]
    if estimate_xz is not None:
        out.append(_sphere("estimate/body", stamp_ns, *estimate_xz, 0.05, ESTIMATE_RGBA))
    pred = _marker("touchdown/predicted", Marker.SPHERE_LIST, stamp_ns, topics.FRAME_ODOM,
                   (0.03,) * 3, PREDICTED_RGBA)
    pred.points = predicted
    meas = _marker("touchdown/measured", Marker.CUBE_LIST, stamp_ns, topics.FRAME_ODOM,
                   (0.02,) * 3, MEASURED_RGBA)
    meas.points = measured
    out += [pred, meas]
    return MarkerArray(markers=out)
