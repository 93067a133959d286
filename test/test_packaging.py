"""Packaging: package.xml declares what the installed code imports, colcon builds the package
(plain and --symlink-install) with the executables and data files where ``ros2 run`` and
``ros2 launch`` look, and the launch file's node logic has working defaults."""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from monopod_bringup import graph_nodes
from monopod_bringup.params_files import BODIES

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("monopod_msgs_py", "monopod_sim", "monopod_control", "monopod_bringup",
            "monopod_bag", "monopod_tools", "monopod_hardware", "monopod_viz")
LAUNCH_FILE = ROOT / "launch" / "monopod.launch.py"
# Import name -> rosdep key. ROS packages are their own keys; Python libraries follow the
# python3-<debian name> convention. A new third-party import fails the test until it is here
# and in package.xml.
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
                "geometry_msgs", "nav_msgs", "rosgraph_msgs", "visualization_msgs",
                "diagnostic_msgs", "ament_index_python", "launch", "launch_ros", "tf2_msgs"}
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "numba": "python3-numba",
               "yaml": "python3-yaml", "zstandard": "python3-zstandard", "mcap": "python3-mcap",
               "matplotlib": "python3-matplotlib", "pandas": "python3-pandas",
               "distributed": "python3-distributed", "dask": "python3-dask",
               "tqdm": "python3-tqdm", "imageio": "python3-imageio", "PIL": "python3-pil",
               "pyarrow": "python3-pyarrow", "foxglove": "python3-foxglove-sdk-pip"}
EXECUTABLES = {"monopod", "monopod_sim", "monopod_control", "monopod_driver", "monopod_record",
               "monopod_play", "monopod_viz", "monopod_foxglove"}


def _installed_sources() -> list[Path]:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    return files + [LAUNCH_FILE]


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_package_xml_declares_every_import():
    imported = set().union(*map(_imports, _installed_sources()))
    third_party = {m for m in imported
                   if m not in sys.stdlib_module_names and m not in PACKAGES
                   and m not in ("__future__",)}
    unmapped = sorted(third_party - ROS_PACKAGES - set(PYTHON_KEYS))
    assert not unmapped, f"map these imports to rosdep keys (and package.xml): {unmapped}"
    needed = {m if m in ROS_PACKAGES else PYTHON_KEYS[m] for m in third_party}
    declared = {e.text for e in ET.parse(ROOT / "package.xml").getroot().iter("exec_depend")}
    assert needed - declared == set(), f"missing exec_depend: {sorted(needed - declared)}"
    assert declared - needed == set(), f"exec_depend nothing imports: {sorted(declared - needed)}"


def test_console_scripts_are_the_documented_executables():
    tree = ast.parse((ROOT / "setup.py").read_text())
    scripts = next(n for n in ast.walk(tree) if isinstance(n, ast.Dict)
                   and any(isinstance(k, ast.Constant) and k.value == "console_scripts"
                           for k in n.keys))
    entries = ast.literal_eval(scripts.values[0])
    assert {e.split(" = ")[0] for e in entries} == EXECUTABLES


@pytest.mark.parametrize("symlink", [False, True], ids=["plain", "symlink-install"])
def test_colcon_build_installs_executables_launch_and_config(tmp_path, symlink):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon-core is pinned in requirements.txt"
    src = tmp_path / "src" / "monopod"
    # The tracked files of the work tree, as a user's checkout holds them.
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for rel in files:
        if (ROOT / rel).is_file() and not rel.startswith(("bags/", "docs/figures/")):
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}")
    cmd = [colcon, "build", "--base-paths", "src"] + (["--symlink-install"] if symlink else [])
    build = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    prefix = tmp_path / "install" / "monopod"
    lib = prefix / "lib" / "monopod"
    assert {p.name for p in lib.iterdir()} >= EXECUTABLES
    for name in EXECUTABLES:
        assert os.access(lib / name, os.X_OK), name
    # The installed executable runs the node: without its robot it refuses on one line.
    ros_env = dict(env, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(tmp_path),
                   ROS_DOMAIN_ID=str(int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40")) + 9),
                   PYTHONPATH=str(next((prefix / "lib").glob("python3*/site-packages"))))
    run = subprocess.run([str(lib / "monopod_driver"), "--ros-args"], env=ros_env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().startswith("monopod_driver: parameter gravity_mps2: "
                                         "required"), run.stderr
    share = prefix / "share" / "monopod"
    assert (share / "package.xml").is_file()
    assert (share / "launch" / "monopod.launch.py").is_file()
    for body in BODIES:
        assert (share / "config" / f"{body}.yaml").is_file(), body
    for rel in (ROOT / "description").glob("*") if (ROOT / "description").is_dir() else ():
        assert (share / "description" / rel.name).exists(), rel.name
    index = tmp_path / "install" / "monopod" / "share" / "ament_index" / "resource_index"
    assert (index / "packages" / "monopod").is_file()          # ros2 run finds the package
    if symlink:
        assert (share / "launch" / "monopod.launch.py").is_symlink()


def test_launch_file_arguments_all_have_defaults():
    tree = ast.parse(LAUNCH_FILE.read_text())
    declared = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "DeclareLaunchArgument"]
    names = {n.args[0].value for n in declared}
    assert names == {"hardware", "params_file", "record", "bag", "foxglove"}
    for call in declared:
        assert any(k.arg == "default_value" for k in call.keywords), call.args[0].value


def test_launch_nodes_by_hardware(tmp_path):
    assert graph_nodes.default_params_file(tmp_path) == str(tmp_path / "config" / "mars.yaml")
    sim = graph_nodes.graph_nodes("sim", record=True, bag="/tmp/b", viz_params_file="/tmp/v.yaml")
    # the viz node runs in the recorder's process, on its sensor subscriptions
    assert [n.executable for n in sim] == ["monopod_record", "monopod_control", "monopod_sim"]
    assert sim[0].parameters == {"output": "/tmp/b", "viz_params_file": "/tmp/v.yaml"} \
        and not sim[0].uses_params_file
    assert sim[-1].ends_run and sim[-1].parameters == {"wait_for_subscribers": 2}
    mock = graph_nodes.graph_nodes("mock", record=False)
    assert [n.executable for n in mock] == ["monopod_viz", "monopod_control", "monopod_driver"]
    assert mock[1].parameters == {"wait_for_command_subscribers": 1}
    assert mock[-1].parameters == {"wait_for_subscribers": 2}
    live = graph_nodes.graph_nodes("sim", record=True, foxglove=True)
    assert [n.executable for n in live] == ["monopod_record", "monopod_foxglove",
                                            "monopod_control", "monopod_sim"]
    assert live[-1].parameters == {"wait_for_subscribers": 3}
    # Every executable the launch file can start is installed.
    assert {n.executable for n in sim + mock} <= EXECUTABLES
    with pytest.raises(ValueError, match="hardware:=real"):
        graph_nodes.graph_nodes("real", record=False)


def test_hardware_package_imports_only_the_contract():
    for path in (ROOT / "monopod_hardware").rglob("*.py"):
        ours = {m for m in _imports(path) if m.startswith("monopod")}
        assert ours <= {"monopod_msgs_py", "monopod_hardware"}, (path.name, ours)
