"""The topic contract and the dataclass <-> message converters."""
import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from monopod_msgs_py import convert, topics
from monopod_msgs_py.samples import (N_SENSOR_FIELDS, SENSOR_FIELDS, StateEstimate,
                                     StrideCommand)


def _tick(k: int, rng: np.random.Generator) -> np.ndarray:
    row = rng.normal(size=N_SENSOR_FIELDS)
    row[0] = k / 1000.0  # tick grid as the architecture defines it
    return row


def test_topic_table_is_consistent():
    names = [t.name for t in topics.ALL_TOPICS]
    assert len(names) == len(set(names))
    assert set(topics.SENSOR_TOPICS) | set(topics.COMMAND_TOPICS) <= set(topics.ALL_TOPICS)
    assert all(t.direction is topics.Direction.SENSOR for t in topics.SENSOR_TOPICS)
    for t in topics.ALL_TOPICS:
        cls = t.msg_class()
        assert f"{cls.__module__.rsplit('._', 1)[0]}.{cls.__name__}" == t.msg_class_path
        assert t.qos.profile().depth == t.qos.depth


def test_sensor_and_command_qos():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    for t in topics.SENSOR_TOPICS:
        p = t.qos.profile()
        assert p.reliability == ReliabilityPolicy.RELIABLE and p.depth == 100
        assert p.durability == DurabilityPolicy.VOLATILE
    p = topics.STRIDE_COMMAND.qos.profile()
    assert p.durability == DurabilityPolicy.TRANSIENT_LOCAL and p.depth == 10


def test_bad_qos_is_rejected():
    with pytest.raises(ValueError, match="reliability"):
        topics.QosSpec(reliability="sometimes", durability="volatile")


@pytest.mark.parametrize("t", [0.0, 0.001, 1.5, 123.456789, -1.7, 59.999, 1e6 + 0.001])
def test_time_round_trip(t):
    stamp = convert.seconds_to_time(t)
    assert 0 <= stamp.nanosec < convert.NS_PER_S
    assert convert.time_to_seconds(stamp) == t


def test_time_negative_and_limits():
    assert (convert.seconds_to_time(-1.7).sec, convert.seconds_to_time(-1.7).nanosec) == \
        (-2, 300_000_000)
    assert convert.time_to_ns(convert.ns_to_time(1_797_168_461_348_812_756)) == \
        1_797_168_461_348_812_756
    with pytest.raises(ValueError, match="finite"):
        convert.seconds_to_time(math.nan)
    with pytest.raises(ValueError, match="int32"):
        convert.seconds_to_time(3e9)


def test_tick_grid_round_trips_exactly():
    ks = np.arange(0, 200_000, 997)
    for k in ks:
        t = k / 1000.0
        assert convert.time_to_seconds(convert.seconds_to_time(t)) == t


def test_sensor_tick_round_trip_exact():
    rng = np.random.default_rng(1)
    for k in range(200):
        row = _tick(k, rng)
        wrench, joints, imu = convert.tick_to_msgs(row, effort=(1.5, -30.0))
        # through the wire format too, as a subscriber sees them
        msgs = [deserialize_message(serialize_message(m), type(m)) for m in (wrench, joints, imu)]
        back = convert.msgs_to_tick(*msgs)
        np.testing.assert_array_equal(back, row)


def test_sensor_message_fields():
    row = np.arange(N_SENSOR_FIELDS, dtype=float) + 1.0
    row[0] = 0.25
    cov = convert.ImuCovariance(accel_variance=(0.01, 0.0, 0.02), gyro_variance=(0.0, 1e-4, 0.0))
    wrench, joints, imu = convert.tick_to_msgs(row, effort=(2.0, 40.0), imu_covariance=cov)
    col = dict(zip(SENSOR_FIELDS, row))
    assert wrench.header.frame_id == topics.FRAME_FOOT_SENSOR
    assert (wrench.wrench.force.z, wrench.wrench.force.x) == (col["force_axial"],
                                                              col["force_lateral"])
    assert list(joints.name) == ["leg_angle", "leg_length"]
    assert list(joints.effort) == [2.0, 40.0]
    assert imu.header.frame_id == topics.FRAME_BASE
    assert imu.orientation_covariance[0] == -1.0
    assert imu.linear_acceleration_covariance[0] == 0.01
    assert imu.linear_acceleration_covariance[8] == 0.02
    assert imu.angular_velocity_covariance[4] == 1e-4
    assert imu.angular_velocity.y == col["gyro_y"]
    assert wrench.header.stamp == joints.header.stamp == imu.header.stamp


