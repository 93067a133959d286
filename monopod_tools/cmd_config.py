"""``monopod config``: the checked-in params files per body (``monopod_bringup/config``).

``monopod config write [--out DIR]`` regenerates ``earth.yaml``, ``mars.yaml``, ``moon.yaml``
from their presets (:data:`monopod_bringup.params_files.BODIES`); ``monopod config check``
exits 1 naming the files that differ from what the generator writes.
"""
from __future__ import annotations

import argparse

from monopod_bringup import params_files


def _write(args: argparse.Namespace) -> int:
    for path in params_files.write_body_files(args.out):
        print(f"wrote {path}")
    return 0


def _check(args: argparse.Namespace) -> int:
    stale = params_files.stale_body_files(args.dir)
    if stale:
        print(f"stale params files in {args.dir}: {', '.join(f'{b}.yaml' for b in stale)} "
              f"(run: monopod config write --out {args.dir})")
        return 1
    print(f"{len(params_files.BODIES)} params files in {args.dir} are up to date")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``config``."""
    p = sub.add_parser("config", help="write or check the checked-in params files per body")
    verbs = p.add_subparsers(dest="verb", required=True)
    w = verbs.add_parser("write", help="generate <body>.yaml from the presets")
    w.add_argument("--out", default=str(params_files.CONFIG_DIR), help="directory "
                   "(default: the package's config/)")
    w.set_defaults(func=_write)
    c = verbs.add_parser("check", help="exit 1 if a file differs from the generator's")
    c.add_argument("dir", nargs="?", default=str(params_files.CONFIG_DIR))
    c.set_defaults(func=_check)
