"""``monopod sweep SPEC``: a grid of runs over scenario fields, one table row per run.

A SPEC is a YAML file::

    base: crater-earth            # preset name or scenario file (relative to the SPEC)
    set: {duration_s: 18.0}       # optional fixed overrides, dotted paths
    grid:                         # cartesian product; a list or {start, stop, num}
      gravity: {start: 0.5, stop: 12.0, num: 24}
      terrain.soil: [stiff, soft]
    window_m: [0.0, 8.0]          # optional: work and CoT over body x in [from, to]
    out: results.csv              # optional default table (.csv or .parquet), relative to SPEC

Runs are keyed by a hash of their full scenario (and window) and of the installed code: rows
are appended to the table as runs finish, and a rerun skips every key already in it, so an
interrupted sweep resumes where it stopped (and a code change reruns everything). Runs go to a Dask cluster: a LocalCluster on loopback with one single-threaded worker
process per core by default, or an existing scheduler (``--scheduler``); ``--workers 1`` runs
in this process. Runs are sent in batches (``TASKS_PER_WORKER``, ``MAX_BATCH_RUNS``); an
interrupted sweep loses the batches in flight.
"""
from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import io
import itertools
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np
import yaml

from monopod_bringup.metrics import TR, cost_of_transport
from monopod_msgs_py import yaml12
from monopod_sim import scenario as scenario_mod
from monopod_sim.scenario import Scenario, ScenarioError
from monopod_tools.errors import UnreachableError, UsageError

KEY_COLUMN = "run_key"
# Per-run figures after the grid columns, in table order.
RESULT_COLUMNS = (
    "status", "g_mps2", "sim_s", "wall_s", "strides", "distance_m", "x_max_m",
    "mean_speed_mps", "work_abs_J", "work_pos_J", "work_net_J", "cot_abs", "cot_pos",
    "energy_balance_residual_J", "max_abs_speed_error_mps", "max_abs_clearance_error_m",
    "estimate_max_abs_height_error_m",
)
WINDOW_COLUMNS = ("crossed", "window_d_m", "window_t_s", "window_work_abs_J",
                  "window_work_pos_J", "window_cot_abs", "window_cot_pos")
PARTIAL_SUFFIX = ".partial.csv"  # journal of a Parquet table until the sweep completes
# Runs go to the workers in batches: a Dask task costs milliseconds of scheduler time (on the
# machine's own cores for a local cluster), a run ~0.1 s. Enough batches per worker keep the
# end of a sweep balanced; rows still stream to the table batch by batch.
TASKS_PER_WORKER = 8
MAX_BATCH_RUNS = 16


@dataclass(frozen=True)
class SweepSpec:
    """A parsed SPEC (see the module docstring)."""

    base: Scenario
    overrides: dict[str, Any]
    grid: dict[str, list[Any]]
    window_m: tuple[float, float] | None
    out: Path

    def columns(self) -> list[str]:
        """The result table's columns."""
        return [KEY_COLUMN, *self.grid, *RESULT_COLUMNS,
                *(WINDOW_COLUMNS if self.window_m else ())]


MAX_GRID_RUNS = 100_000
"""Most runs one sweep may have (the grid's product, computed before any value is built):
every point is checked (scenario, terrain and plant built) and kept before the first run,
6 ms of CPU and 3.7 kB each (measured), so the bound is ~10 min of checks and ~370 MB; its
runs of 30 s take ~1 h on two workers. Split a larger campaign into several specs."""
SCHEDULER_TIMEOUT_S = 3.0
"""How long ``--scheduler`` may take to answer before the sweep gives up [s]."""
_ADDRESS = re.compile(r"^(?:(?:tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):"
                      r"([0-9]{1,5})$")


def _axis_length(name: str, value: Any) -> int:
    """Number of values of one grid axis, checked without building it."""
    if isinstance(value, dict):
        if set(value) != {"start", "stop", "num"}:
            raise ScenarioError(f"grid.{name}: a range needs exactly start, stop, num")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ScenarioError(f"grid.{name}.num: expected a positive integer, got {num!r}")
        for end in ("start", "stop"):
            v = value[end]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"grid.{name}.{end}: expected a finite number, got {v!r}")
        return num
    if isinstance(value, list) and value:
        return len(value)
    raise ScenarioError(f"grid.{name}: expected a non-empty list or {{start, stop, num}}")


