"""visualization_msgs markers of the scene, for RViz / Foxglove and for bags.

Two sets, so that a hardware driver still gets a 3-D view:

* :func:`scene_markers` -- what only the simulator knows (``/monopod/markers``, drawn by
  :mod:`monopod_viz.scene` from the soil truth): the terrain profile around the robot
  coloured by soil, each footprint as a box from the surface down to its permanent depth,
  coloured on a depth scale fitted to the run (with a text legend), the actual (true)
  touchdown cells and the true body, leg and foot;
* :func:`robot_markers` -- what the robot's own measurements give (``/monopod/robot_markers``,
  :mod:`monopod_viz.node`): the ground reaction force arrow in ``foot_sensor``, the estimated
  body position, the controller's predicted touchdown points and the measured ones, and a
  text giving the force and the arrow's scale.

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
# Footprint depth colours: shallow -> deep, on a scale fitted to the run (the deepest footprint
# so far); never finer than 1 mm, so a run of hard ground does not paint noise dark red.
SHALLOW_RGB, DEEP_RGB = (0.95, 0.85, 0.10), (0.55, 0.05, 0.05)
MIN_DEPTH_SCALE_M = 0.001
FORCE_SCALE_M_PER_N = 0.002        # force arrow length per newton (2 mm/N: 100 N = 20 cm)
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


def footprint_rgb(depth_m: np.ndarray, scale_m: float) -> np.ndarray:
    """Footprint colour by permanent depth: yellow (0) -> dark red (``scale_m`` and deeper),
    (n, 3). The same map draws the colour bars of plots and animations
    (:func:`depth_colormap`)."""
    u = np.clip(np.asarray(depth_m, dtype=float) / scale_m, 0.0, 1.0)
    return np.outer(1.0 - u, SHALLOW_RGB) + np.outer(u, DEEP_RGB)


def depth_colormap():
    """The footprint colours as a matplotlib colormap on [0, 1] (imports matplotlib)."""
    from matplotlib.colors import LinearSegmentedColormap
    return LinearSegmentedColormap.from_list("footprint_depth", [SHALLOW_RGB, DEEP_RGB])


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


def _text(ns: str, stamp_ns: int, frame: str, xyz: Sequence[float], text: str,
          height_m: float = 0.03, rgba: Sequence[float] = (0.1, 0.1, 0.1, 1.0)) -> Marker:
    m = _marker(ns, Marker.TEXT_VIEW_FACING, stamp_ns, frame, (0, 0, height_m), rgba)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in xyz)
    m.text = text
    return m


def scene_markers(stamp_ns: int, body_xz: tuple[float, float],
                  foot_xz: tuple[float, float] | None, ground: list[Point],
                  ground_colors: list[ColorRGBA], print_x: np.ndarray, print_z: np.ndarray,
                  print_depth_m: np.ndarray, depth_scale_m: float,
                  cell_m: float) -> MarkerArray:
    """The scene's markers of one instant (all in ``odom``).

    Parameters
    ----------
    stamp_ns : int
        Stamp of the instant on the run's clock [ns].
    body_xz : (float, float)
        True body position [m].
    foot_xz : (float, float) or None
        Foot position [m]; None draws no leg.
    ground, ground_colors : list
        Terrain surface points around the robot and their soil colours (:func:`soil_rgb`).
    print_x, print_z, print_depth_m : numpy.ndarray
        Touched cells in view: x, undeformed surface z and permanent depth [m].
    depth_scale_m : float
        Depth drawn darkest (:func:`footprint_rgb`), stated in the legend text.
    cell_m : float
        Terrain cell size [m] (footprint box width).
    """
    odom = topics.FRAME_ODOM
    out = [_sphere("truth/body", stamp_ns, *body_xz, 0.06, TRUTH_RGBA)]
    if foot_xz is not None:
        out.append(_sphere("truth/foot", stamp_ns, *foot_xz, 0.03, TRUTH_RGBA))
        leg = _marker("truth/leg", Marker.LINE_LIST, stamp_ns, odom, (0.008, 0, 0), TRUTH_RGBA)
        leg.points = points((body_xz[0], foot_xz[0]), (body_xz[1], foot_xz[1]))
        out.append(leg)
    terrain = _marker("terrain", Marker.LINE_STRIP, stamp_ns, odom, (0.012, 0, 0),
                      (1, 1, 1, 1))
    terrain.points, terrain.colors = ground, ground_colors
    out.append(terrain)
    # One box per footprint, from the undeformed surface down to the permanent bottom: its
    # height is the depth (true scale), its colour the depth on the run's scale.
    rgb = footprint_rgb(print_depth_m, depth_scale_m)
    for i, (x, z, depth) in enumerate(zip(print_x, print_z, print_depth_m)):
        box = _marker("footprints", Marker.CUBE, stamp_ns, odom,
                      (cell_m, 0.06, max(float(depth), 2e-4)), rgb[i], ident=i)
        box.pose.position.x, box.pose.position.z = float(x), float(z) - 0.5 * float(depth)
        out.append(box)
    actual = _marker("touchdown/actual", Marker.SPHERE_LIST, stamp_ns, odom, (0.025,) * 3,
                     ACTUAL_RGBA)
    actual.points = points(print_x, print_z)
    out.append(actual)
    out.append(_text("legend/footprints", stamp_ns, odom,
                     (body_xz[0], 0.0, body_xz[1] + 0.22),
                     f"footprint depth: yellow 0 mm -> dark red {depth_scale_m * 1e3:.1f} mm"))
    # Clear last message's surplus boxes: each message is a complete picture.
    clear = Marker(ns="footprints", action=Marker.DELETEALL)
    clear.header.stamp = convert.ns_to_time(stamp_ns)
    clear.header.frame_id = odom
    return MarkerArray(markers=[clear, *out])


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
    force = math.hypot(force_axial, force_lateral)
    if force < MIN_FORCE_N:
        arrow.color.a = 0.0
    label = _text("force/scale", stamp_ns, topics.FRAME_FOOT_SENSOR, (0.05, 0.0, 0.0),
                  f"F = {force:.0f} N (arrow {force_scale_m_per_N * 1e3:g} mm/N)", 0.025,
                  FORCE_RGBA)
    out = [arrow, label]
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
