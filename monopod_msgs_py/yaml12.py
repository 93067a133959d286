"""One YAML loader for every file a user hands us: PyYAML's safe loader with YAML 1.2 floats.

PyYAML implements YAML 1.1, whose float pattern needs a dot and a signed exponent: ``4e5``,
``1e-4`` and ``-3E2`` come back as *strings*, so ``k_g: 4e5`` was refused as "not a number".
YAML 1.2 (core schema) and every other tool people check their files with (ruamel, yq,
rosbag2's yaml-cpp, rcl's parameter parser) read them as floats. :class:`Yaml12Loader` adds
the YAML 1.2 float pattern to the safe loader; everything else stays PyYAML's safe schema.

Examples
--------
>>> from monopod_msgs_py.yaml12 import load
>>> load("k_g: 4e5\\nstick: 1e-4\\nneg: -3E2\\nbig: .inf")
{'k_g': 400000.0, 'stick': 0.0001, 'neg': -300.0, 'big': inf}
"""
from __future__ import annotations

import re
from typing import IO, Any

import yaml

# YAML 1.2 core schema floats (spec 10.3.2), plus PyYAML's own 1.1 spellings which stay valid
# (``1_000.5``, ``1.0e+5``); ints keep their earlier, more specific resolver.
_FLOAT_12 = re.compile(r"""^(?:
    [-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)(?:[eE][-+]?[0-9]+)?
  | [-+]?\.(?:inf|Inf|INF)
  | \.(?:nan|NaN|NAN)
)$""", re.X)


class Yaml12Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that resolves YAML 1.2 float syntax (``4e5``, ``1e-4``) to float."""


# add_implicit_resolver copies the parent's table before changing it: SafeLoader is untouched.
Yaml12Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12,
                                   list("-+0123456789."))


def load(stream: str | bytes | IO[str] | IO[bytes]) -> Any:
    """Parse one YAML document like ``yaml.safe_load``, with YAML 1.2 floats.

    Raises ``yaml.YAMLError`` for malformed YAML and ``UnicodeDecodeError`` is turned into a
    ``yaml.YAMLError`` as well (binary input), so callers need to catch one exception type.
    """
    try:
        return yaml.load(stream, Loader=Yaml12Loader)  # noqa: S506 - a SafeLoader subclass
    except UnicodeDecodeError as exc:
        raise yaml.YAMLError(f"not a text file ({exc.reason} at byte {exc.start})") from None


def load_file(path: Any) -> Any:
    """:func:`load` of a file's contents; binary or non-UTF-8 files raise ``yaml.YAMLError``."""
    with open(path, "rb") as f:
        return load(f.read())
