"""Message definitions as rosbag2 stores them in MCAP schemas.

rosbag2's MCAP storage writes, per type, the ``.msg`` text followed by each dependency once
(depth first, dependencies of one file in sorted order), each preceded by a line of 80 ``=``
and ``MSG: pkg/Type``. Readers (``rosbags``, ``mcap_ros2``, Foxglove) parse that text to
decode CDR without the ROS packages installed.

The ``.msg`` files are found without ``AMENT_PREFIX_PATH`` (unset in a pip-installed venv):
the ament prefixes if set, then ``sys.prefix``, then the prefixes above the installed Python
message package.
"""
from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import sys
from pathlib import Path

SEPARATOR = "=" * 80
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"})
# A field line starts with its type, optionally an array suffix, then whitespace (comments and
# constants are skipped because '#' cannot start a type and constants have primitive types).
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$")


class DefinitionNotFound(LookupError):
    """No ``.msg`` file for a type in any known share directory."""


def _split(type_name: str) -> tuple[str, str]:
    m = _TYPE_NAME.match(type_name)
    if m is None:
        raise DefinitionNotFound(f"not a message type name: {type_name!r} (want pkg/msg/Type)")
    return m.group(1), m.group(2)


def _candidate_prefixes(package: str) -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py
        prefixes.extend(Path(spec.origin).resolve().parents)
    return prefixes


@functools.cache
def share_dir(package: str) -> Path:
    """The ``share/<package>`` directory holding the package's interface files."""
    for prefix in _candidate_prefixes(package):
        candidate = prefix / "share" / package
        if (candidate / "msg").is_dir():
            return candidate
    raise DefinitionNotFound(f"no share/{package}/msg directory found (searched "
                             "AMENT_PREFIX_PATH, sys.prefix and the Python package's prefix)")


@functools.cache
def msg_text(type_name: str) -> str:
    """Raw text of one ``.msg`` file, ``type_name`` as ``pkg/msg/Type`` or ``pkg/Type``."""
    package, name = _split(type_name)
    path = share_dir(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DefinitionNotFound(f"no definition for {type_name}: {path} missing") from None


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        field_type = m.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


@functools.cache
def full_text(type_name: str) -> str:
    """The concatenated definition rosbag2 stores as the MCAP schema of ``type_name``."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionNotFound(f"definition of {type_name} nests deeper than 50 levels")
        text = msg_text(name)
        out = [text]
        for dep in _dependencies(text, _split(name)[0]):
            if dep not in seen:
                seen.add(dep)
                out.append(f"\n{SEPARATOR}\nMSG: {dep}\n")
                out.append(append(dep, depth + 1))
        return "".join(out)

    return append(type_name, 0)


@functools.cache
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash from the installed ``.json`` description, "" if unknown."""
    package, name = _split(type_name)
    try:
        data = json.loads((share_dir(package) / "msg" / f"{name}.json").read_text())
    except (FileNotFoundError, ValueError, DefinitionNotFound):
        return ""
    full = f"{package}/msg/{name}"
    return next((h["hash_string"] for h in data.get("type_hashes", [])
                 if h.get("type_name") == full), "")
