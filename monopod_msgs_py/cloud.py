"""Named float32 fields as ``sensor_msgs/PointCloud2`` (one point per row), and back.

The contract's per-footprint topics (``/monopod/soil_map``) are point clouds whose fields are
named columns: every viewer draws them (Foxglove and RViz colour points by any field), and a
bag reader gets the columns back by name with :func:`cloud_to_columns`.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from monopod_msgs_py import convert

_FLOAT32 = PointField.FLOAT32


def columns_to_cloud(names: tuple[str, ...] | list[str], rows: np.ndarray, stamp_ns: int,
                     frame_id: str) -> PointCloud2:
    """A cloud of ``rows`` (``(n, len(names))``), each column a float32 field, little endian,
    packed in the order of ``names``."""
    rows = np.atleast_2d(np.asarray(rows, dtype="<f4"))
    if rows.shape[1] != len(names):
        raise ValueError(f"rows have {rows.shape[1]} columns for {len(names)} field names")
    msg = PointCloud2()
    msg.header.stamp = convert.ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, rows.shape[0]
    msg.fields = [PointField(name=name, offset=4 * i, datatype=_FLOAT32, count=1)
                  for i, name in enumerate(names)]
    msg.is_bigendian = False
    msg.point_step = 4 * len(names)
    msg.row_step = msg.point_step * rows.shape[0]
    msg.data = rows.tobytes()
    msg.is_dense = bool(np.all(np.isfinite(rows)))
    return msg


def cloud_to_columns(msg) -> dict[str, np.ndarray]:
    """Field name -> float64 column of a cloud of float32 fields (any packing)."""
    if msg.is_bigendian:
        raise ValueError("big-endian point clouds are not supported")
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height * msg.width,
                                                                  msg.point_step)
    out = {}
    for f in msg.fields:
        if f.datatype != _FLOAT32 or f.count != 1:
            raise ValueError(f"field {f.name}: expected one float32")
        out[f.name] = data[:, f.offset:f.offset + 4].copy().view("<f4").reshape(-1).astype(
            np.float64)
    return out
