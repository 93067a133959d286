"""The sensor registry: fixed CDR layouts against rclpy's serializer, in both directions."""
import dataclasses

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from monopod_hardware.interface import Reading
from monopod_msgs_py import convert, sensor_registry as reg, topics
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, SENSOR_FIELDS

COVARIANCE = convert.ImuCovariance(accel_variance=(0.0025, 0.0, 0.0025),
                                   gyro_variance=(0.0, 2.5e-5, 0.0))


def _row(rng: np.random.Generator, t: float = 1.234) -> np.ndarray:
    row = rng.normal(size=N_SENSOR_FIELDS) * 10.0
    row[COL["t"]] = t
    return row


def test_the_tick_columns_are_the_registry_s():
    assert SENSOR_FIELDS == reg.TICK_COLUMNS
    assert SENSOR_FIELDS == ("t", "force_axial", "force_lateral", "leg_angle", "leg_length",
                             "leg_angle_rate", "leg_length_rate", "accel_x", "accel_z",
                             "gyro_y")
    assert tuple(s.topic for s in reg.SENSORS) == topics.SENSOR_TOPICS
    assert reg.COMPLETE_MASK == 0b111
    assert set(reg.UNITS) == {*SENSOR_FIELDS, *reg.EXTRAS}
    # The hardware's reading: every tick column but the stamp, and the measured extras.
    assert tuple(f.name for f in dataclasses.fields(Reading)) == reg.HARDWARE_VALUES
    assert reg.HARDWARE_VALUES[-1] == "spring_force"


@pytest.mark.parametrize("seed", range(5))
def test_numpy_encoding_deserializes_to_the_standard_messages(seed):
    """Raw bytes of the encoder -> rclpy deserialize == the message-object path's messages."""
    rng = np.random.default_rng(seed)
    row, effort = _row(rng, t=seed * 0.001 + 0.5), tuple(rng.normal(size=2))
    reference = convert.tick_to_msgs(row, effort, COVARIANCE)
    encoder = reg.TickEncoder({"imu": COVARIANCE.layout_constants()})
    raw = encoder.encode(row, effort)
    assert len(raw) == len(reg.SENSORS)
    for sensor, data, want in zip(reg.SENSORS, raw, reference):
        assert len(data) == sensor.layout.size
        got = deserialize_message(data, sensor.topic.msg_class())
        assert got == want, sensor.key
        assert got.header.frame_id == sensor.topic.frame_id
    # A generic reader sees ordinary messages: the orientation is the identity, unknown.
    imu = deserialize_message(raw[2], topics.IMU.msg_class())
    assert (imu.orientation.w, imu.orientation_covariance[0]) == (1.0, -1.0)


@pytest.mark.parametrize("seed", range(5))
def test_rclpy_serialization_decodes_to_the_same_values(seed):
    rng = np.random.default_rng(100 + seed)
    row = _row(rng, t=12.345 + seed)
    for sensor, decoder, msg in zip(reg.SENSORS, reg.DECODERS,
                                    convert.tick_to_msgs(row, (0.5, 30.0), COVARIANCE)):
        data = serialize_message(msg)
        assert sensor.layout.matches(data), sensor.key
        ns, values = decoder.decode(data)
        assert ns == convert.seconds_to_ns(row[0])
        assert values == tuple(row[COL[c]] for c in sensor.column_names)
        out = np.full(N_SENSOR_FIELDS, np.nan)
        assert decoder.decode_into(data, out) == ns
        cols = [COL[c] for c in sensor.column_names]
        np.testing.assert_array_equal(out[cols], row[cols])
        assert np.isnan(np.delete(out, cols)).all()      # nothing else written


def test_stamps_encode_like_the_message_path():
    encoder = reg.TickEncoder()
    for t in (0.0, 0.001, 2.999, 123.456789, -0.25):
        row = np.zeros(N_SENSOR_FIELDS)
        row[0] = t
        data = encoder.encode(row)[0]
        assert reg.stamp_ns(data) == convert.seconds_to_ns(t)
        msg = deserialize_message(data, topics.FOOT_FORCE.msg_class())
        assert msg.header.stamp == convert.seconds_to_time(t)
    ns = 1_734_000_000_123_456_789           # an epoch stamp, given in ns
    data = encoder.encode(np.zeros(N_SENSOR_FIELDS), stamp_ns=ns)[1]
    assert convert.time_to_ns(deserialize_message(data, topics.JOINT_STATES.msg_class())
                              .header.stamp) == ns
    with pytest.raises(ValueError, match="finite"):
        encoder.encode(np.full(N_SENSOR_FIELDS, np.nan))
    with pytest.raises(ValueError, match="columns"):
        encoder.encode(np.zeros(3))


