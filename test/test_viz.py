"""Seeing the robot: the URDF, the transforms, the viz markers, bag log times and the live
Foxglove server (issue 12)."""
from __future__ import annotations

import math
import os
import threading
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from monopod_msgs_py import topics
from monopod_msgs_py.robot import RobotParams
from monopod_sim import engine, scenario as scenario_mod
from monopod_bringup import launch, runner
from monopod_bag import BagReader
from monopod_msgs_py import msgdef
from monopod_msgs_py.cdr import joint_states, stamp_ns
from monopod_bag import log_time as bag_time
from monopod_viz import description, kinematics
from monopod_viz.tf_stream import Pose, TfPairer, tf_message, transforms_of

from foxglove_client import collect, free_port, headless_server

TR = {name: i for i, name in enumerate(engine.TRUTH_FIELDS)}
# Paper Table 2, as printed (not via RobotParams, which the URDF is generated from).
TABLE2 = {"M": 4.0, "m": 0.5, "L": 0.3, "k": 12000.0, "b": 3.0}
_DOMAIN = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40")) + 20


# -- URDF ----------------------------------------------------------------------------------

def _urdf(robot: RobotParams = RobotParams()) -> tuple[dict, dict]:
    root = ET.fromstring(description.urdf(robot))
    assert root.tag == "robot" and root.get("name") == "monopod"
    return ({link.get("name"): link for link in root.findall("link")},
            {joint.get("name"): joint for joint in root.findall("joint")})


def _mass(link: ET.Element) -> float:
    return float(link.find("inertial/mass").get("value"))


def test_urdf_parses_into_one_tree_with_the_contract_frames():
    links, joints = _urdf()
    assert set(links) == {topics.FRAME_BASE, topics.FRAME_LEG, topics.FRAME_FOOT,
                          topics.FRAME_FOOT_SENSOR}
    parents = {j.find("child").get("link"): j.find("parent").get("link")
               for j in joints.values()}
    assert set(parents) == set(links) - {topics.FRAME_BASE}      # base_link is the one root
    assert parents == {"leg": "base_link", "foot": "leg", "foot_sensor": "foot"}
    # Joint names are the joint_states names, so measured states map onto the model.
    assert {"leg_angle": "revolute", "leg_length": "prismatic"}.items() <= \
        {n: j.get("type") for n, j in joints.items()}.items()
    assert set(topics.JOINT_NAMES) <= set(joints)
    assert joints["foot_sensor_joint"].get("type") == "fixed"


def test_urdf_masses_and_lengths_equal_table2():
    links, joints = _urdf()
    assert _mass(links["base_link"]) == TABLE2["M"] == RobotParams().body_mass_kg
    assert _mass(links["foot"]) == TABLE2["m"] == RobotParams().foot_mass_kg
    assert links["leg"].find("inertial") is None           # leg mass lumped into m
    total = sum(_mass(link) for link in links.values() if link.find("inertial") is not None)
    assert total == pytest.approx(RobotParams().total_mass_kg)
    slide = joints["leg_length"]
    # The leg stretches past rest in flight (no end stop): the limit allows 5 % (URDF comment).
    assert float(slide.find("limit").get("upper")) == pytest.approx(1.05 * TABLE2["L"])
    assert "leg_length may exceed L" in description.urdf()
    assert float(slide.find("dynamics").get("damping")) == TABLE2["b"]
    assert float(joints["leg_angle"].find("limit").get("effort")) == \
        RobotParams().torque_limit_Nm
    assert "k = 12000 N/m" in description.urdf()


def test_urdf_follows_the_robot_parameters():
    robot = RobotParams(body_mass_kg=5.25, foot_mass_kg=0.75, leg_rest_length_m=0.42,
                        leg_damping_Ns_per_m=1.5)
    links, joints = _urdf(robot)
    assert (_mass(links["base_link"]), _mass(links["foot"])) == (5.25, 0.75)
    assert float(joints["leg_length"].find("limit").get("upper")) == pytest.approx(1.05 * 0.42)
    assert float(joints["leg_length"].find("dynamics").get("damping")) == 1.5


