"""Checked ROS parameters and arguments for the tool nodes (recorder, player).

rclpy's own checks end in tracebacks (``InvalidParameterTypeException`` from deep inside
``declare_parameter``; ``RCLError`` from ``rclpy.init`` for a missing ``--params-file``) and
refuse ``rate:=2`` for a float parameter. Here every parameter is declared with dynamic typing
and checked by us, so a wrong value is one line naming the parameter, the expected type and
the accepted range, and integers are accepted where a float is expected.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Callable

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from monopod_msgs_py import yaml12


class ParamError(ValueError):
    """A node argument or parameter is wrong; ``str()`` is one line for the user."""


_TYPE_NAMES = {bool: "a boolean (true/false)", int: "an integer", float: "a number",
               str: "a string", list: "a list of strings"}


def declare(node: Any, name: str, default: Any, description: str, kind: type,
            check: Callable[[Any], bool] | None = None, accepted: str = "") -> Any:
    """Declare ``name`` on ``node`` and return its value, checked.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    name, description : str
        Parameter name and its one-line description.
    default : object
        Default value (``None`` for an empty string list).
    kind : type
        ``bool``, ``int``, ``float`` (ints accepted), ``str`` or ``list`` (of strings).
    check : callable, optional
        Range check on the converted value.
    accepted : str
        The accepted range, for the message (e.g. ``"> 0"``).

    Raises
    ------
    ParamError
        Wrong type or out of range: ``parameter rate: expected a number > 0, got 'abc'``.
    """
    value = node.declare_parameter(
        name, default, ParameterDescriptor(description=description, dynamic_typing=True)).value
    expected = _TYPE_NAMES[kind] + (f" {accepted}" if accepted else "")

    def bad() -> ParamError:
        return ParamError(f"parameter {name}: expected {expected}, got {value!r}")

    if kind is list:
        value = [] if value is None else value
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise bad()
        value = list(value)
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        value = float(value)
        if math.isnan(value):
            raise bad()
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
    elif not isinstance(value, kind):
        raise bad()
    if check is not None and not check(value):
        raise bad()
    return value


def check_ros_argv(argv: list[str] | None, prog: str, doc: str = "") -> None:
    """Refuse arguments a console script of a node does not take (before ``--ros-args``).

    rcl silently reads a bare ``rate:=2`` as a (deprecated) remap rule, so the parameter the
    user meant would be ignored. ``-h`` / ``--help`` prints ``doc`` and exits 0.
    """
    if not argv:
        return
    head = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if head and head[0] in ("-h", "--help"):
        print(f"usage: {prog} --ros-args [-p NAME:=VALUE ...] [--params-file FILE]\n\n"
              f"{doc.strip()}")
        raise SystemExit(0)
    if head:
        hint = f" (parameters: {prog} --ros-args -p {head[0]})" if ":=" in head[0] else ""
        raise ParamError(f"unexpected argument {head[0]!r}{hint}")


def console_main(args: list[str] | None, prog: str, doc: str,
                 run: Callable[[list[str]], int]) -> int:
    """A node's console script: refuse stray arguments (:func:`check_ros_argv`) on one line,
    exit 2, else ``run(argv)``."""
    argv = sys.argv if args is None else args
    try:
        check_ros_argv(argv, prog, doc)
    except ParamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return run(argv)


def init_ros(args: list[str] | None, signal_handlers: bool = True) -> None:
    """``rclpy.init`` with its failures (e.g. a missing ``--params-file``) as ParamError.

    ``signal_handlers=False``: rclpy installs none (the caller handles SIGINT / SIGTERM).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy._rclpy_pybind11 import RCLError
    # Checked here first: rcl would also log its own "[ERROR] ... Failed to parse" line.
    ros = (args or [])[(args or []).index("--ros-args"):] if "--ros-args" in (args or []) else []
    for flag, value in zip(ros, ros[1:] + [None]):
        if flag == "--params-file":
            if value is None or not Path(value).is_file():
                raise ParamError(f"--params-file {value}: no such file")
            try:
                data = yaml12.load_file(value)
            except (OSError, yaml.YAMLError) as exc:
                detail = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid"
                raise ParamError(f"--params-file {value}: not a YAML file ({detail})") from None
            if data is not None and not isinstance(data, dict):  # rcl: two lines, one a log
                raise ParamError(f"--params-file {value}: expected a mapping NODE: "
                                 f"{{ros__parameters: {{NAME: VALUE}}}} at the top level, got "
                                 f"a {type(data).__name__}")
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL
                   if signal_handlers else SignalHandlerOptions.NO)
    except RCLError as exc:
        text = str(exc).split(", at ")[0].replace("failed to initialize rcl: ", "")
        raise ParamError(f"bad ROS arguments: {text}") from None
