"""The soil's ground truth as named columns: the terrain and the footprints left in it.

What the simulator publishes for viewers and for comparison with the controller's soil
estimate (docs/contract.md, "Soil truth"), as ``sensor_msgs/PointCloud2`` in ``odom``
(:mod:`monopod_msgs_py.point_cloud`):

* ``/monopod/sim/terrain`` (once, latched): one point per terrain cell -- ``x, y, z`` (z the
  undeformed surface), ``k_g`` [N/m^1.5], ``mu_s``, ``mu_c``;
* ``/monopod/sim/footprints`` (when a footprint changes): one point per touched cell --
  ``x, y, z`` (z the undeformed surface at the cell), ``depth_m`` (the cell's permanent
  depth y_e of eqs 4-6, from the impact memory, > 0 deeper), ``k_g``, ``mu_s``, ``mu_c``.

Pure numpy (no ROS): the simulator node and the headless live view both use it.
"""
from __future__ import annotations

import numpy as np

from monopod_sim.terrain import MEM_I, MEM_YE, T_KG, T_MUC, T_MUS, T_Y, Terrain

TERRAIN_FIELDS = ("x", "y", "z", "k_g", "mu_s", "mu_c")
FOOTPRINT_FIELDS = ("x", "y", "z", "depth_m", "k_g", "mu_s", "mu_c")


def terrain_columns(terrain: Terrain) -> dict[str, np.ndarray]:
    """Every cell of the undeformed terrain with its soil (:data:`TERRAIN_FIELDS`)."""
    t = terrain.table
    return {"x": terrain.x_m, "y": np.zeros(len(t)), "z": t[:, T_Y], "k_g": t[:, T_KG],
            "mu_s": t[:, T_MUS], "mu_c": t[:, T_MUC]}


def footprint_columns(terrain: Terrain, memory: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every cell that has taken an impact, at its permanent depth (:data:`FOOTPRINT_FIELDS`).

    Parameters
    ----------
    terrain : Terrain
        The plant's terrain.
    memory : numpy.ndarray, optional
        Impact memory to read (default ``terrain.memory``, the current one).
    """
    mem = terrain.memory if memory is None else memory
    hit = mem[:, MEM_I] > 0
    t = terrain.table[hit]
    return {"x": terrain.x_m[hit], "y": np.zeros(int(hit.sum())), "z": t[:, T_Y],
            "depth_m": mem[hit, MEM_YE], "k_g": t[:, T_KG], "mu_s": t[:, T_MUS],
            "mu_c": t[:, T_MUC]}


def memory_version(memory: np.ndarray) -> tuple[float, float]:
    """A value that changes whenever a footprint appears or deepens (impacts, total depth)."""
    return float(memory[:, MEM_I].sum()), float(memory[:, MEM_YE].sum())
