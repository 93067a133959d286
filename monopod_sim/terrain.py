"""Terrain: a profile y = f(x), soil property fields along x, and the memory of impacts.

The profile and the fields are sampled on one grid whose spacing is the terrain-memory cell
size (about the foot's size, :class:`~monopod_sim.params.ContactModel`). Between nodes the
profile is linear, so the inclination phi used in the local contact frame (eqs 12-17) is the
slope of the segment under the foot. Each node also remembers, for the viscoplastic model of
eqs 1-6, how many impacts it has taken, its lambda_r and its permanent depth y_e.

A scenario's ``terrain`` section is a :class:`TerrainSpec`; :data:`KINDS` maps its ``kind`` to
the builder, so a new kind of terrain is added in this file only: a builder function, its
fields on :class:`TerrainSpec` and an entry in :data:`KINDS`.
"""
from __future__ import annotations

import io
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.ndimage import gaussian_filter1d

from monopod_msgs_py.ranges import INT64_MAX, Range, bounded, check, range_of
from monopod_msgs_py.yaml12 import MAX_FILE_BYTES, InputError, read_bounded
from monopod_sim.params import Soil

# Columns of the terrain array handed to the kernels.
T_Y, T_KG, T_MUS, T_MUC, T_A, T_BETA = 0, 1, 2, 3, 4, 5
N_T = 6
# Columns of the impact-memory array: impacts so far i, lambda_r^i, y_e^i [m].
MEM_I, MEM_LAM, MEM_YE = 0, 1, 2
SOIL_COLUMNS = ("k_g", "mu_s", "mu_c", "a", "beta")
CSV_COLUMNS = ("x", "y", *SOIL_COLUMNS)
"""Columns a CSV terrain may have (x, y required)."""


@dataclass
class Terrain:
    """A sampled terrain with its impact memory.

    Attributes
    ----------
    x0_m : float
        x of the first node [m].
    dx_m : float
        Node spacing = memory cell size [m].
    table : numpy.ndarray
        ``(N, 6)`` columns y [m], k_g [N/m^1.5], mu_s, mu_c, a, beta.
    memory : numpy.ndarray
        ``(N, 3)`` columns impacts i, lambda_r, y_e [m]; starts at (0, 1, 0): untouched ground.
    """

    x0_m: float
    dx_m: float
    table: np.ndarray
    memory: np.ndarray

    @classmethod
    def from_fields(cls, x_m: np.ndarray, y_m: np.ndarray, soil: dict[str, np.ndarray]) -> "Terrain":
        """Build from node positions (uniform spacing) and per-node soil fields."""
        x_m = np.asarray(x_m, dtype=float)
        if x_m.ndim != 1 or x_m.size < 2 or not np.allclose(np.diff(x_m), x_m[1] - x_m[0]):
            raise ValueError("terrain nodes must be a uniform 1-D grid with >= 2 points")
        table = np.empty((x_m.size, N_T))
        table[:, T_Y] = y_m
        for col, key in ((T_KG, "k_g"), (T_MUS, "mu_s"), (T_MUC, "mu_c"), (T_A, "a"),
                         (T_BETA, "beta")):
            table[:, col] = soil[key]
        if not np.all(np.isfinite(table)):
            raise ValueError("terrain has non-finite heights or soil values")
        if np.any(table[:, T_KG] <= 0) or np.any(table[:, T_MUC] > table[:, T_MUS]) \
                or np.any(table[:, [T_MUC, T_A, T_BETA]] < 0):
            raise ValueError("terrain soil fields need k_g > 0, 0 <= mu_c <= mu_s, a, beta >= 0")
        memory = np.zeros((x_m.size, 3))
        memory[:, MEM_LAM] = 1.0
        return cls(float(x_m[0]), float(x_m[1] - x_m[0]), table, memory)

    @property
    def x_m(self) -> np.ndarray:
        """Node positions [m]."""
        return self.x0_m + self.dx_m * np.arange(self.table.shape[0])

    @property
    def x_end_m(self) -> float:
        """x of the last node [m]."""
        return self.x0_m + self.dx_m * (self.table.shape[0] - 1)

    def height(self, x_m: np.ndarray | float) -> np.ndarray:
        """Undeformed profile f(x) [m]."""
        return np.interp(x_m, self.x_m, self.table[:, T_Y])

    def slope_rad(self, x_m: np.ndarray | float) -> np.ndarray:
        """Inclination phi of the segment under x [rad]."""
        idx = np.clip(((np.asarray(x_m) - self.x0_m) / self.dx_m).astype(int), 0,
                      self.table.shape[0] - 2)
        return np.arctan((self.table[idx + 1, T_Y] - self.table[idx, T_Y]) / self.dx_m)

    def reset_memory(self) -> None:
        """Forget every impact (fresh, untouched ground)."""
        self.memory[:] = 0.0
        self.memory[:, MEM_LAM] = 1.0

    def copy(self) -> "Terrain":
        """An independent copy (memory included)."""
        return Terrain(self.x0_m, self.dx_m, self.table.copy(), self.memory.copy())


