"""The scene around the robot as markers, drawn from the simulator's soil truth.

Input is what the simulator publishes (:mod:`monopod_sim.soil_truth`, as named columns):
the terrain once (surface and soil) and the touched cells with their permanent depth whenever
a footprint appears or deepens. :class:`SoilScene` keeps the newest footprint set and draws,
around the body: the surface strip coloured by soil, each footprint as a box from the surface
down to its current permanent depth (coloured on a depth scale fitted to the run so far, with
its legend), the true touchdown cells and the true body and leg. The viz node (``/monopod/
markers``) and the headless live view share it. The surface points and colours are built once
(making ~300 ``Point`` objects per message would cost ~2 ms each time).
"""
from __future__ import annotations

import numpy as np
from visualization_msgs.msg import MarkerArray

from monopod_viz import markers

HALF_WINDOW_M = 1.5     # terrain and footprints drawn this far around the body
# The surface strip uses every second cell (2 cm with the default cells): the shape is the
# same at viewing distance, and the strip is most of a bag's marker bytes. Footprints keep
# every cell.
STRIP_EVERY = 2


class SoilScene:
    """Markers of one terrain and its footprints.

    Parameters
    ----------
    terrain : dict of str -> numpy.ndarray
        The terrain's columns ``x``, ``z``, ``k_g`` (``/monopod/sim/terrain``).
    """

    def __init__(self, terrain: dict[str, np.ndarray]) -> None:
        self.x = np.asarray(terrain["x"], dtype=float)
        self.cell_m = float(self.x[1] - self.x[0]) if len(self.x) > 1 else 0.01
        every = slice(None, None, STRIP_EVERY)
        self._strip_x = self.x[every]
        self._ground = markers.points(self.x[every], terrain["z"][every])
        self._colors = markers.colors(markers.soil_rgb(terrain["k_g"][every]))
        self.prints = {"x": np.empty(0), "z": np.empty(0), "depth_m": np.empty(0)}
        self.deepest_m = 0.0

    def set_footprints(self, footprints: dict[str, np.ndarray]) -> None:
        """The newest touched cells (``/monopod/sim/footprints``: ``x``, ``z``, ``depth_m``)."""
        self.prints = {k: np.asarray(footprints[k], dtype=float) for k in ("x", "z", "depth_m")}
        if len(self.prints["depth_m"]):
            self.deepest_m = max(self.deepest_m, float(self.prints["depth_m"].max()))

    @property
    def depth_scale_m(self) -> float:
        """Depth at which the footprint colour saturates: the deepest footprint of the run so
        far (at least :data:`markers.MIN_DEPTH_SCALE_M`)."""
        return max(self.deepest_m, markers.MIN_DEPTH_SCALE_M)

    def markers(self, stamp_ns: int, body_xz: tuple[float, float],
                foot_xz: tuple[float, float] | None) -> MarkerArray:
        """The scene around the body at one instant.

        Parameters
        ----------
        stamp_ns : int
            Stamp on the run's clock [ns].
        body_xz : (float, float)
            True body position [m].
        foot_xz : (float, float) or None
            Foot position [m] (None: no leg drawn).
        """
        x = body_xz[0]
        near = np.abs(self.prints["x"] - x) <= HALF_WINDOW_M
        lo, hi = np.searchsorted(self._strip_x, [x - HALF_WINDOW_M, x + HALF_WINDOW_M])
        return markers.scene_markers(
            stamp_ns, body_xz, foot_xz, self._ground[lo:hi], self._colors[lo:hi],
            self.prints["x"][near], self.prints["z"][near], self.prints["depth_m"][near],
            self.depth_scale_m, self.cell_m)
