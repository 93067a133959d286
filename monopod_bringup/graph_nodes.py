"""Which nodes make up the graph, for the ROS 2 launch file (``launch/monopod.launch.py``).

Pure Python, so the launch file's logic is tested without the ``launch`` package (which is
not on PyPI): the launch file only turns these specs into ``launch_ros`` actions.
``hardware:=sim`` runs the simulator as the robot; ``hardware:=mock`` the template hardware
driver on its mock robot (ros2_control_demos' ``use_mock_hardware`` switch).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

HARDWARE_CHOICES = ("sim", "mock")
DEFAULT_BODY = "mars"
"""``params_file`` default: ``share/monopod/config/mars.yaml`` (the simulator's default body)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Attributes
    ----------
    executable, name : str
        ``lib/monopod`` executable and node name.
    uses_params_file : bool
        Whether the node reads its section of the params file.
    parameters : dict
        Extra parameters (after the file: they win).
    ends_run : bool
        The run ends when this node exits (the robot's side).
    """

    executable: str
    name: str
    uses_params_file: bool = True
    parameters: dict = field(default_factory=dict)
    ends_run: bool = False


def default_params_file(share_dir: str | Path) -> str:
    """The default ``params_file`` under the package's share directory."""
    return str(Path(share_dir) / "config" / f"{DEFAULT_BODY}.yaml")


def graph_nodes(hardware: str, record: bool, bag: str = "") -> list[NodeSpec]:
    """The nodes to start, recorder first and the robot's side last (it waits for the rest);
    the viz node (``monopod_viz``) runs in every graph.

    Raises
    ------
    ValueError
        ``hardware`` is not one of :data:`HARDWARE_CHOICES`.
    """
    if hardware not in HARDWARE_CHOICES:
        raise ValueError(f"hardware:={hardware}: one of {', '.join(HARDWARE_CHOICES)}")
    # Sensor subscribers the robot's side waits for: controller, viz node (+ recorder).
    subscribers = {"wait_for_subscribers": 3 if record else 2}
    nodes = [NodeSpec("monopod_record", "monopod_recorder", False,
                      {"output": bag} if bag else {})] if record else []
    # URDF, /tf and robot markers (its defaults: the Table 2 robot); it subscribes to the
    # sensors once the recorder is on /tf, so the bag has the transforms from the first tick.
    nodes.append(NodeSpec("monopod_viz", "monopod_viz", False,
                          {"wait_for_tf_subscribers": int(record)}))
    nodes.append(NodeSpec("monopod_control", "monopod_control"))
    if hardware == "sim":
        nodes.append(NodeSpec("monopod_sim", "monopod_sim", True, subscribers, ends_run=True))
    else:
        nodes.append(NodeSpec("monopod_driver", "monopod_driver", True, subscribers,
                              ends_run=True))
    return nodes
