"""The nodes' raw (serialized) sensor path with a driver that sends another layout (and the
controller's start-up handshake: stride 1 waits for a subscriber on the command topic).

The controller decodes the registry's fixed layouts from the bytes; a driver with other frame
ids, another joint order or an extra joint must still be understood (the full decode), and a
malformed message refused on one line.
"""
from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import time

import numpy as np
import rclpy
from rclpy.node import Node

from monopod_bringup import launch
from monopod_bringup.params_files import CONFIG_DIR
from monopod_msgs_py import convert, topics
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS
from processes import stop, wait_for_log

N_TICKS = 300


def _foreign(row: np.ndarray, bad_joints: bool) -> tuple:
    wrench, joints, imu = convert.tick_to_msgs(row, (0.0, 0.0))
    wrench.header.frame_id = "left_foot_load_cell"
    imu.header.frame_id = "imu"
    names = ["hip", "knee"] if bad_joints else ["leg_length", "spare", "leg_angle"]
    joints.name = names
    joints.position = [row[COL["leg_length"]], 0.0, row[COL["leg_angle"]]][:len(names)]
    joints.velocity = [row[COL["leg_length_rate"]], 0.0, row[COL["leg_angle_rate"]]][:len(names)]
    joints.effort = [0.0] * len(names)
    return wrench, joints, imu


def test_controller_reads_a_foreign_layout_in_full_and_refuses_malformed(tmp_path):
    env = launch.graph_env(int(os.environ["ROS_DOMAIN_ID"]), tmp_path)
    log_path = tmp_path / "controller.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen(launch.node_command(
            launch.CONTROL_MODULE, "--params-file", str(CONFIG_DIR / "mars.yaml")),
            env=env, stdout=log, stderr=subprocess.STDOUT)
    rclpy.init(args=[])
    node = Node("foreign_driver")
    try:
        qos = dataclasses.replace(topics.SENSOR_QOS, depth=topics.SENSOR_WRITER_DEPTH).profile()
        pubs = [node.create_publisher(t.msg_class(), t.name, qos) for t in topics.SENSOR_TOPICS]
        deadline = time.monotonic() + 120.0
        while min(p.get_subscription_count() for p in pubs) < 1:
            assert time.monotonic() < deadline and proc.poll() is None, log_path.read_text()
            time.sleep(0.05)
        # Sensor readers matched, but no one on the command topic yet: stride 1 waits.
        time.sleep(1.0)
        assert "stride 1 sent" not in log_path.read_text(), log_path.read_text()
        commands = []
        node.create_subscription(topics.STRIDE_COMMAND.msg_class(), topics.STRIDE_COMMAND.name,
                                 commands.append, topics.STRIDE_COMMAND.qos.profile())
        while not commands:
            assert time.monotonic() < deadline and proc.poll() is None, log_path.read_text()
            rclpy.spin_once(node, timeout_sec=0.05)
        assert convert.msg_to_command(commands[0]).stride == 1
        wait_for_log(log_path, "stride 1 sent", 30.0, alive=lambda: proc.poll() is None)
        row = np.zeros(N_SENSOR_FIELDS)
        row[COL["leg_length"]] = 0.3
        for k in range(N_TICKS + 1):
            row[COL["t"]] = k / 1000.0
            row[COL["leg_angle"]] = 0.001 * k
            # the last tick has joints this controller does not know
            for pub, msg in zip(pubs, _foreign(row, bad_joints=k == N_TICKS)):
                pub.publish(msg)
            time.sleep(0.0005)
        for pub in pubs:
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))
        time.sleep(1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        stop(proc, 30)
    text = log_path.read_text()
    processed = re.search(r"processed (\d+) ticks", text)
    assert processed, text
    assert int(processed.group(1)) == N_TICKS, text         # every foreign tick decoded
    assert "malformed /monopod/joint_states message: joint_states needs joints" in text, text
    assert "time base broken" not in text
