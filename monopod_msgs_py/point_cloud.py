"""``sensor_msgs/PointCloud2`` with named float32 fields <-> a dict of numpy columns.

The simulator's soil truth (``/monopod/sim/terrain``, ``/monopod/sim/footprints``) travels as
point clouds whose fields are named columns (``x, y, z, depth_m, k_g, mu_s, mu_c``;
docs/contract.md), so that any ROS tool (RViz, Foxglove, a bag reader) can read them and a
consumer looks columns up by name, never by position. Packed little-endian float32, dense, one
row (``height`` 1; ``is_dense`` false when a value is NaN). The controller's soil map
(``/monopod/soil_map``) uses the same packing. Only message packages are imported (no rclpy).
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from monopod_msgs_py import convert

_F32 = np.dtype("<f4")


def to_cloud(stamp_ns: int, frame_id: str, columns: dict[str, np.ndarray]) -> PointCloud2:
    """A cloud of ``len(columns[any])`` points with one float32 field per column, in order.

    Parameters
    ----------
    stamp_ns : int
        Header stamp [ns] (the run's clock).
    frame_id : str
        Frame of the ``x, y, z`` fields.
    columns : dict of str -> array
        Equal-length 1-D columns; values are rounded to float32.
    """
    names = list(columns)
    n = len(next(iter(columns.values()))) if names else 0
    if any(len(v) != n for v in columns.values()):
        raise ValueError("point cloud columns must have equal lengths")
    data = np.empty((n, len(names)), dtype=_F32)
    for i, name in enumerate(names):
        data[:, i] = columns[name]
    msg = PointCloud2(height=1, width=n, is_bigendian=False, point_step=4 * len(names),
                      row_step=4 * len(names) * n, is_dense=bool(np.isfinite(data).all()))
    msg.header.stamp = convert.ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, name in enumerate(names)]
    msg.data = data.tobytes()
    return msg


def from_cloud(msg: PointCloud2, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The named float32 columns of a cloud (all, or ``names``; float64 arrays).

    Raises
    ------
    ValueError
        A wanted field is missing or not a single float32.
    """
    fields = {f.name: f for f in msg.fields}
    wanted = tuple(fields) if names is None else names
    n = msg.width * msg.height
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)[:n * msg.point_step]
    rows = raw.reshape(n, msg.point_step) if n else raw.reshape(0, max(msg.point_step, 1))
    out = {}
    for name in wanted:
        f = fields.get(name)
        if f is None or f.datatype != PointField.FLOAT32 or f.count != 1:
            raise ValueError(f"point cloud needs a float32 field {name!r}, has "
                             f"{sorted(fields)}")
        dtype = np.dtype(">f4" if msg.is_bigendian else "<f4")
        out[name] = rows[:, f.offset:f.offset + 4].copy().view(dtype).reshape(-1) \
            .astype(np.float64)
    return out
