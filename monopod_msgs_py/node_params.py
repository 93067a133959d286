"""Checked ROS parameters and arguments of every node: the nodes' half of the one validation
mechanism (:mod:`monopod_msgs_py.ranges`).

rclpy's own checks end in tracebacks (``InvalidParameterTypeException`` from deep inside
``declare_parameter``; ``RCLError`` from ``rclpy.init`` for a missing ``--params-file``) and
refuse ``rate:=2`` for a float parameter; worse, rcl silently *drops* a ``-p NODE:NAME:=VALUE``
whose type differs from the params file's value (``-p monopod_control:gravity_mps2:=banana``
over a file's ``3.711``: the node ran on the file's g). Here every parameter is declared with
dynamic typing, the command line's ``-p`` values are re-read (:func:`command_line_value`, the
last one wins as in rcl), and each value is checked by :func:`ranges.coerce` (its type) and
its :class:`~monopod_msgs_py.ranges.Range` (its value), so a wrong value is one line naming
the parameter, the expected type and the accepted range, and integers are accepted where a
float is expected. :class:`Declared` collects a node's parameters so that a key no
declaration names is reported as *unknown* before a required one is reported missing (a
misspelt key in a params file is both).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from monopod_msgs_py import yaml12
from monopod_msgs_py.ranges import KIND_NAMES, Choice, Range, RangeError, check_value, coerce


class ParamError(ValueError):
    """A node argument or parameter is wrong; ``str()`` is one line for the user."""


_TYPE_NAMES = {**KIND_NAMES, list: "a list of strings"}

_COMMAND_LINE: list[tuple[str | None, str, Any]] = []
"""``-p [NODE:]NAME:=VALUE`` of the ROS arguments given to :func:`init_ros`, in order."""


def _parse_command_line(args: list[str] | None) -> list[tuple[str | None, str, Any]]:
    """The ``-p`` / ``--param`` rules of every ``--ros-args`` block, values read as YAML (as
    rcl reads them: ``banana`` and ``'four'`` are strings, ``4`` an integer)."""
    out: list[tuple[str | None, str, Any]] = []
    in_ros, pending = False, False
    for arg in args or []:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-p", "--param"):
            pending = True
        elif pending:
            pending = False
            rule, _, text = arg.partition(":=")
            node, _, name = rule.rpartition(":")
            try:
                value = yaml12.load(text) if text else ""
            except yaml.YAMLError:
                value = text
            out.append((node or None, name, value))
    return out


def _process_arguments(node: Any) -> list[tuple[str | None, str, Any]]:
    """The process's ``-p`` arguments, or none for a node built with
    ``use_global_arguments=False`` (its ``uses_global_arguments`` attribute: rclpy keeps no
    record of it), such as a node hosted in another node's process."""
    return _COMMAND_LINE if getattr(node, "uses_global_arguments", True) else []


def command_line_value(node: Any, name: str, missing: Any = None) -> Any:
    """The last ``-p`` value for ``name`` that applies to ``node`` (``missing`` if none)."""
    names = {node.get_name(), node.get_fully_qualified_name(),
             node.get_fully_qualified_name().lstrip("/"), "/**", "**", "*"}
    value = missing
    for target, key, v in _process_arguments(node):
        if key == name and (target is None or target in names):
            value = v
    return value


def _command_line_names(node: Any) -> set[str]:
    return {key for target, key, _ in _process_arguments(node) if target is None or target in {
        node.get_name(), node.get_fully_qualified_name(),
        node.get_fully_qualified_name().lstrip("/")}}


_NONE = object()


def declare_raw(node: Any, name: str, default: Any, description: str,
                read_only: bool = False) -> Any:
    """Declare ``name`` with dynamic typing; its value as given (params file or ``-p``, the
    command line winning), unchecked. ``default=None``: no default (the value is None unless
    given)."""
    value = node.declare_parameter(name, default, ParameterDescriptor(
        description=description, dynamic_typing=True, read_only=read_only)).value
    given = command_line_value(node, name, _NONE)
    return value if given is _NONE else given


def checked(name: str, value: Any, kind: type, accepted: Range | Choice | None = None) -> Any:
    """``value`` of parameter ``name`` as a ``kind``, within ``accepted``; ParamError if not."""
    try:
        value = coerce(name, value, kind)
        if accepted is not None:
            check_value(name, value, accepted)
    except RangeError as exc:
        raise ParamError(f"parameter {exc}") from None
    return value


def refuse_unknown(node: Any, hint: str = "") -> None:
    """Refuse a parameter given for ``node`` (params file or ``-p``) that it did not declare:
    rclpy keeps undeclared overrides without a word, so a misspelt key would be ignored."""
    given = set(node._parameter_overrides) | _command_line_names(node)
    unknown = sorted(given - set(node._parameters))
    if unknown:
        raise ParamError(f"parameter {unknown[0]}: unknown for {node.get_name()}"
                         + (f" ({hint})" if hint else ""))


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
    value = declare_raw(node, name, default, description)
    expected = _TYPE_NAMES[kind] + (f" {accepted}" if accepted else "")

    def bad() -> ParamError:
        return ParamError(f"parameter {name}: expected {expected}, got {value!r}")

    if kind is list:
        value = [] if value is None else value
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise bad()
        value = list(value)
    else:
        try:
            value = coerce(name, value, kind)
        except RangeError:
            raise bad() from None
        if kind is float and math.isnan(value):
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
    _COMMAND_LINE[:] = _parse_command_line(args)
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


REQUIRED_SECTION_KEYS = ("gravity_mps2", "robot.body_mass_kg", "robot.foot_mass_kg",
                         "robot.leg_rest_length_m", "robot.leg_stiffness_N_per_m",
                         "robot.leg_damping_Ns_per_m", "robot.torque_limit_Nm")
"""What a node acting on the robot cannot guess: the robot and the gravity it runs in."""


def declare_robot_section(node: Any) -> dict[str, Any]:
    """Declare the robot-and-contact section (:mod:`monopod_msgs_py.robot_section`) on
    ``node``; the raw values (None where not given). Check them with
    :func:`robot_section_from` after :func:`refuse_unknown`."""
    from monopod_msgs_py import robot_section
    return {name: declare_raw(node, name, None, f"robot-and-contact section: {name}",
                              read_only=True)
            for name in robot_section.parameter_names()}


def robot_section_from(values: Mapping[str, Any], required: bool = True) -> Any:
    """The :class:`~monopod_msgs_py.robot_section.RobotSection` of declared ``values``.

    Raises
    ------
    ParamError
        A required key missing (``required``: the robot and g), or a value of the wrong type
        or out of range, on one line naming the parameter.
    """
    from monopod_msgs_py import robot_section
    missing = [n for n in REQUIRED_SECTION_KEYS if values.get(n) is None] if required else []
    if missing:
        raise ParamError(f"parameter {missing[0]}: required (the robot and the gravity it "
                         f"runs in; e.g. --params-file share/monopod/config/mars.yaml), "
                         f"missing: {', '.join(missing)}")
    try:
        return robot_section.from_parameters(values)
    except RangeError as exc:
        raise ParamError(f"parameter {exc}") from None
