"""What a Foxglove user relies on, checked with Foxglove's own TypeScript libraries
(tools/foxglove_check: @mcap/core, @foxglove/rosmsg2-serialization, @foxglove/ws-protocol,
versions pinned in its package.json): the golden bags decode with no error, log time = header
stamp, each bag spans exactly its run on sim time, /tf_static is there, every topic and message
path of docs/foxglove/monopod-layout.json is in every bag, the layout uses the config keys of
Foxglove's sources (@foxglove/studio-base), and a live server's time broadcasts follow sim
time. Skipped only when node is not installed (issue 20)."""
from __future__ import annotations

import json
import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest
import yaml

from monopod_msgs_py import topics
from monopod_sim import scenario as scenario_mod

from foxglove_client import free_port, headless_server

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "foxglove_check"
LAYOUT = ROOT / "docs" / "foxglove" / "monopod-layout.json"
GOLDEN = ["fig4-mars-rough", "crater-earth", "crater-mars", "crater-moon"]
SCHEMA_FILES = ("util/layout.d.ts", "util/time.d.ts", "panels/Plot/types.d.ts",
                "panels/Plot/internalTypes.d.ts", "panels/ThreeDeeRender/Renderer.d.ts")

pytestmark = pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")


@pytest.fixture(scope="module")
def tool() -> Path:
    """tools/foxglove_check with its pinned packages installed."""
    if not (TOOL / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        subprocess.run(["npm", "install", "--no-audit", "--no-fund"], cwd=TOOL, check=True,
                       timeout=600, capture_output=True)
    return TOOL


@pytest.fixture(scope="module")
def studio_base(tool) -> Path:
    """The pinned @foxglove/studio-base's declaration files (npm pack: the one tarball, not
    its dependency tree)."""
    name, version = next(iter(json.loads((tool / "package.json").read_text())
                              ["schemaSources"].items()))
    dest = tool / "node_modules" / ".schema" / f"studio-base-{version}"
    if not all((dest / "package" / "src" / f).is_file() for f in SCHEMA_FILES):
        dest.mkdir(parents=True, exist_ok=True)
        out = subprocess.run(["npm", "pack", f"{name}@{version}", "--pack-destination",
                              str(dest)], cwd=tool, check=True, timeout=600,
                             capture_output=True, text=True).stdout.split()[-1]
        with tarfile.open(dest / out) as tar:
            members = [tar.getmember(f"package/src/{f}") for f in SCHEMA_FILES]
            tar.extractall(dest, members=members, filter="data")
        (dest / out).unlink()
    return dest / "package"


def _node(tool: Path, *args: str, timeout: float = 600) -> dict:
    done = subprocess.run(["node", *args], cwd=tool, check=True, timeout=timeout,
                          capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("name", GOLDEN)
def test_golden_bag_as_foxglove_reads_it(tool, name):
    bag = ROOT / "bags" / name
    report = _node(tool, "decode.mjs", str(bag / f"{name}_0.mcap"), str(LAYOUT))
    assert report["errors"] == 0 and report["maxSkewNs"] == "0"
    # One time base: the bag spans the run on sim time, from the first tick to the last.
    duration_s = yaml.safe_load((ROOT / "bags" / f"{name}.yaml").read_text())["duration_s"]
    assert (int(report["startNs"]), int(report["endNs"])) == (0, round(duration_s * 1e9))
    counts = report["counts"]
    assert counts[topics.TF_STATIC.name] == 1
    assert report["sample"][topics.TF_STATIC.name] == "foot->foot_sensor"
    assert report["sample"][topics.TF.name] == "odom->base_link, base_link->leg, leg->foot"
    assert counts[topics.DIAGNOSTICS.name] > 0
    layout = report["layout"]
    assert layout["checkedPaths"] >= 6
    assert layout["missingTopics"] == [] and layout["missingPaths"] == [], layout


def test_layout_uses_foxglove_config_keys(tool, studio_base):
    report = _node(tool, "layout.mjs", str(studio_base), str(LAYOUT))
    assert report["titleKey"] == "foxglovePanelTitle" and report["plotConfig"]["title"]
    assert report["problems"] == []
    # The check can fail: the deprecated Plot "title" key the layout used before is refused.
    old = json.loads(LAYOUT.read_text())
    old["configById"]["Plot!speed"]["title"] = "Forward speed [m/s]"
    bad = tool / "node_modules" / ".schema" / "deprecated-layout.json"
    bad.write_text(json.dumps(old))
    assert "Plot!speed: title is deprecated" in _node(tool, "layout.mjs", str(studio_base),
                                                      str(bad))["problems"]


@pytest.mark.timeout(600)
def test_live_time_follows_sim_time(tool):
    from monopod_viz import headless_live
    # 4 s of sim time at 1x. The client starts first and says when its modules are loaded
    # (node's start-up took seconds on a loaded CI machine, and a client that joined after the
    # run saw only the hold's time broadcasts); it then retries every 200 ms until the server
    # listens, and the run starts with the server.
    sc = scenario_mod.load("crater-mars").replace(duration_s=4.0)
    port = free_port()
    client = subprocess.Popen(["node", "live.mjs", f"ws://127.0.0.1:{port}", "120",
                               topics.DIAGNOSTICS.name, topics.STATE_ESTIMATE.name,
                               topics.TF_STATIC.name, topics.JOINT_STATES.name],
                              cwd=tool, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert client.stderr.readline().strip() == "client ready"
        with headless_server(sc, port=port):
            out, err = client.communicate(timeout=300)
    finally:
        if client.poll() is None:
            client.kill()
    assert client.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    times = [int(t) for t in report["times"]]
    assert report["errors"] == 0 and report["monotonic"]
    assert len(times) > 100 and 0 <= min(times) and max(times) <= round(sc.duration_s * 1e9)
    assert {topics.DIAGNOSTICS.name, topics.STATE_ESTIMATE.name, topics.JOINT_STATES.name} \
        <= set(report["counts"])
    assert set(report["channels"]) == {t.name for t in headless_live.SERVED}