def test_joint_order_is_looked_up_by_name():
    row = _tick(3, np.random.default_rng(2))
    wrench, joints, imu = convert.tick_to_msgs(row, effort=(0.0, 0.0))
    joints.name = ["leg_length", "leg_angle"]
    joints.position = list(reversed(joints.position))
    joints.velocity = list(reversed(joints.velocity))
    np.testing.assert_array_equal(convert.msgs_to_tick(wrench, joints, imu), row)


def test_mismatched_stamps_are_rejected():
    rng = np.random.default_rng(3)
    wrench, joints, _ = convert.tick_to_msgs(_tick(1, rng), effort=(0.0, 0.0))
    _, _, imu = convert.tick_to_msgs(_tick(2, rng), effort=(0.0, 0.0))
    with pytest.raises(ValueError, match="share a stamp"):
        convert.msgs_to_tick(wrench, joints, imu)


def test_stride_command_round_trip():
    cmd = StrideCommand(t=1.234, stride=17, touchdown_angle=0.2123456789, stance_torque=-3.25)
    msg = convert.command_to_msg(cmd)
    msg = deserialize_message(serialize_message(msg), type(msg))
    assert convert.msg_to_command(msg) == cmd
    assert list(msg.name) == ["leg_angle", "stride"]
    assert len(msg.velocity) == len(msg.effort) == 2


def test_malformed_stride_command_is_rejected():
    msg = convert.command_to_msg(StrideCommand(0.0, 1, 0.1, -1.0))
    msg.position = [0.1, 1.5]
    with pytest.raises(ValueError, match="whole number"):
        convert.msg_to_command(msg)
    msg.name = ["hip"]
    with pytest.raises(ValueError, match="entries"):
        convert.msg_to_command(msg)


def test_estimate_round_trip():
    est = StateEstimate(t=2.5, x=1.25, y=0.41, vx=0.8, vy=-1.1, in_contact=True)
    msg = convert.estimate_to_odometry(est)
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    assert msg.pose.pose.position.z == est.y and msg.pose.pose.orientation.w == 1.0
    assert convert.odometry_to_estimate(msg, in_contact=True) == est


def test_terrain_normal():
    msg = convert.terrain_to_msg(0.5, 0.1)
    assert math.isclose(math.hypot(msg.vector.x, msg.vector.z), 1.0)
    assert msg.vector.x < 0  # uphill forward tilts the normal backward
    t, slope = convert.msg_to_terrain(msg)
    assert t == 0.5 and math.isclose(slope, 0.1, rel_tol=1e-15)


def test_clock():
    assert convert.clock_msg(0.003).clock.nanosec == 3_000_000


def test_driver_law_is_the_engines():
    """The simulator's engine runs the contract's driver law (monopod_msgs_py.driver)."""
    import numpy as np
    from monopod_msgs_py import driver
    from monopod_msgs_py.samples import COL
    from monopod_sim import engine
    from monopod_sim.params import PlantParams
    params = PlantParams()
    p, d, limit = params.vector(), params.driver, params.robot.torque_limit_Nm
    row = np.zeros(N_SENSOR_FIELDS)
    row[COL["leg_angle"]], row[COL["leg_angle_rate"]] = 0.05, -0.3
    for in_contact in (False, True):
        for cmd in ((0.1, -1.4), (1.0, -20.0), driver.SAFE_COMMAND):
            want = driver.hip_torque(in_contact, *cmd, 0.05, -0.3, d.kp_Nm_per_rad,
                                     d.kd_Nms_per_rad, limit)
            assert engine.driver_torque(row, in_contact, np.array(cmd), p) == want
            assert abs(want) <= limit
