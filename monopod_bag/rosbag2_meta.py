"""rosbag2's side of a bag: ``metadata.yaml`` (versions 1-9), its file list, its QoS profiles.

What real rosbag2 bags look like (checked on rosbag2's own test resources,
``test/fixtures/rosbag2/``):

* ``metadata.yaml`` has the top key ``rosbag2_bagfile_information``; ``version`` 4-8 from
  Foxy-Iron, 9 from Jazzy. ``files`` exists from version 5, ``custom_data`` from 6,
  ``type_description_hash`` from 7, ``ros_distro`` from 8. ``relative_file_paths`` lists every
  file of a split bag, in recording order (older versions may prefix the bag's own directory).
* QoS profiles (``offered_qos_profiles``: a YAML *string* in the metadata and in each MCAP
  channel's metadata, or an empty string) use the rmw enum *integers* up to version 8
  (``history: 3, reliability: 1``) and their names from version 9 (``history: keep_last``).
  The integer values are rmw's: history 0 system_default, 1 keep_last, 2 keep_all,
  3 unknown; reliability 0 system_default, 1 reliable, 2 best_effort, 3 unknown,
  4 best_available; durability 0 system_default, 1 transient_local, 2 volatile, 3 unknown,
  4 best_available.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from monopod_msgs_py import yaml12
from monopod_msgs_py.topics import QosSpec
from monopod_bag.writer import BagError

MAX_VERSION = 9
DEFAULT_DEPTH = 10  # rmw's default history depth, for "keep_last, depth 0" (= unspecified)

_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_POLICIES = {"history": _HISTORY, "reliability": _RELIABILITY, "durability": _DURABILITY}


def read_metadata(bag_dir: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml``, checked.

    Raises
    ------
    BagError
        Unreadable, binary or malformed file, unknown version or storage, one line.
    """
    meta = bag_dir / "metadata.yaml"
    try:
        data = yaml12.load_file(meta)
    except OSError as exc:
        raise BagError(f"{meta}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid YAML"
        raise BagError(f"{meta}: not a rosbag2 metadata file ({detail})") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{meta}: not a rosbag2 metadata file (no rosbag2_bagfile_information "
                       "mapping)")
    version = info.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise BagError(f"{meta}: version must be a positive integer, got {version!r}")
    if version > MAX_VERSION:
        raise BagError(f"{meta}: metadata version {version} is newer than supported "
                       f"(1-{MAX_VERSION})")
    storage = info.get("storage_identifier")
    if storage != "mcap":
        raise BagError(f"{bag_dir}: storage {storage!r} is not supported (only mcap; "
                       "`ros2 bag convert` converts sqlite3 bags)")
    mode = str(info.get("compression_mode") or "").strip().lower()
    if mode not in ("", "none"):
        raise BagError(f"{bag_dir}: rosbag2 {mode} compression "
                       f"({info.get('compression_format')}) is not supported; MCAP chunk "
                       "compression is (`ros2 bag convert` can rewrite the bag)")
    files = info.get("relative_file_paths")
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise BagError(f"{meta}: relative_file_paths must be a non-empty list of file names")
    return info


def bag_files(bag: str | Path) -> list[Path]:
    """The MCAP files of a bag, in recording order.

    ``bag`` is an ``.mcap`` file, or a directory with ``metadata.yaml`` (its
    ``relative_file_paths``), or a directory without one (a killed recording): its ``*.mcap``
    files in natural order (``x_2`` before ``x_10``).
    """
    path = Path(bag)
    if path.is_file():
        return [path]
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if not path.is_dir():
        raise BagError(f"{path}: not a file or directory")
    if (path / "metadata.yaml").exists():
        info = read_metadata(path)
        # rosbag2 < version 4 stored paths relative to the bag's parent (``bag/bag_0.mcap``).
        files = [path / Path(f).name for f in info["relative_file_paths"]]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{path}: metadata.yaml names {', '.join(missing)}, which "
                           f"{'is' if len(missing) == 1 else 'are'} missing")
        return files
    candidates = sorted(path.glob("*.mcap"), key=_natural)
    if not candidates:
        raise BagError(f"{path}: not a bag (no metadata.yaml and no .mcap file)")
    return candidates


def _natural(path: Path) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def topic_qos_from_metadata(info: dict[str, Any] | None) -> dict[str, list[dict[str, Any]]]:
    """Offered QoS profiles per topic name from a metadata mapping (empty if none)."""
    out: dict[str, list[dict[str, Any]]] = {}
    for entry in (info or {}).get("topics_with_message_count") or []:
        try:
            topic = entry["topic_metadata"]
            out[topic["name"]] = parse_profiles(topic.get("offered_qos_profiles"))
        except (KeyError, TypeError):
            continue
    return out


def parse_profiles(value: Any) -> list[dict[str, Any]]:
    """The list of QoS dicts of an ``offered_qos_profiles`` value (YAML string or list)."""
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = yaml12.load(value)
        except yaml.YAMLError:
            return []
    if not isinstance(value, list):
        return []
    return [p for p in value if isinstance(p, dict)]


def _policy(profile: dict[str, Any], name: str) -> str:
    """One policy of a profile as rmw's name, from an integer (<= v8) or a name (v9)."""
    value = profile.get(name)
    if isinstance(value, bool):
        return "unknown"
    if isinstance(value, int):
        return _POLICIES[name].get(value, "unknown")
    if isinstance(value, str):
        return value.strip().lower()
    return "unknown"


def playback_qos(profiles: list[dict[str, Any]], fallback: QosSpec) -> QosSpec:
    """The QoS to publish a recorded topic with, from the profiles its publishers offered.

    Like ``ros2 bag play`` adapts a recorded offer: a policy is kept when every recorded
    publisher offered it, otherwise the weaker one is used (best effort if any publisher was
    best effort, transient-local only if all were), so the player never promises more than
    the recording had. Unknown, system-default and best-available policies count as the rmw
    defaults (reliable, volatile). Keep-last depth is the largest offered one (0 = unspecified: rmw's 10).
    """
    if not profiles:
        return fallback
    rel = [_policy(p, "reliability") for p in profiles]
    dur = [_policy(p, "durability") for p in profiles]
    hist = [_policy(p, "history") for p in profiles]
    reliability = "best_effort" if "best_effort" in rel else "reliable"
    durability = "transient_local" if all(d == "transient_local" for d in dur) else "volatile"
    history = "keep_all" if hist and all(h == "keep_all" for h in hist) else "keep_last"
    depths = [p.get("depth") for p in profiles]
    depth = max((d for d in depths if isinstance(d, int) and not isinstance(d, bool)
                 and d > 0), default=DEFAULT_DEPTH)
    return QosSpec(reliability=reliability, durability=durability, history=history,
                   depth=depth)
