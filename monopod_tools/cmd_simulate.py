"""``monopod simulate`` (open loop) and ``monopod run`` (closed loop, headless)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from monopod_sim import scenario
from monopod_tools.errors import UsageError
from monopod_tools.outdir import check_free, check_writable


def _open_loop(text: str) -> tuple[float, float]:
    try:
        gamma, tau = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--open-loop takes GAMMA_TD,TAU (rad, N m), got {text!r}") from None
    return gamma, tau


def _load(args: argparse.Namespace) -> scenario.Scenario:
    """The scenario with its overrides, and the output directory, all checked up front."""
    sc = scenario.load(args.scenario)
    if args.duration is not None:
        sc = sc.replace(duration_s=args.duration)     # range-checked as in a file
    check_writable(args.out)
    check_free(args.out, _min_output_bytes(sc, args))
    return sc


def _min_output_bytes(sc: scenario.Scenario, args: argparse.Namespace) -> int:
    """A lower bound of the bytes the run's trajectory file takes: 4 bytes per float64 in
    the compressed npz, 12 characters per value in the CSV (both well below what is
    measured), so a refusal up front is never wrong."""
    from monopod_msgs_py.samples import N_SENSOR_FIELDS
    from monopod_sim import engine
    ticks = int(sc.duration_s * sc.sensors.rate_hz) + 1
    rows = ticks // max(args.truth_every, 1) + 1
    if args.format == "csv":
        return rows * len(engine.TRUTH_FIELDS) * 12
    sensors = 0 if args.no_sensors else ticks * N_SENSOR_FIELDS
    return (rows * len(engine.TRUTH_FIELDS) + sensors) * 4


def _report(result, out: Path, fmt: str) -> int:
    result.write(out, fmt)
    s = result.summary
    keys = ("status", "duration_s", "distance_m", "strides", "mean_speed_mps",
            "actuator_work_abs_J", "cot_abs", "realtime_factor")
    print(json.dumps({k: s.get(k) for k in keys}))
    print(f"wrote {out}/trajectory.{fmt}, strides.csv, summary.json, scenario.yaml")
    return 0 if result.status == "completed" else 1


def _recording(args: argparse.Namespace) -> dict:
    """The runner's recording options from the command line."""
    if args.truth_every < 1:
        raise UsageError(f"--truth-every must be >= 1, got {args.truth_every}")
    return {"truth_every": args.truth_every, "record_sensors": not args.no_sensors}


def _simulate(args: argparse.Namespace) -> int:
    from monopod_bringup.runner import run
    command = _open_loop(args.open_loop)
    sc = _load(args)
    result = run(sc, open_loop=command, **_recording(args))
    return _report(result, Path(args.out), args.format)


def _run(args: argparse.Namespace) -> int:
    from monopod_bringup.runner import run
    sc = _load(args)
    if args.foxglove:
        from monopod_viz.headless_live import serve_run
        result = serve_run(sc, args.foxglove_port, args.foxglove_speed)
    else:
        result = run(sc, **_recording(args))
    code = _report(result, Path(args.out), args.format)
    if args.plot:
        from monopod_tools.plots import plot_run
        print(f"wrote {plot_run(result, Path(args.out))}")
    return code


def _common(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("scenario", help="scenario YAML file or preset name (monopod scenarios)")
    p.add_argument("--out", default=default_out, help="output directory")
    p.add_argument("--format", choices=["npz", "csv"], default="npz",
                   help="trajectory file format")
    p.add_argument("--duration", type=float, help="override duration_s [s]")
    p.add_argument("--truth-every", type=int, default=1, metavar="N",
                   help="keep every N-th tick of the trajectory (and the last); strides and "
                        "summary are computed from what is kept (default 1: all)")
    p.add_argument("--no-sensors", action="store_true",
                   help="leave the sensor ticks out of the trajectory file")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` and ``run``."""
    p = sub.add_parser("simulate", help="open-loop run: fixed touchdown angle and stance "
                                        "torque every stride")
    _common(p, "out/simulate")
    p.add_argument("--open-loop", required=True, metavar="GAMMA_TD,TAU",
                   help="touchdown angle [rad] and stance torque [N m]")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("run", help="closed-loop headless run with the scenario's controller")
    _common(p, "out/run")
    p.add_argument("--plot", action="store_true", help="draw the Fig 4 panels (PNG)")
    p.add_argument("--foxglove", action="store_true",
                   help="serve the run live over the Foxglove WebSocket protocol (127.0.0.1), "
                        "paced to --foxglove-speed x real time; Ctrl-C stops serving")
    p.add_argument("--foxglove-port", type=int, default=8765, help="port (default %(default)s)")
    p.add_argument("--foxglove-speed", type=float, default=1.0,
                   help="sim seconds per wall second (default %(default)s; 0 = unpaced)")
    p.set_defaults(func=_run)