MAX_CELLS = 2_000_000
"""Most memory cells a terrain may have: each costs 72 bytes (the table and the impact
memory), so 144 MB; 10 km at the default 1 cm cell is 1e6."""


def _grid(x_start_m: float, length_m: float, cell_m: float) -> np.ndarray:
    if not length_m > cell_m:
        raise ValueError(f"terrain length must exceed the cell size, got {length_m!r}")
    cells = round(length_m / cell_m) + 1
    if cells > MAX_CELLS:
        raise ValueError(f"{length_m:g} m in cells of {cell_m:g} m is {cells:.3g} cells; at "
                         f"most {MAX_CELLS:.3g} accepted (72 bytes each): a shorter terrain "
                         "or larger contact.cell_size_m")
    return x_start_m + cell_m * np.arange(cells)


def _uniform_soil(n: int, soil: Soil) -> dict[str, np.ndarray]:
    return {key: np.full(n, getattr(soil, key)) for key in SOIL_COLUMNS}


def flat(soil: Soil, length_m: float = 40.0, x_start_m: float = -2.0,
         cell_m: float = 0.01, slope_deg: float = 0.0) -> Terrain:
    """Flat ground, optionally a uniform incline of ``slope_deg`` (rising toward +x)."""
    x = _grid(x_start_m, length_m, cell_m)
    return Terrain.from_fields(x, (x - x_start_m) * np.tan(np.radians(slope_deg)),
                               _uniform_soil(x.size, soil))


def random_rough(soil: Soil, max_inclination_deg: float, seed: int, length_m: float = 40.0,
                 x_start_m: float = -2.0, cell_m: float = 0.01,
                 correlation_m: float = 0.25) -> Terrain:
    """Random rough ground whose inclination never exceeds ``max_inclination_deg``.

    Slopes are white noise smoothed over ``correlation_m`` and rescaled so that the largest
    |phi| equals the bound; the first metre after ``x_start_m`` is kept flat so that a robot
    released there starts over level ground.
    """
    if not 0 < max_inclination_deg < 45:
        raise ValueError(f"max_inclination_deg must be in (0, 45), got {max_inclination_deg!r}")
    x = _grid(x_start_m, length_m, cell_m)
    rng = np.random.default_rng(seed)
    slope = gaussian_filter1d(rng.standard_normal(x.size - 1), correlation_m / cell_m)
    slope *= np.tan(np.radians(max_inclination_deg)) / np.max(np.abs(slope))
    ramp = np.clip((x[:-1] - x_start_m - 1.0) / 0.5, 0.0, 1.0)  # flat first metre, eased in
    y = np.concatenate(([0.0], np.cumsum(slope * ramp * cell_m)))
    return Terrain.from_fields(x, y, _uniform_soil(x.size, soil))


def crater(rim_soil: Soil, centre_soil: Soil, width_m: float = 4.0, depth_m: float = 0.08,
           centre_x_m: float = 4.0, length_m: float = 40.0, x_start_m: float = -2.0,
           cell_m: float = 0.01) -> Terrain:
    """The shallow crater of Fig 5: a parabolic bowl, stiff rims grading to a soft centre.

    Inside the bowl ``w = 1 - (2 (x - c) / width)^2`` runs from 0 at the rims to 1 at the
    centre; the depth is ``depth * w`` and every soil property blends linearly from
    ``rim_soil`` (w = 0) to ``centre_soil`` (w = 1). Outside, flat rim soil. The rim slope is
    ``4 depth / width`` (4.6 deg for the defaults).
    """
    if not (width_m > 0 and depth_m >= 0):
        raise ValueError("crater width must be > 0 and depth >= 0")
    x = _grid(x_start_m, length_m, cell_m)
    w = np.clip(1.0 - (2.0 * (x - centre_x_m) / width_m) ** 2, 0.0, 1.0)
    soil = {key: (1 - w) * getattr(rim_soil, key) + w * getattr(centre_soil, key)
            for key in SOIL_COLUMNS}
    return Terrain.from_fields(x, -depth_m * w, soil)