def test_time_bytes_are_a_clock_message():
    from rosgraph_msgs.msg import Clock
    ns = 7_250_000_001
    assert deserialize_message(reg.time_bytes(ns), Clock).clock == convert.ns_to_time(ns)
    assert reg.time_bytes(ns) == serialize_message(convert.clock_msg(ns / 1e9))


def _foreign(row):
    """The same tick as another driver might send it: other frame ids, joints reversed and
    a third joint, the IMU in a frame of another length."""
    wrench, joints, imu = convert.tick_to_msgs(row, (1.0, 2.0), COVARIANCE)
    wrench.header.frame_id = "load_cell_link"
    joints.name = ["leg_length", "hip_pitch_extra", "leg_angle"]
    joints.position = [joints.position[1], 9.0, joints.position[0]]
    joints.velocity = [joints.velocity[1], 9.0, joints.velocity[0]]
    joints.effort = [2.0, 0.0, 1.0]
    joints.header.frame_id = "x"
    imu.header.frame_id = "imu"
    return wrench, joints, imu


def test_a_foreign_layout_is_refused_by_the_fast_path_and_decoded_in_full():
    row = _row(np.random.default_rng(7))
    for sensor, decoder, msg in zip(reg.SENSORS, reg.DECODERS, _foreign(row)):
        data = serialize_message(msg)
        assert not sensor.layout.matches(data), sensor.key
        assert decoder.decode(data) is None
        out = np.zeros(N_SENSOR_FIELDS)
        assert decoder.decode_into(data, out) is None and not out.any()
        # The full path (what the nodes fall back to) gets the same values.
        ns, values = convert.sensor_values(sensor, deserialize_message(
            data, sensor.topic.msg_class()))
        assert ns == convert.seconds_to_ns(row[0])
        assert values == tuple(row[COL[c]] for c in sensor.column_names)


def test_same_length_strings_of_other_content_and_odd_bytes_are_refused():
    row = _row(np.random.default_rng(8))
    wrench, joints, imu = convert.tick_to_msgs(row, (1.0, 2.0))
    wrench.header.frame_id = "foot_sensoR"              # as long as "foot_sensor"
    joints.name = ["leg_length", "leg_angle"]           # swapped (not the same bytes)
    for decoder, msg in zip(reg.DECODERS, (wrench, joints)):
        assert decoder.decode(serialize_message(msg)) is None
    good = serialize_message(convert.tick_to_msgs(row, (1.0, 2.0))[0])
    decoder = reg.DECODERS[0]
    assert decoder.decode(good) is not None
    assert decoder.decode(good[:-1]) is None               # truncated
    assert decoder.decode(good + b"\0\0\0\0") is None       # longer
    assert decoder.decode(b"\x01\x00" + good[2:]) is None   # big endian
    assert decoder.decode(b"") is None
    # A 2-joint state whose sequences have another count is not the layout.
    joints = convert.tick_to_msgs(row, (1.0, 2.0))[1]
    data = bytearray(serialize_message(joints))
    offset = reg.SENSORS[1].layout.offsets["position[leg_angle]"][0] - 4
    data[offset:offset + 4] = (3).to_bytes(4, "little")
    assert reg.DECODERS[1].decode(bytes(data)) is None


def test_malformed_joint_states_are_refused_by_the_full_path():
    row = _row(np.random.default_rng(9))
    joints = convert.tick_to_msgs(row, (1.0, 2.0))[1]
    joints.name = ["hip", "knee"]
    with pytest.raises(ValueError, match="needs joints"):
        convert.sensor_values(reg.SENSORS[1], joints)


def test_layout_offsets_are_the_cdr_alignment():
    """The documented offsets (docs/contract.md, 'Wire layout')."""
    wrench, joints, imu = (s.layout for s in reg.SENSORS)
    assert (wrench.size, joints.size, imu.size) == (76, 124, 324)
    assert wrench.offsets["header.stamp.sec"] == (4, "i")
    assert wrench.offsets["wrench.force.x"][0] == 28
    assert wrench.offsets["wrench.force.z"][0] == 44
    assert [joints.offsets[f"{a}[{n}]"][0] for a in ("position", "velocity", "effort")
            for n in topics.JOINT_NAMES] == [60, 68, 84, 92, 108, 116]
    assert imu.offsets["angular_velocity.y"][0] == 140
    assert imu.offsets["linear_acceleration.x"][0] == 228
    assert imu.offsets["linear_acceleration.z"][0] == 244
