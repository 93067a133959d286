"""ament_python package `monopod`; builds with colcon on ROS 2 Jazzy and installs with pip."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "monopod"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["monopod_msgs_py*", "monopod_sim*", "monopod_control*",
                                    "monopod_bringup*", "monopod_bag*", "monopod_tools*",
                                    "monopod_hardware*", "monopod_viz*"]),
    package_data={"monopod_sim": ["scenarios/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/config", glob("monopod_bringup/config/*")),
        # Robot description files (URDF and meshes), when the repository has them.
        (f"share/{PACKAGE}/description", glob("description/*")),
    ],
    install_requires=["numpy", "scipy", "numba", "pyyaml"],
    zip_safe=False,
    python_requires=">=3.10",
    description="Monopod x-MP hopping on viscoplastic planetary terrain, as a ROS 2 node graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "monopod = monopod_tools.cli:console",
            "monopod_record = monopod_bag.record_node:main",
            "monopod_play = monopod_bag.play_node:main",
            "monopod_sim = monopod_sim.node:main",
            "monopod_control = monopod_control.node:main",
            "monopod_driver = monopod_hardware.driver_node:main",
            "monopod_viz = monopod_viz.node:main",
            "monopod_foxglove = monopod_viz.bridge_node:main",
        ],
    },
)
