"""Bring-up: turning a scenario into running things, headless or as a ROS 2 graph.

:mod:`~monopod_bringup.setups` builds the plant and the controller setup of a scenario (the
one place this is done), :mod:`~monopod_bringup.runner` couples them in one process,
:mod:`~monopod_bringup.metrics` measures a run, :mod:`~monopod_bringup.launch` starts the node
graph. ``config/`` holds checked-in params files (installed to ``share/monopod/config``); the
ROS 2 launch file is the repository's ``launch/monopod.launch.py`` (``share/monopod/launch``).
"""
