"""One YAML loader for every file a user hands us: YAML 1.2 floats, hostile input refused.

Scenarios, sweep specs, params files and bag metadata all go through :func:`load` /
:func:`load_file`. Two things on top of PyYAML's safe loader (libyaml's parser where installed):

* **YAML 1.2 floats.** PyYAML implements YAML 1.1, whose float pattern needs a dot and a
  signed exponent: ``4e5``, ``1e-4`` and ``-3E2`` come back as *strings*, so ``k_g: 4e5`` was
  refused as "not a number". YAML 1.2 (core schema) and every other tool people check their
  files with (ruamel, yq, rosbag2's yaml-cpp, rcl's parameter parser) read them as floats.
* **Bounds**, each refused with :class:`InputError`, one line naming the line of the file and
  the accepted form, before anything is built from the document:
  a file larger than :data:`MAX_FILE_BYTES` (checked before reading); nesting deeper than
  :data:`MAX_DEPTH` (PyYAML composes recursively: 100,000 nested ``[`` were a 3,000-line
  traceback); aliases that expand the document by more than :data:`MAX_ALIAS_NODES` nodes
  ("billion laughs": a few hundred bytes that expand to 10^9 nodes), or refer to themselves;
  a key given twice in one mapping (PyYAML keeps the last silently; ``<<`` merge keys may
  still be overridden); and scalars Python cannot hold (``2001-13-45`` as a date, integers of
  more than 4300 digits).

Examples
--------
>>> from monopod_msgs_py.yaml12 import load
>>> load("k_g: 4e5\\nstick: 1e-4\\nneg: -3E2\\nbig: .inf")
{'k_g': 400000.0, 'stick': 0.0001, 'neg': -300.0, 'big': inf}
"""
from __future__ import annotations

import os
import re
from typing import IO, Any

import numpy as np
import yaml
from yaml.nodes import MappingNode, Node, SequenceNode

MAX_FILE_BYTES = 128 * 1024 ** 2
"""Largest YAML file accepted [bytes] (128 MiB): far above any scenario, spec, params file or
bag metadata, far below what the parsed document would take in memory."""
MAX_DEPTH = 100
"""Deepest nesting of collections accepted (our files nest 2-6 levels)."""
MAX_ALIAS_NODES = 100_000
"""Nodes that aliases (``*name``) may add to a document when expanded."""

_MERGE_TAG = "tag:yaml.org,2002:merge"

# YAML 1.2 core schema floats (spec 10.3.2), plus PyYAML's own 1.1 spellings which stay valid
# (``1_000.5``, ``1.0e+5``); ints keep their earlier, more specific resolver.
_FLOAT_12 = re.compile(r"""^(?:
    [-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)(?:[eE][-+]?[0-9]+)?
  | [-+]?\.(?:inf|Inf|INF)
  | \.(?:nan|NaN|NAN)
)$""", re.X)


class InputError(yaml.YAMLError):
    """A YAML document we refuse; ``str()`` is one line (``line 3: duplicate key 'a' ...``)."""


def _line(node_or_mark: Any) -> int:
    mark = getattr(node_or_mark, "start_mark", node_or_mark)
    return mark.line + 1 if mark is not None else 0