def _axis(name: str, value: Any) -> list[Any]:
    if isinstance(value, dict):
        # Rounded so that grid values (and so run keys) do not depend on float noise.
        return [round(float(v), 9) for v in np.linspace(value["start"], value["stop"],
                                                        value["num"])]
    for v in value:
        if not isinstance(v, (int, float, str, bool)):
            raise ScenarioError(f"grid.{name}: values must be scalars, got {str(v)[:60]}")
    return list(value)


def check_scheduler_address(address: str) -> None:
    """Refuse (UsageError) a ``--scheduler`` that is not ``[tcp://]HOST:PORT``."""
    match = _ADDRESS.match(address)
    if match is None or not 0 < int(match.group(2)) < 65536:
        raise UsageError(f"--scheduler {address!r}: expected a Dask scheduler address "
                         "tcp://HOST:PORT (PORT 1-65535)")


def connect(address: str, timeout_s: float = SCHEDULER_TIMEOUT_S) -> Any:
    """A Dask client of the scheduler at ``address``; UsageError for a malformed address,
    UnreachableError if nothing answers within ``timeout_s``."""
    check_scheduler_address(address)
    from distributed import Client
    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        reason = " ".join(str(exc).split())[:160]
        detail = "" if not reason or reason.startswith("Timed out") else f" ({reason})"
        raise UnreachableError(f"--scheduler {address}: no Dask scheduler answered within "
                               f"{timeout_s:g} s{detail}") from None


