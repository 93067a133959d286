"""The simulator's view of the scene as markers: terrain, footprints, true touchdowns, truth.

Shared by the simulator node (``/monopod/markers``) and the headless live view
(:mod:`monopod_viz.headless_live`): the terrain surface points and soil colours are built once
(making ~300 ``Point`` objects per message would cost ~2 ms each time), the window around the
body is sliced per message.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import MarkerArray

from monopod_sim import engine
from monopod_sim.terrain import MEM_I, MEM_YE, T_KG, T_Y, Terrain
from monopod_viz import markers

HALF_WINDOW_M = 1.5     # terrain and footprints drawn this far around the body
# The surface strip uses every second cell (2 cm with the default cells): the shape is the
# same at viewing distance, and the strip is most of a bag's marker bytes. Footprints keep
# every cell.
STRIP_EVERY = 2
EV_X_G, EV_Y_G = 10, 11  # event columns of the ground contact point (engine.N_EV_COLS)


class TerrainScene:
    """Markers of one terrain with its impact memory.

    Parameters
    ----------
    terrain : Terrain
        The plant's terrain (its ``memory`` is read at each call, so footprints deepen).
    """

    def __init__(self, terrain: Terrain) -> None:
        self.terrain = terrain
        every = slice(None, None, STRIP_EVERY)
        self._ground = markers.points(terrain.x_m[every], terrain.table[every, T_Y])
        self._colors = markers.colors(markers.soil_rgb(terrain.table[every, T_KG]))
        self.touchdowns: list[Point] = []

    def add_events(self, events: np.ndarray) -> None:
        """Record the true touchdown points among a segment's events."""
        for ev in events[events[:, 0] == engine.EV_TOUCHDOWN]:
            self.touchdowns.append(Point(x=float(ev[EV_X_G]), z=float(ev[EV_Y_G])))

    def markers(self, stamp_ns: int, body_xz: tuple[float, float],
                foot_xz: tuple[float, float], memory: np.ndarray | None = None) -> MarkerArray:
        """The scene around the body at one instant.

        Parameters
        ----------
        stamp_ns : int
            Sim time [ns].
        body_xz, foot_xz : (float, float)
            True body and foot positions [m].
        memory : numpy.ndarray, optional
            Impact memory to draw (default the terrain's current one).
        """
        t = self.terrain
        mem_all = t.memory if memory is None else memory
        x = body_xz[0]
        lo, hi = np.searchsorted(t.x_m, [x - HALF_WINDOW_M, x + HALF_WINDOW_M])
        # Footprints: cells with impacts, drawn at their permanent depth (terrain memory).
        mem = mem_all[lo:hi]
        hit = mem[:, MEM_I] > 0
        depth = mem[hit, MEM_YE]
        prints = markers.points(t.x_m[lo:hi][hit], t.table[lo:hi, T_Y][hit] - depth)
        view = [p for p in self.touchdowns if abs(p.x - x) <= HALF_WINDOW_M]
        strip = slice(lo // STRIP_EVERY, -(-hi // STRIP_EVERY))
        return markers.sim_markers(stamp_ns, body_xz, foot_xz, self._ground[strip],
                                   self._colors[strip], prints,
                                   markers.colors(markers.footprint_rgb(depth)), t.dx_m, view)
