"""The one description of the node graph: which nodes run, the params-file section each reads,
and how they are wired (the sensor subscribers the robot's side waits for).

Both launchers are made from it: ``monopod launch`` (:mod:`monopod_bringup.launch`, one process
per :class:`NodeSpec`, each node's section and wiring written into its params file) and the ROS 2
launch file ``launch/monopod.launch.py`` (one ``launch_ros`` ``Node`` per spec: the params file,
then :attr:`NodeSpec.parameters`). Pure Python, so it is tested without the ``launch`` package
(not on PyPI). ``hardware:=sim`` runs the simulator as the robot; ``hardware:=mock`` the template
hardware driver on its mock robot (ros2_control_demos' ``use_mock_hardware`` switch).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

HARDWARE_CHOICES = ("sim", "mock")
DEFAULT_BODY = "mars"
"""``params_file`` default: ``share/monopod/config/mars.yaml`` (the simulator's default body)."""
SIM_NODE, CONTROL_NODE, DRIVER_NODE, VIZ_NODE = (
    "monopod_sim", "monopod_control", "monopod_driver", "monopod_viz")
RECORD_NODE, FOXGLOVE_NODE = "monopod_recorder", "monopod_foxglove"
SECTIONS = (SIM_NODE, CONTROL_NODE, DRIVER_NODE, VIZ_NODE)
"""Nodes with a section in a params file (``config/<body>.yaml`` holds every one)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Attributes
    ----------
    role : str
        The node's part in the graph (``simulator`` names the robot's side, simulator or
        driver; ``controller``, ``viz``, ``recorder``, ``foxglove``): ``monopod launch``'s
        process names.
    executable, name : str
        ``lib/monopod`` executable and node name (= its section in the params file).
    module : str
        The Python module that runs it (``python -m``; what ``monopod launch`` starts).
    uses_params_file : bool
        Whether the node reads its section of the params file.
    parameters : dict
        Graph wiring (after the file: they win).
    sensor_subscriber : bool
        Whether it subscribes to the sensor topics (the robot's side waits for all of them).
    ends_run : bool
        The run ends when this node exits (the robot's side).
    """

    role: str
    executable: str
    name: str
    module: str
    uses_params_file: bool = True
    parameters: dict = field(default_factory=dict)
    sensor_subscriber: bool = False
    ends_run: bool = False


def default_params_file(share_dir: str | Path) -> str:
    """The default ``params_file`` under the package's share directory."""
    return str(Path(share_dir) / "config" / f"{DEFAULT_BODY}.yaml")


def graph_nodes(hardware: str, record: bool, bag: str = "",
                foxglove: bool = False, viz_params_file: str = "") -> list[NodeSpec]:
    """The nodes to start, recorder first and the robot's side last (it waits for the rest);
    the viz node (``monopod_viz``) runs in every graph, the Foxglove bridge with ``foxglove``.

    With a recorder, the viz node runs in the recorder's process (its ``viz_params_file``:
    the viz node's params file ``viz_params_file``; "" runs none), on the sensor messages
    the recorder takes: one delivery of each 1 kHz message to that process instead of one
    to each node, the largest per-tick cost of a graph on a small machine
    (docs/architecture.md, "Realtime mode"). Without one, it is a process of its own.

    Raises
    ------
    ValueError
        ``hardware`` is not one of :data:`HARDWARE_CHOICES`.
    """
    if hardware not in HARDWARE_CHOICES:
        raise ValueError(f"hardware:={hardware}: one of {', '.join(HARDWARE_CHOICES)}")
    if record:
        wiring = {**({"output": bag} if bag else {}), "viz_params_file": viz_params_file}
        nodes = [NodeSpec("recorder", "monopod_record", RECORD_NODE, "monopod_bag.record_node",
                          False, wiring, sensor_subscriber=True)]
    else:
        nodes = [NodeSpec("viz", "monopod_viz", VIZ_NODE, "monopod_viz.node", True,
                          sensor_subscriber=True)]
    if foxglove:
        nodes.append(NodeSpec("foxglove", "monopod_foxglove", FOXGLOVE_NODE,
                              "monopod_viz.bridge_node", False, sensor_subscriber=True))
    # Stride 1 waits for the robot's side and the recorder on the command topic: a bag
    # without it does not replay.
    nodes.append(NodeSpec("controller", "monopod_control", CONTROL_NODE, "monopod_control.node",
                          True, {"wait_for_command_subscribers": 1 + int(record)},
                          sensor_subscriber=True))
    robot = (NodeSpec("simulator", "monopod_sim", SIM_NODE, "monopod_sim.node", ends_run=True)
             if hardware == "sim" else
             NodeSpec("simulator", "monopod_driver", DRIVER_NODE, "monopod_hardware.driver_node",
                      ends_run=True))
    wiring = {"wait_for_subscribers": sensor_subscribers(nodes)}
    nodes.append(replace(robot, parameters=wiring))
    return nodes


def sensor_subscribers(nodes: list[NodeSpec]) -> int:
    """Subscriptions each sensor topic gets in a graph of ``nodes`` (what the robot's side
    waits for before its first tick)."""
    return sum(n.sensor_subscriber for n in nodes)