@pytest.mark.parametrize("preset", ["crater-earth", "flat-soft"])
def test_urdf_leg_limits_cover_what_the_robot_does(preset):
    """The measured leg length stays inside the prismatic limits (Earth stretches the leg
    most: 0.3032 m measured, above the rest length 0.3 m)."""
    sc = scenario_mod.load(preset).replace(duration_s=6.0)
    _, joints = _urdf(sc.robot)
    limit = joints["leg_length"].find("limit")
    lengths = runner.run(sc).sensors[:, 4]
    assert lengths.max() > sc.robot.leg_rest_length_m          # it does stretch past rest
    assert float(limit.get("lower")) < lengths.min() and lengths.max() < float(limit.get("upper"))


def test_checked_in_urdf_is_the_generated_one():
    path = Path(__file__).resolve().parents[1] / "description" / description.FILE_NAME
    assert path.read_text() == description.urdf(), \
        "regenerate with: python -m monopod_viz.description description/monopod.urdf"


# -- transforms -------------------------------------------------------------------------------

def test_chain_equals_closed_form_and_sensor_axis():
    rng = np.random.default_rng(3)
    for x, z, g, length in rng.uniform([-5, 0, -0.6, 0.2], [5, 1, 0.6, 0.3], size=(50, 4)):
        tf = kinematics.tree(x, z, g, length)
        assert kinematics.origin_in(tf, "odom", "foot") == pytest.approx(
            [*kinematics.foot_position(x, z, g, length)][:1] + [0.0]
            + [kinematics.foot_position(x, z, g, length)[1]], abs=1e-12)
        # foot_sensor +z: from the foot toward the hip, (-sin g, 0, cos g) (docs/contract.md)
        axis = kinematics.lookup(tf, "odom", "foot_sensor")[:3, 2]
        assert axis == pytest.approx([-math.sin(g), 0.0, math.cos(g)], abs=1e-12)
    with pytest.raises(LookupError):
        kinematics.lookup(kinematics.leg(0.1, 0.3), "odom", "foot")
    # /tf carries the moving joints, /tf_static the URDF's fixed one (robot_state_publisher).
    assert [t.child for t in kinematics.moving(0, 0.3, 0.1, 0.3)] == ["base_link", "leg", "foot"]
    assert [(t.parent, t.child) for t in kinematics.fixed()] == [("foot", "foot_sensor")]
    _, joints = _urdf()
    fixed = {j.find("child").get("link") for j in joints.values() if j.get("type") == "fixed"}
    assert fixed == {t.child for t in kinematics.fixed()}


def test_tf_foot_equals_simulator_truth_within_encoder_resolution():
    sc = scenario_mod.load("crater-mars").replace(duration_s=3.0)
    result = runner.run(sc)
    sensors = sc.sensors
    truth, ticks = result.truth, result.sensors
    # A round trip through the wire format: what a TF listener would get.
    errors, stance = [], 0
    for row, meas in zip(truth[::7], ticks[::7]):
        pose = Pose(0, row[TR["x"]], row[TR["y"]], meas[3], meas[4])
        msg = deserialize_message(serialize_message(tf_message(pose)),
                                  type(tf_message(pose)))
        foot = kinematics.origin_in(transforms_of(msg), "odom", "foot")
        errors.append(math.hypot(foot[0] - row[TR["x_ft"]], foot[2] - row[TR["y_ft"]]))
        stance += row[TR["phase"]] != 0
    bound = (sc.robot.leg_rest_length_m * sensors.leg_angle_resolution_rad
             + sensors.leg_length_resolution_m) / 2 + 1e-12
    assert stance > 10                                     # stances and flights both seen
    assert max(errors) <= bound
    assert max(errors) > bound / 20                        # quantization is actually there
    # Sensitivity: the mirrored convention (gamma about +y) misses the truth by far.
    wrong = max(math.hypot(*np.subtract(kinematics.foot_position(r[TR["x"]], r[TR["y"]],
                                                                 -m[3], m[4]),
                                        (r[TR["x_ft"]], r[TR["y_ft"]])))
                for r, m in zip(truth[::7], ticks[::7]))
    assert wrong > 100 * bound