def load_spec(path: str | Path) -> SweepSpec:
    """Parse and validate a SPEC file; every grid point is checked before anything runs."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"sweep spec {str(path)!r}: no such file")
    try:
        data = yaml12.load_file(path)  # YAML 1.2 floats; size, nesting, aliases bounded
    except yaml.YAMLError as exc:
        raise ScenarioError(f"sweep spec {path}: invalid YAML ({exc})") from None
    except OSError as exc:
        raise ScenarioError(f"sweep spec {path}: cannot read ({exc.strerror})") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"sweep spec {path}: expected a mapping")
    unknown = sorted(set(data) - {"base", "set", "grid", "window_m", "out"}, key=str)
    if unknown:
        raise ScenarioError(f"{scenario_mod.key_name(unknown[0])}: unknown key; allowed: "
                            "base, set, grid, window_m, out")
    if "base" not in data or "grid" not in data:
        raise ScenarioError("sweep spec needs base and grid")
    base_src = str(data["base"])
    if base_src not in scenario_mod.preset_names() and not Path(base_src).is_absolute():
        base_src = str(path.parent / base_src)
    if not isinstance(data["grid"], dict) or not data["grid"]:
        raise ScenarioError("grid: expected a mapping of dotted paths to values")
    n_runs = math.prod(_axis_length(scenario_mod.key_name(k), v)
                       for k, v in data["grid"].items())
    if n_runs > MAX_GRID_RUNS:
        raise ScenarioError(f"grid: {n_runs:.3g} runs; at most {MAX_GRID_RUNS} accepted in "
                            "one sweep (split it into several specs)")
    overrides = data.get("set") or {}
    if not isinstance(overrides, dict):
        raise ScenarioError("set: expected a mapping of dotted paths to values")
    window = data.get("window_m")
    if window is not None:
        if (not isinstance(window, list) or len(window) != 2
                or not all(isinstance(v, (int, float)) for v in window)
                or not window[0] < window[1]):
            raise ScenarioError(f"window_m: expected [x_from, x_to] with x_from < x_to, "
                                f"got {window!r}")
        window = (float(window[0]), float(window[1]))
    spec = SweepSpec(base=scenario_mod.load(base_src), overrides=dict(overrides),
                     grid={str(k): _axis(scenario_mod.key_name(k), v)
                           for k, v in data["grid"].items()},
                     window_m=window, out=path.parent / str(data.get("out", "results.csv")))
    points(spec)
    return spec


def with_fields(sc: Scenario, values: dict[str, Any]) -> Scenario:
    """A copy of ``sc`` with fields set by dotted path (``terrain.soil``, ``gravity``, ...)."""
    data = sc.to_dict()
    for dotted, value in values.items():
        node = data
        parts = str(dotted).split(".")
        for part in parts[:-1]:
            child = node.get(part) if isinstance(node, dict) else None
            if child is None:
                child = node[part] = {}  # e.g. controller.xmp.*: validated by from_dict
            if not isinstance(child, dict):
                raise ScenarioError(f"{scenario_mod.key_name(dotted)}: "
                                    f"{scenario_mod.key_name(part)} is not a section")
            node = child
        node[parts[-1]] = value
    return scenario_mod.from_dict(data)


def points(spec: SweepSpec) -> list[tuple[dict[str, Any], Scenario]]:
    """Every grid point (grid values, scenario), in grid order."""
    base = with_fields(spec.base, spec.overrides)
    out = []
    for combo in itertools.product(*spec.grid.values()):
        values = dict(zip(spec.grid, combo))
        out.append((values, with_fields(base, values)))
    return out


@functools.cache
def code_version() -> str:
    """Hash of this installation's source: a row computed by other code is not reused."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for package in ("monopod_msgs_py", "monopod_sim", "monopod_control", "monopod_bringup",
                    "monopod_bag", "monopod_tools"):
        for path in sorted((root / package).rglob("*.py")):
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def run_key(sc: Scenario, window_m: tuple[float, float] | None) -> str:
    """Hash of everything that determines a row: the scenario, the window and the code."""
    blob = json.dumps({"scenario": sc.to_dict(), "window_m": window_m,
                       "code": code_version()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def crossing(result: Any, x_from: float, x_to: float) -> dict[str, Any]:
    """Work and CoT (eq 25) while the body moves from ``x_from`` to ``x_to``.

    Counted from the first tick with body x >= x_from to the first with x >= x_to, so every
    gravity is charged for the same distance d = x_to - x_from (to within one tick).
    """
    tr = result.truth
    x = tr[:, TR["x"]]
    i0, i1 = np.flatnonzero(x >= x_from), np.flatnonzero(x >= x_to)
    if not (i0.size and i1.size):
        return {"crossed": False, **{k: math.nan for k in WINDOW_COLUMNS[1:]}}
    i0, i1 = int(i0[0]), int(i1[0])
    d = float(x[i1] - x[i0])
    robot, g = result.scenario.robot, result.scenario.gravity_mps2
    w_abs = float(tr[i1, TR["W_abs"]] - tr[i0, TR["W_abs"]])
    w_pos = float(tr[i1, TR["W_pos"]] - tr[i0, TR["W_pos"]])
    return {"crossed": True, "window_d_m": d,
            "window_t_s": float(tr[i1, TR["t"]] - tr[i0, TR["t"]]),
            "window_work_abs_J": w_abs, "window_work_pos_J": w_pos,
            "window_cot_abs": cost_of_transport(w_abs, robot, g, d),
            "window_cot_pos": cost_of_transport(w_pos, robot, g, d)}


def run_point(scenario: Scenario | dict,
              window_m: tuple[float, float] | None) -> dict[str, Any]:
    """Run one scenario (or its :meth:`Scenario.to_dict`) and return its result figures.

    Module-level so that Dask can ship it to worker processes. A sweep ships the checked
    Scenario itself (it pickles), so a worker does not parse and check it again.
    """
    from monopod_bringup.runner import run
    sc = scenario if isinstance(scenario, Scenario) else scenario_mod.from_dict(scenario)
    # A row needs the ground truth, not the sensor ticks: leaving them out of the result
    # changes no figure and keeps a worker's memory down.
    result = run(sc, record_sensors=False)
    s = result.summary
    tracking = s.get("tracking", {}).get("vs_commanded", {})
    row = {
        "status": result.status, "g_mps2": result.scenario.gravity_mps2,
        "sim_s": s["duration_s"], "wall_s": s["wall_s"], "strides": s["strides"],
        "distance_m": s["distance_m"], "x_max_m": float(result.truth[:, TR["x"]].max()),
        "mean_speed_mps": s["mean_speed_mps"], "work_abs_J": s["actuator_work_abs_J"],
        "work_pos_J": s["actuator_work_positive_J"], "work_net_J": s["actuator_work_net_J"],
        "cot_abs": s["cot_abs"], "cot_pos": s["cot_positive"],
        "energy_balance_residual_J": s["energy_balance_residual_J"],
        "max_abs_speed_error_mps": tracking.get("max_abs_speed_error_mps"),
        "max_abs_clearance_error_m": tracking.get("max_abs_clearance_error_m"),
        "estimate_max_abs_height_error_m": s.get("estimate_error", {}).get(
            "max_abs_height_m"),
    }
    if window_m is not None:
        row.update(crossing(result, *window_m))
    return row


class ResultTable:
    """The append-only CSV a sweep writes as runs finish (the table itself, or the journal
    of a Parquet table)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        self.journal = path if path.suffix == ".csv" else Path(str(path) + PARTIAL_SUFFIX)
        if path.suffix not in (".csv", ".parquet"):
            raise ScenarioError(f"sweep output {path}: extension must be .csv or .parquet")

    def done_keys(self) -> set[str]:
        """Keys of the runs already in the table (journal and, for Parquet, the file)."""
        keys = {row[KEY_COLUMN] for row in self._journal_rows()}
        if self.path.suffix == ".parquet" and self.path.is_file():
            import pandas as pd
            keys |= set(pd.read_parquet(self.path, columns=[KEY_COLUMN])[KEY_COLUMN])
        return keys

    def _journal_rows(self) -> list[dict[str, str]]:
        if not self.journal.is_file() or self.journal.stat().st_size == 0:
            return []
        with self.journal.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader)
            if header != self.columns:
                raise ScenarioError(f"{self.journal}: its columns are not this sweep's "
                                    f"(another spec?); choose another --out")
            # A row cut short by a kill mid-write is dropped (that run is redone).
            return [dict(zip(header, r)) for r in reader if len(r) == len(header)]

    def append(self, row: dict[str, Any]) -> None:
        """Write one finished run (one write call, flushed, so a kill loses at most it)."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        new = not self.journal.is_file() or self.journal.stat().st_size == 0
        if new:
            self.journal.parent.mkdir(parents=True, exist_ok=True)
            writer.writerow(self.columns)
        elif not _ends_with_newline(self.journal):
            buf.write("\n")  # close a row cut short by a kill, so it stays a separate bad row
        writer.writerow(["" if row.get(c) is None else row[c] for c in self.columns])
        with self.journal.open("a", newline="") as f:
            f.write(buf.getvalue())
            f.flush()

    def finish(self) -> "Any":
        """The complete table as a DataFrame; a Parquet table absorbs its journal."""
        import pandas as pd
        frames = []
        rows = self._journal_rows()
        if rows:
            buf = io.StringIO()
            writer = csv.DictWriter(buf, self.columns, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
            buf.seek(0)
            frames.append(pd.read_csv(buf))
        if self.path.suffix == ".parquet":
            if self.path.is_file():
                frames.insert(0, pd.read_parquet(self.path))
            table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
                columns=self.columns)
            table.to_parquet(self.path, index=False)
            self.journal.unlink(missing_ok=True)
            return table
        return frames[0] if frames else pd.DataFrame(columns=self.columns)


def _ends_with_newline(path: Path) -> bool:
    with path.open("rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1) == b"\n"


def local_cluster(workers: int | None = None) -> Any:
    """A Dask LocalCluster on loopback only: one single-threaded worker process per core
    (the kernels hold the GIL) and no dashboard; its health endpoint takes a free port."""
    from distributed import LocalCluster
    return LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                        processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                        scheduler_kwargs={"dashboard": False})


def _serial(jobs: list[tuple[str, Scenario]], window: Any) -> Iterator[tuple[str, dict]]:
    for key, data in jobs:
        # Looked up at call time so tests can interpose on run_point.
        yield key, globals()["run_point"](data, window)


def run_points(batch: list[tuple[str, Scenario]],
               window_m: tuple[float, float] | None) -> list[tuple[str, dict[str, Any]]]:
    """:func:`run_point` over a batch of ``(key, scenario)``: one Dask task."""
    return [(key, run_point(data, window_m)) for key, data in batch]


def batches(jobs: list, workers: int) -> list[list]:
    """``jobs`` cut in order into ``TASKS_PER_WORKER`` tasks per worker (so the last ones
    still balance) of nearly equal size, more when a task would exceed ``MAX_BATCH_RUNS``."""
    n = len(jobs)
    n_tasks = max(math.ceil(n / MAX_BATCH_RUNS), min(n, TASKS_PER_WORKER * workers))
    bounds = [round(i * n / n_tasks) for i in range(n_tasks + 1)] if n else [0]
    return [jobs[a:b] for a, b in zip(bounds, bounds[1:])]


def _dask(jobs: list[tuple[str, Scenario]], window: Any, workers: int | None,
          scheduler: Any) -> Iterator[tuple[str, dict]]:
    from distributed import Client, as_completed
    if scheduler is not None and not isinstance(scheduler, str):
        client, cluster = scheduler, None             # the caller's client: left open
    elif scheduler:
        client, cluster = connect(scheduler), None
    else:
        cluster = local_cluster(workers)
        client = Client(cluster)
    try:
        # all workers (the default lists 5); none yet (a remote cluster still starting): 1
        n_workers = max(1, len(client.scheduler_info(n_workers=-1).get("workers", {})))
        futures = [client.submit(run_points, batch, window,
                                 key=f"monopod-runs-{batch[0][0]}-{len(batch)}", pure=False)
                   for batch in batches(jobs, n_workers)]
        for future in as_completed(futures):
            yield from future.result()
    finally:
        if client is not scheduler:
            client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(spec: SweepSpec, out: str | Path | None = None, workers: int | None = None,
              scheduler: Any = None, progress: bool = True,
              on_row: Callable[[dict], None] | None = None) -> Any:
    """Run every grid point not yet in the table and return the full table.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out : str or Path, optional
        Result table (.csv or .parquet); default ``spec.out``.
    workers : int, optional
        Local worker processes (default: all cores); 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Address of an existing Dask scheduler (overrides ``workers``; :func:`connect`), or a
        client of one (left open).
    progress : bool
        Show a tqdm progress bar.
    on_row : callable, optional
        Called with each finished row (after it is written).

    Returns
    -------
    pandas.DataFrame
        One row per grid point run so far, in completion order.
    """
    from tqdm import tqdm
    table = ResultTable(Path(out) if out is not None else spec.out, spec.columns())
    done = table.done_keys()
    todo: dict[str, tuple[dict, Scenario]] = {}
    for values, sc in points(spec):
        key = run_key(sc, spec.window_m)
        if key not in done:
            todo.setdefault(key, (values, sc))
    n_all = len(done) + len(todo)
    jobs = [(key, sc) for key, (_, sc) in todo.items()]
    results: Iterable[tuple[str, dict]]
    if scheduler is None and workers == 1:
        results = _serial(jobs, spec.window_m)
    else:
        results = _dask(jobs, spec.window_m, workers, scheduler) if jobs else ()
    with tqdm(total=n_all, initial=n_all - len(todo), unit="run", desc="sweep",
              disable=not progress) as bar:
        for key, figures in results:
            row = {KEY_COLUMN: key, **todo[key][0], **figures}
            table.append(row)
            if on_row is not None:
                on_row(row)
            bar.update()
    return table.finish()


def _cli(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    # The scheduler first: an unreachable one fails in seconds, before the grid is checked.
    client = connect(args.scheduler) if args.scheduler is not None else None
    try:
        spec = load_spec(args.spec)
        table = run_sweep(spec, args.out, args.workers, client, not args.no_progress)
    finally:
        if client is not None:
            client.close()
    out = Path(args.out) if args.out else spec.out
    failed = table[table["status"] != "completed"]
    print(f"wrote {out}: {len(table)} runs, {len(failed)} not completed")
    for _, row in failed.iterrows():
        grid = ", ".join(f"{k}={row[k]}" for k in spec.grid)
        print(f"  {grid}: {row['status']} at x = {row['x_max_m']:.2f} m")
    return 0 if failed.empty else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = sub.add_parser("sweep", help="run a grid of scenarios (resumable) into one table")
    p.add_argument("spec", help="sweep SPEC YAML (base scenario, grid of dotted fields)")
    p.add_argument("--out", help="result table .csv or .parquet (default: the SPEC's out)")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores; "
                                               "1 = in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster (e.g. tcp://10.0.0.5:8786)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli)