def _csv_rows(path: Path, text: str, n_columns: int) -> np.ndarray:
    """The data rows of a CSV terrain as floats, or ValueError naming the first bad row."""
    try:
        with warnings.catch_warnings():     # "input contained no data": refused by the caller
            warnings.simplefilter("ignore", UserWarning)
            return np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2,
                              dtype=float).reshape(-1, n_columns)
    except ValueError:
        pass        # find the row to name (the slow way: only for a bad file)
    for number, line in enumerate(text.splitlines()[1:], start=2):
        cells = line.split("#")[0].strip()
        if not cells:
            continue
        cells = [c.strip() for c in cells.split(",")]
        if len(cells) != n_columns:
            raise ValueError(f"terrain csv {path}: row {number} has {len(cells)} values, the "
                             f"header {n_columns}")
        for name_index, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise ValueError(f"terrain csv {path}: row {number}, column {name_index + 1}: "
                                 f"expected a number, got {cell[:40]!r}") from None
    raise ValueError(f"terrain csv {path}: not a table of numbers")


def from_csv(path: str | Path, default_soil: Soil, cell_m: float = 0.01) -> Terrain:
    """Terrain from a CSV with header ``x,y`` and optional ``k_g,mu_s,mu_c,a,beta`` columns.

    The columns are resampled linearly onto the memory-cell grid; missing soil columns take
    ``default_soil``. Refused with a ValueError naming the file and the row: a file larger
    than ``yaml12.MAX_FILE_BYTES`` (before reading), a header with unknown, repeated or
    missing columns, a value that is not a finite number or outside its soil range, ``x`` not
    strictly increasing, fewer than two rows, and a span of more than :data:`MAX_CELLS` cells.
    """
    path = Path(path)
    try:
        text = read_bounded(path, MAX_FILE_BYTES, f"terrain csv {path}").decode("utf-8")
    except InputError as exc:
        raise ValueError(str(exc)) from None
    except OSError as exc:
        raise ValueError(f"terrain csv {path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"terrain csv {path}: not a text file ({exc.reason} at byte "
                         f"{exc.start})") from None
    header = text.split("\n", 1)[0].strip()
    names = [n.strip() for n in header.split(",")]
    accepted = f"a header with columns x and y, optionally {', '.join(SOIL_COLUMNS)}"
    unknown = [n[:40] for n in names if n not in CSV_COLUMNS]
    if "x" not in names or "y" not in names or unknown or len(set(names)) < len(names):
        what = (f"unknown column {unknown[0]!r}" if unknown else
                "a column repeated" if len(set(names)) < len(names) else "no x or y column")
        raise ValueError(f"terrain csv {path}: row 1: {what}; needs {accepted}")
    rows = _csv_rows(path, text, len(names))
    if rows.shape[0] < 2:
        raise ValueError(f"terrain csv {path}: needs at least 2 rows of x,y, got {rows.shape[0]}")
    columns = dict(zip(names, rows.T))
    for name, values in columns.items():
        accepted_range = range_of(Soil, name) if name in SOIL_COLUMNS else Range()
        ok = np.isfinite(values)
        if accepted_range.lo is not None:
            ok &= values > accepted_range.lo if accepted_range.lo_open else values >= accepted_range.lo
        if accepted_range.hi is not None:
            ok &= values <= accepted_range.hi
        if not ok.all():
            i = int(np.argmin(ok))
            raise ValueError(f"terrain csv {path}: row {i + 2}, column {name}: must be "
                             f"{accepted_range.describe()}, got {float(values[i])!r}")
    if "mu_c" in columns or "mu_s" in columns:
        mu_s = columns.get("mu_s", np.full(rows.shape[0], default_soil.mu_s))
        mu_c = columns.get("mu_c", np.full(rows.shape[0], default_soil.mu_c))
        if np.any(mu_c > mu_s):
            i = int(np.argmax(mu_c > mu_s))
            raise ValueError(f"terrain csv {path}: row {i + 2}: mu_c must be <= mu_s, got "
                             f"{float(mu_c[i])!r} > {float(mu_s[i])!r}")
    xs, ys = columns["x"], columns["y"]
    steps = np.diff(xs)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 1
        raise ValueError(f"terrain csv {path}: row {i + 2}: x must increase strictly, got "
                         f"{float(xs[i])!r} after {float(xs[i - 1])!r}")
    try:
        x = _grid(float(xs[0]), float(xs[-1] - xs[0]), cell_m)
    except ValueError as exc:
        raise ValueError(f"terrain csv {path}: rows 2-{rows.shape[0] + 1}: {exc}") from None
    soil = {key: (np.interp(x, xs, columns[key]) if key in columns
                  else np.full(x.size, getattr(default_soil, key)))
            for key in SOIL_COLUMNS}
    return Terrain.from_fields(x, np.interp(x, xs, ys), soil)


@dataclass(frozen=True)
class TerrainSpec:
    """How to build the terrain: the ``terrain`` section of a scenario (fields by kind)."""

    kind: str = "flat"
    soil: Any = "stiff"
    # Terrain memory is one row per cell: 10 km is 1e6 cells of 1 cm.
    length_m: float = bounded(40.0, 0.0, 1e4, lo_open=True, unit="m")
    x_start_m: float = bounded(-2.0, -1e4, 1e4, unit="m")
    slope_deg: float = bounded(0.0, -45.0, 45.0, unit="deg")
    max_inclination_deg: float = bounded(2.0, 0.0, 45.0, unit="deg")
    seed: int = bounded(0, 0, INT64_MAX)
    correlation_m: float = bounded(0.25, 0.0, 100.0, lo_open=True, unit="m")
    rim_soil: Any = "stiff"
    centre_soil: Any = field(default_factory=lambda: {"k_g": 8e4, "mu_s": 0.5, "mu_c": 0.4,
                                                      "a": 2.0, "beta": 1.0})
    width_m: float = bounded(4.0, 0.0, 1e3, lo_open=True, unit="m")
    depth_m: float = bounded(0.08, 0.0, 100.0, unit="m")
    centre_x_m: float = bounded(4.0, -1e4, 1e4, unit="m")
    path: str = ""

    def __post_init__(self) -> None:
        check(self)


SoilResolver = Callable[[Any, str], Soil]
"""Turns a spec's soil value (preset name or mapping) into a :class:`Soil`, naming its key."""


@dataclass(frozen=True)
class TerrainKind:
    """One entry of :data:`KINDS`.

    Attributes
    ----------
    build : callable
        ``(spec, soil, cell_m) -> Terrain``; raises ValueError for bad values.
    required : tuple of str
        Spec fields that must be set (non-empty) for this kind.
    """

    build: Callable[[TerrainSpec, SoilResolver, float], Terrain]
    required: tuple[str, ...] = ()


KINDS: dict[str, TerrainKind] = {
    "flat": TerrainKind(lambda spec, soil, cell: flat(
        soil(spec.soil, "terrain.soil"), spec.length_m, spec.x_start_m, cell, spec.slope_deg)),
    "rough": TerrainKind(lambda spec, soil, cell: random_rough(
        soil(spec.soil, "terrain.soil"), spec.max_inclination_deg, spec.seed, spec.length_m,
        spec.x_start_m, cell, spec.correlation_m)),
    "crater": TerrainKind(lambda spec, soil, cell: crater(
        soil(spec.rim_soil, "terrain.rim_soil"), soil(spec.centre_soil, "terrain.centre_soil"),
        spec.width_m, spec.depth_m, spec.centre_x_m, spec.length_m, spec.x_start_m, cell)),
    "csv": TerrainKind(lambda spec, soil, cell: from_csv(
        spec.path, soil(spec.soil, "terrain.soil"), cell), required=("path",)),
}
"""Terrain kinds a scenario may name, with their builders."""