def test_pairer_matches_body_and_joint_states_by_stamp():
    p = TfPairer()
    assert p.add_body(10, 1.0, 0.5) == []                  # joint state not yet in
    assert p.add_joints(5, 0.0, 0.3) == []
    assert p.add_joints(10, 0.1, 0.29) == [Pose(10, 1.0, 0.5, 0.1, 0.29)]
    assert p.add_joints(20, 0.2, 0.28) == []
    assert p.add_body(20, 1.1, 0.5) == [Pose(20, 1.1, 0.5, 0.2, 0.28)]
    # An estimator stamp between ticks takes the newest joint state before it.
    assert p.add_body(15, 1.05, 0.5) == [Pose(15, 1.05, 0.5, 0.1, 0.29)]
    assert p.add_body(30, 1.2, 0.5) == []
    assert p.add_joints(31, 0.3, 0.27) == [Pose(30, 1.2, 0.5, 0.2, 0.28)]


def test_log_time_readers():
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray
    pose = Pose(12_345_678_901, 1.0, 0.4, 0.1, 0.3)
    tf = tf_message(pose)
    assert bag_time.stamp_reader(type(tf))(serialize_message(tf)) == 12_345_678_901
    marker = Marker()
    marker.header.stamp.sec, marker.header.stamp.nanosec = 7, 5
    read = bag_time.stamp_reader(MarkerArray)
    assert read(serialize_message(MarkerArray(markers=[marker]))) == 7_000_000_005
    assert read(serialize_message(MarkerArray())) is None
    assert bag_time.stamp_reader(String)(serialize_message(String(data="x"))) is None


# -- the live graph, its Foxglove server and its bag --------------------------------------

@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """A 3 s lockstep graph with recorder and Foxglove bridge, and what a client saw."""
    sc = scenario_mod.load("crater-mars").replace(duration_s=3.0)
    out = tmp_path_factory.mktemp("viz")
    port = free_port()
    done: dict = {}
    thread = threading.Thread(target=lambda: done.update(codes=launch.launch(
        sc, out, "lockstep", record=True, domain_id=_DOMAIN, foxglove_port=port)[1]))
    thread.start()
    wanted = [topics.TF.name, topics.JOINT_STATES.name, topics.ROBOT_DESCRIPTION.name,
              topics.MARKERS.name, topics.ROBOT_MARKERS.name, topics.TF_STATIC.name,
              topics.DIAGNOSTICS.name]
    try:
        seen = collect(f"ws://127.0.0.1:{port}", wanted, connect_timeout_s=120,
                       listen_s=180, want={topics.TF.name: 150, topics.JOINT_STATES.name: 1500,
                                           topics.MARKERS.name: 30})
    finally:
        thread.join(300)
    return sc, out / "bag", seen, done.get("codes")


@pytest.mark.timeout(600)
def test_live_server_advertises_every_topic_with_its_ros2_schema(live):
    _, _, seen, codes = live
    assert codes and set(codes.values()) == {0}, codes
    assert "time" in seen.server_info["capabilities"]
    by_topic = {ch["topic"]: ch for ch in seen.channels.values()}
    assert set(by_topic) == {t.name for t in topics.ALL_TOPICS}
    for t in topics.ALL_TOPICS:
        ch = by_topic[t.name]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == \
            ("cdr", "ros2msg", t.ros_type)
        assert ch["schema"] == msgdef.full_text(t.ros_type)