class Yaml12Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """PyYAML's safe loader (libyaml's parser where installed) that resolves YAML 1.2 float
    syntax (``4e5``, ``1e-4``) to float and refuses duplicate keys."""

    def construct_mapping(self, node: Node, deep: bool = False) -> dict:
        if isinstance(node, MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    if key in first:
                        raise InputError(
                            f"line {_line(key_node)}: duplicate key {key!r} (first at line "
                            f"{first[key]}; a key may appear once per mapping)")
                    first[key] = _line(key_node)
                except TypeError:       # unhashable key: PyYAML's own error follows
                    pass
        return super().construct_mapping(node, deep)

    def construct_object(self, node: Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as exc:   # 2001-13-45, 10^5000, ...
            value = node.value if len(node.value) <= 40 else node.value[:37] + "..."
            reason = str(exc).split(":")[0].split(";")[0]
            raise InputError(f"line {_line(node)}: {value!r} cannot be read as "
                             f"{node.tag.rsplit(':', 1)[-1]} ({reason})") from None


# add_implicit_resolver copies the parent's table before changing it: the parent is untouched.
Yaml12Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12,
                                   list("-+0123456789."))


def _nesting_bound(data: bytes) -> int:
    """An upper bound of the document's nesting depth, from the raw bytes (vectorised).

    Flow collections: the running count of unmatched ``[``/``{`` (brackets inside strings
    only make it larger). Block collections: each level starts at a larger column except a
    sequence under a mapping key, so depth <= 2 + the longest run of ``" -?:"`` that starts a
    line.
    """
    a = np.frombuffer(data, dtype=np.uint8)
    if a.size == 0:
        return 0
    step = (np.isin(a, (ord("["), ord("{"))).astype(np.int64)
            - np.isin(a, (ord("]"), ord("}"))))
    flow = int(np.cumsum(step).max(initial=0))
    newline = a == ord("\n")
    starts = np.concatenate(([0], np.flatnonzero(newline) + 1))
    stops = np.flatnonzero(newline | ~np.isin(a, tuple(b" -?:\t")))
    ends = np.append(stops, a.size)[np.searchsorted(stops, starts)]
    return flow + 2 + int((ends - starts).max(initial=0))


def _too_deep(where: Any, how: str = "") -> InputError:
    return InputError(f"line {_line(where)}: collections nested deeper than {MAX_DEPTH} "
                      f"levels{how} (at most {MAX_DEPTH} accepted)")


def _check_depth_by_events(text: str | bytes) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH`, stopping at the first level too deep."""
    depth = 0
    for event in yaml.parse(text, Loader=Yaml12Loader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise _too_deep(event)
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _check_aliases(root: Node) -> None:
    """Refuse aliases that expand the document by more than :data:`MAX_ALIAS_NODES` nodes,
    deepen it past :data:`MAX_DEPTH`, or refer to an enclosing node (recursive)."""
    done: dict[int, tuple[int, int]] = {}   # id(node) -> (expanded nodes, height)
    active: set[int] = set()

    def visit(node: Node, depth: int) -> tuple[int, int]:
        key = id(node)
        if key in active:
            raise InputError(f"line {_line(node)}: an alias refers to the collection that "
                             "contains it (recursive aliases are not accepted)")
        if key not in done:
            active.add(key)
            size, height = 1, 0
            children: list[Node] = []
            if isinstance(node, SequenceNode):
                children = node.value
            elif isinstance(node, MappingNode):
                children = [n for pair in node.value for n in pair]
            for child in children:
                if depth + 1 > MAX_DEPTH:
                    raise _too_deep(child, " through aliases")
                child_size, child_height = visit(child, depth + 1)
                size, height = size + child_size, max(height, child_height + 1)
            active.discard(key)
            done[key] = (size, height)
        size, height = done[key]
        if depth + height > MAX_DEPTH:
            raise _too_deep(node, " through aliases")
        return size, height

    expanded, _ = visit(root, 0)
    if expanded - len(done) > MAX_ALIAS_NODES:
        raise InputError(f"aliases expand the document by {expanded - len(done):.3g} nodes "
                         f"(at most {MAX_ALIAS_NODES} accepted)")


def _one_line(exc: yaml.YAMLError) -> InputError:
    if isinstance(exc, InputError):
        return exc
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        text = f"{where}{exc.problem or 'invalid'}" + (f" ({exc.context})" if exc.context else "")
    else:
        text = str(exc)
    return InputError(" ".join(text.split()))


def load(stream: str | bytes | IO[str] | IO[bytes]) -> Any:
    """Parse one YAML document like ``yaml.safe_load``, with YAML 1.2 floats and the bounds
    of the module docstring.

    Raises
    ------
    InputError
        (a ``yaml.YAMLError``) for malformed, binary or refused input; ``str()`` is one line.
    """
    text = stream.read() if hasattr(stream, "read") else stream
    raw = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    try:
        if _nesting_bound(raw) > MAX_DEPTH:
            _check_depth_by_events(text)
        loader = Yaml12Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            if b"*" in raw:
                _check_aliases(node)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _one_line(exc) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not a text file ({exc.reason} at byte {exc.start})") from None
    except RecursionError:      # a bound above missed a case: still one line
        raise InputError(f"nested too deeply (at most {MAX_DEPTH} levels accepted)") from None


def read_bounded(path: Any, limit: int, what: str = "file") -> bytes:
    """The bytes of ``path``, refused before reading if larger than ``limit`` bytes.

    Raises ``InputError`` (too large) or ``OSError`` (unreadable).
    """
    size = os.stat(path).st_size
    message = f"{what} is {size / 1e6:.4g} MB; at most {limit / 1e6:.4g} MB accepted"
    if size > limit:
        raise InputError(message)
    with open(path, "rb") as f:
        data = f.read(limit + 1)        # a file that grew, or a /proc file of st_size 0
    if len(data) > limit:
        raise InputError(f"{what} is more than {limit / 1e6:.4g} MB; at most "
                         f"{limit / 1e6:.4g} MB accepted")
    return data


def load_file(path: Any) -> Any:
    """:func:`load` of a file at most :data:`MAX_FILE_BYTES` long (checked before reading).

    Raises ``InputError`` (malformed, binary, too large or refused) or ``OSError``.
    """
    return load(read_bounded(path, MAX_FILE_BYTES, "YAML file"))