@pytest.mark.timeout(600)
def test_live_server_messages_decode(live):
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray
    sc, _, seen, _ = live
    urdf = deserialize_message(seen.messages[topics.ROBOT_DESCRIPTION.name][0][1], String).data
    assert urdf == description.urdf(RobotParams())
    joints = {}
    for log_ns, data in seen.messages[topics.JOINT_STATES.name]:
        ns, angle, length, _, _ = joint_states(data)
        assert log_ns == ns                                 # log time = header stamp
        joints[ns] = (angle, length)
    tfs = seen.messages[topics.TF.name]
    assert len(tfs) >= 100        # of 301: the client subscribes while the graph starts
    matched = 0
    for log_ns, data in tfs:
        msg = deserialize_message(data, TFMessage)
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [
            ("odom", "base_link"), ("base_link", "leg"), ("leg", "foot")]
        stamp = msg.transforms[0].header.stamp
        assert log_ns == stamp.sec * 10**9 + stamp.nanosec
        if log_ns in joints:                                # from the measured joint states
            leg = kinematics.origin_in(transforms_of(msg), "base_link", "foot")
            angle, length = joints[log_ns]
            assert leg == pytest.approx([length * math.sin(angle), 0, -length * math.cos(angle)],
                                        abs=1e-12)
            matched += 1
    assert matched > 50
    markers = deserialize_message(seen.messages[topics.MARKERS.name][-1][1], MarkerArray)
    assert {"terrain", "footprints", "touchdown/actual", "truth/body"} <= \
        {m.ns for m in markers.markers}
    robot = deserialize_message(seen.messages[topics.ROBOT_MARKERS.name][-1][1], MarkerArray)
    assert {"force", "force/scale", "estimate/body", "touchdown/predicted"} <= \
        {m.ns for m in robot.markers}
    static = [deserialize_message(d, TFMessage) for _, d in seen.messages[topics.TF_STATIC.name]]
    assert static and [(t.header.frame_id, t.child_frame_id) for t in static[-1].transforms] == \
        [("foot", "foot_sensor")]
    # The server's time follows sim time: monotonic, never the wall clock (diagnostics are
    # stamped on the run's clock too).
    assert seen.times and seen.times == sorted(seen.times)
    assert max(seen.times) <= round(sc.duration_s * 1e9)
    assert seen.messages[topics.DIAGNOSTICS.name]
    assert all(ns <= round(sc.duration_s * 1e9) for ns, _ in seen.messages[topics.DIAGNOSTICS.name])


@pytest.mark.timeout(600)
def test_bag_holds_description_tf_markers_on_sim_time(live):
    sc, bag, _, _ = live
    n_ticks = round(sc.duration_s * sc.sensors.rate_hz) + 1
    with BagReader(bag) as reader:
        counts = {name: info.message_count for name, info in reader.topics.items()}
        assert counts[topics.ROBOT_DESCRIPTION.name] == 1
        assert counts[topics.TF_STATIC.name] == 1 and counts[topics.SIM_TERRAIN.name] == 1
        assert counts[topics.SIM_FOOTPRINTS.name] > 0
        # One time base: the bag spans the run (every stamp on sim time, diagnostics too).
        assert (reader.start_ns, reader.end_ns) == (0, round(sc.duration_s * 1e9))
        # Exact counts are checked on the golden bags (test_replay): a recorder starved of CPU
        # by a loaded machine can lose samples (make_golden.py retries), so here only the
        # topics, their QoS and the content of what arrived are checked.
        assert 0 < counts[topics.CLOCK.name] <= n_ticks
        assert reader.topics[topics.CLOCK.name].qos[0]["reliability"] == "reliable"
        assert counts[topics.TF.name] > 0
        assert counts[topics.MARKERS.name] > 0 and counts[topics.ROBOT_MARKERS.name] > 0
        assert counts[topics.PREDICTED_TOUCHDOWN.name] > 0
        for m in reader.raw_messages([topics.JOINT_STATES.name, topics.IMU.name,
                                      topics.STRIDE_COMMAND.name]):
            assert m.log_time_ns == stamp_ns(m.data)
        tf_msgs = [(m.log_time_ns, reader.decode(m)) for m in reader.raw_messages([topics.TF.name])]
    # Against the headless run (lockstep = headless, bit for bit): the leg from TF equals the
    # true foot relative to the body within the encoder resolution; the body is estimated.
    result = runner.run(sc)
    rows = {round(t * 1e9): r for t, r in zip(result.truth[:, 0], result.truth)}
    sensors = sc.sensors
    bound = (sc.robot.leg_rest_length_m * sensors.leg_angle_resolution_rad
             + sensors.leg_length_resolution_m) / 2 + 1e-12
    leg_err, body_err = [], []
    estimates = {ns for ns in rows if ns % round(1e9 / topics.ESTIMATE_RATE_HZ) == 0}
    assert {ns for ns, _ in tf_msgs} <= estimates          # one /tf per estimate tick
    for ns, msg in tf_msgs:
        row = rows[ns]
        tf = transforms_of(msg)
        leg = kinematics.origin_in(tf, "base_link", "foot")
        leg_err.append(math.hypot(leg[0] - (row[TR["x_ft"]] - row[TR["x"]]),
                                  leg[2] - (row[TR["y_ft"]] - row[TR["y"]])))
        body = kinematics.origin_in(tf, "odom", "base_link")
        body_err.append(math.hypot(body[0] - row[TR["x"]], body[2] - row[TR["y"]]))
    assert max(leg_err) <= bound
    assert max(body_err) < 0.02                             # estimator error (README: mm)


# -- the headless live view and animation from bags -------------------------------------------

@pytest.mark.timeout(300)
def test_headless_run_is_served_live_and_unchanged():
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage
    from monopod_viz import headless_live
    sc = scenario_mod.load("crater-mars").replace(duration_s=1.5)
    with headless_server(sc, join_s=120) as (port, done):
        seen = collect(f"ws://127.0.0.1:{port}", [topics.TF.name, topics.ROBOT_DESCRIPTION.name,
                                                  topics.MARKERS.name], connect_timeout_s=30,
                       listen_s=60)
    assert [c for c in done["result"].commands] == runner.run(sc).commands
    assert {ch["topic"] for ch in seen.channels.values()} == \
        {t.name for t in headless_live.SERVED}
    urdf = deserialize_message(seen.messages[topics.ROBOT_DESCRIPTION.name][0][1], String).data
    assert urdf == description.urdf(sc.robot)
    assert len(seen.messages[topics.TF.name]) > 50         # paced: the client saw it running
    msg = deserialize_message(seen.messages[topics.TF.name][-1][1], TFMessage)
    assert msg.transforms[-1].child_frame_id == topics.FRAME_FOOT
    # What the graph serves, the estimate and diagnostics included (the layout's plots).
    assert {topics.STATE_ESTIMATE, topics.DIAGNOSTICS, topics.TF_STATIC, topics.SIM_FOOTPRINTS,
            topics.SIM_TERRAIN} <= set(headless_live.SERVED)
    assert seen.times == sorted(seen.times) and max(seen.times) <= round(sc.duration_s * 1e9)


@pytest.mark.timeout(300)
def test_animate_a_bag_alone(live, tmp_path):
    from PIL import Image
    from monopod_bag import BagWriter
    from monopod_tools.cli import main
    _, bag, _, _ = live
    out = tmp_path / "viz.gif"
    assert main(["animate", str(bag), "--out", str(out), "--fps", "4"]) == 0
    with BagReader(bag) as reader:
        stamps = [stamp_ns(m.data) for m in reader.raw_messages([topics.GROUND_TRUTH.name])]
    with Image.open(out) as im:       # one frame per 1/4 s of the poses in the bag
        assert im.n_frames >= 4 * (max(stamps) - min(stamps)) / 1e9 * 0.5 > 1
    # Without /tf and markers (an older or a hardware bag): truth / estimate + joint states.
    slim = tmp_path / "slim"
    keep = [topics.GROUND_TRUTH.name, topics.JOINT_STATES.name, topics.FOOT_FORCE.name]
    with BagReader(bag) as reader, BagWriter(slim) as writer:
        for name in keep:
            info = reader.topics[name]
            writer.add_topic(name, info.ros_type, definition=reader.schema_text(info.ros_type),
                             offered_qos=info.qos)
        for m in reader.raw_messages(keep):
            writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    assert main(["animate", str(slim), "--out", str(tmp_path / "slim.gif"), "--fps", "4"]) == 0
    assert main(["animate", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.gif")]) == 2


def _resolve(msg, path: str):
    """Follow a Foxglove message path (``a.b[0].c``) on an rclpy message."""
    import re
    value = msg
    for name, index in re.findall(r"\.?([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?", path):
        value = getattr(value, name)
        if index:
            value = list(value) + [0.0] * (int(index) + 1)   # arrays are empty by default
            value = value[int(index)]
    return value


def test_foxglove_layout_panels_and_paths_exist():
    import json
    import re
    layout = json.loads((Path(__file__).resolve().parents[1] / "docs" / "foxglove"
                         / "monopod-layout.json").read_text())
    panels = layout["configById"]
    assert {k.split("!")[0] for k in panels} == {"3D", "Plot"}

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    three_d = panels["3D!monopod"]
    assert three_d["followTf"] == topics.FRAME_BASE
    assert set(three_d["topics"]) <= {t.name for t in topics.ALL_TOPICS}
    # Panel titles under Foxglove's global key (the Plot's own "title" is deprecated and
    # Lichtblick ignores it; the key names are checked against Foxglove's sources in
    # test_foxglove_ts.py), each with its unit, as every series label.
    plots = {k: p for k, p in panels.items() if k.startswith("Plot!")}
    assert all("title" not in p for p in panels.values())
    titles = {k: p["foxglovePanelTitle"] for k, p in plots.items()}
    assert all(re.search(r"\[[^\]]+\]$", t) for t in titles.values()), titles
    assert all(word in " ".join(titles.values()).lower() for word in ("speed", "height", "torque"))
    for key, panel in panels.items():
        for path in panel.get("paths", []):
            topic, _, fields = path["value"].partition(".")
            msg = topics.BY_NAME[topic].msg_class()()
            assert isinstance(_resolve(msg, fields), float), path["value"]
            assert path["label"].endswith(titles[key][titles[key].rindex("["):]), path


# -- one clock, the soil truth and the scene drawn from it ----------------------------------

def test_diagnostics_are_stamped_on_the_run_clock_only():
    from monopod_msgs_py import diagnostics
    from monopod_msgs_py.diagnostics import Level, RunClock, Status
    sent = []

    class Pub:
        def publish(self, msg):
            sent.append(msg)
    status = [Status("n: x", Level.OK, "ok")]
    clock = RunClock()                         # a controller before its first tick
    assert not diagnostics.publish(Pub(), clock, status) and not sent
    origin = 1_797_000_000_123_456_789         # an epoch driver
    clock.observe(origin)
    clock.observe(origin - 5)                  # a late tick does not move the clock back
    assert diagnostics.publish(Pub(), clock, status)
    assert (sent[-1].header.stamp.sec, sent[-1].header.stamp.nanosec) == divmod(origin, 10**9)
    assert RunClock(origin_ns=0).now_ns() == 0  # the simulator: sim time from 0


def test_soil_truth_clouds_round_trip_by_field_name():
    from sensor_msgs.msg import PointCloud2
    from monopod_msgs_py.point_cloud import from_cloud, to_cloud
    from monopod_sim import soil_truth
    from monopod_sim.terrain import MEM_I, MEM_YE
    sc = scenario_mod.load("crater-mars").replace(duration_s=4.0)
    from monopod_bringup.setups import build_plant
    plant = build_plant(sc)
    memory = plant.terrain.memory.copy()
    memory[[10, 400], MEM_I] = (1, 2)
    memory[[10, 400], MEM_YE] = (0.004, 0.0075)
    cols = soil_truth.footprint_columns(plant.terrain, memory)
    msg = deserialize_message(serialize_message(to_cloud(5, topics.FRAME_ODOM, cols)), PointCloud2)
    assert [f.name for f in msg.fields] == list(soil_truth.FOOTPRINT_FIELDS)
    assert msg.header.frame_id == "odom" and msg.width == 2
    back = from_cloud(msg)
    assert back["depth_m"] == pytest.approx([0.004, 0.0075], rel=1e-6)
    assert back["x"] == pytest.approx(plant.terrain.x_m[[10, 400]], abs=1e-6)
    assert back["k_g"] == pytest.approx(plant.terrain.table[[10, 400], 1], rel=1e-6)
    with pytest.raises(ValueError, match="depth_m"):
        from_cloud(to_cloud(0, "odom", {"x": [1.0]}), ("depth_m",))
    terrain = from_cloud(to_cloud(0, "odom", soil_truth.terrain_columns(plant.terrain)))
    assert set(terrain) == set(soil_truth.TERRAIN_FIELDS) and len(terrain["x"]) == len(
        plant.terrain.x_m)


def test_scene_draws_each_footprint_to_its_depth_on_a_run_scale():
    from visualization_msgs.msg import Marker
    from monopod_viz import markers
    from monopod_viz.scene import SoilScene
    x = np.arange(0.0, 3.0, 0.01)
    scene = SoilScene({"x": x, "z": 0.1 * x, "k_g": np.full(x.size, 2e5)})
    scene.set_footprints({"x": np.array([1.0, 1.2]), "z": np.array([0.1, 0.12]),
                          "depth_m": np.array([0.002, 0.004])})
    boxes = [m for m in scene.markers(7, (1.1, 0.4), (1.15, 0.12)).markers
             if m.ns == "footprints" and m.type == Marker.CUBE]
    assert [b.scale.z for b in boxes] == pytest.approx([0.002, 0.004])      # true depth
    assert [b.pose.position.z for b in boxes] == pytest.approx([0.099, 0.118])  # surface down
    assert scene.depth_scale_m == 0.004                                     # fitted to the run
    deepest = markers.footprint_rgb([0.004], scene.depth_scale_m)[0]
    assert (boxes[1].color.r, boxes[1].color.g, boxes[1].color.b) == pytest.approx(deepest)
    assert deepest == pytest.approx(markers.DEEP_RGB)
    # Deepening: the same cell deeper in a later message is drawn deeper.
    scene.set_footprints({"x": np.array([1.0, 1.2]), "z": np.array([0.1, 0.12]),
                          "depth_m": np.array([0.006, 0.004])})
    boxes = [m for m in scene.markers(8, (1.1, 0.4), None).markers if m.type == Marker.CUBE]
    assert boxes[0].scale.z == pytest.approx(0.006) and scene.depth_scale_m == 0.006
    legend = [m for m in scene.markers(8, (1.1, 0.4), None).markers if m.ns == "legend/footprints"]
    assert "6.0 mm" in legend[0].text


def test_rviz_config_shows_the_robot_in_odom():
    import yaml
    config = yaml.safe_load((Path(__file__).resolve().parents[1] / "description"
                             / "monopod.rviz").read_text())["Visualization Manager"]
    assert config["Global Options"]["Fixed Frame"] == topics.FRAME_ODOM
    displays = {d["Class"]: d for d in config["Displays"]}
    robot = displays["rviz_default_plugins/RobotModel"]
    assert robot["Description Topic"]["Value"] == topics.ROBOT_DESCRIPTION.name
    assert robot["Description Topic"]["Durability Policy"] == "Transient Local"  # latched URDF
    assert "rviz_default_plugins/TF" in displays
    markers = [d["Topic"]["Value"] for d in config["Displays"]
               if d["Class"] == "rviz_default_plugins/MarkerArray"]
    assert sorted(markers) == sorted([topics.MARKERS.name, topics.ROBOT_MARKERS.name])


@pytest.mark.parametrize("name", ["fig4-mars-rough", "crater-earth", "crater-mars", "crater-moon"])
def test_golden_bag_spans_its_run_in_an_independent_reader(name):
    """One time base (issue 20): read by rosbags, a golden bag starts at the first tick (0)
    and ends at the last (its duration), diagnostics included."""
    import yaml
    from rosbags.highlevel import AnyReader
    root = Path(__file__).resolve().parents[1] / "bags"
    duration_ns = round(yaml.safe_load((root / f"{name}.yaml").read_text())["duration_s"] * 1e9)
    with AnyReader([root / name]) as reader:
        assert (reader.start_time, reader.end_time) == (0, duration_ns + 1)   # end exclusive
        diag = [c for c in reader.connections if c.topic == topics.DIAGNOSTICS.name]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp
                  for c, _, raw in reader.messages(connections=diag)]
        assert stamps and all(0 <= s.sec * 10**9 + s.nanosec <= duration_ns for s in stamps)
        static = [c for c in reader.connections if c.topic == topics.TF_STATIC.name]
        assert static and static[0].msgcount == 1
