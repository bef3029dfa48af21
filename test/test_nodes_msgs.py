"""numpy <-> message conversions roundtrip, in memory and through CDR (rclpy serialization)."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray

from pistontribo_ros import layouts
from pistontribo_ros.nodes import _msgs as M

pytestmark = pytest.mark.ros


def test_record_roundtrip_keeps_every_field_exactly():
    vals = {k: float(i) * 1.1e-7 + 0.3 for i, k in enumerate(layouts.REACTION_FIELDS)}
    msg = deserialize_message(serialize_message(M.record_msg(layouts.REACTION_FIELDS, vals)),
                              Float64MultiArray)
    assert msg.layout.dim[0].label == ",".join(layouts.REACTION_FIELDS)
    assert msg.layout.dim[0].size == len(layouts.REACTION_FIELDS)
    assert M.record_from_msg(msg, layouts.REACTION_FIELDS) == vals
    with pytest.raises(ValueError):
        M.record_from_msg(msg, layouts.STATE_FIELDS)
    with pytest.raises(KeyError):
        M.record_msg(layouts.STATE_FIELDS, {"step": 1.0})


def test_image_32fc1_roundtrip_and_layout():
    a = np.random.default_rng(1).normal(size=(37, 11)) * 1e6
    msg = deserialize_message(serialize_message(M.image_msg(a, M.stamp_from_time_s(2.5e-4), "major")),
                              Image)
    assert (msg.height, msg.width, msg.step, msg.encoding) == (37, 11, 44, "32FC1")
    assert msg.header.frame_id == "major"
    assert M.ns_from_stamp(msg.header.stamp) == layouts.sim_time_ns(2.5e-4)
    np.testing.assert_array_equal(M.image_to_array(msg), a.astype(np.float32).astype(np.float64))


def test_full_precision_field_roundtrip_is_exact():
    a = np.random.default_rng(2).normal(size=(20, 6))
    msg = deserialize_message(serialize_message(M.f64_field_msg(a, 17, -1.25e-3)), Float64MultiArray)
    b, step, t = M.f64_field_from_msg(msg)
    assert step == 17 and t == -1.25e-3
    np.testing.assert_array_equal(a, b)


def test_clock_pressure_joint_state_and_stamps():
    assert M.ns_from_stamp(M.clock_msg(3_000_000_123).clock) == 3_000_000_123
    fp = M.fluid_pressure_msg(1.2e7, M.stamp_from_ns(5), "cylinder")
    assert fp.fluid_pressure == 1.2e7 and fp.header.frame_id == "cylinder"
    js = M.joint_state_msg(["crank"], [1.0], [1885.0], stamp=M.stamp_from_ns(7))
    assert list(js.position) == [1.0] and list(js.velocity) == [1885.0]
    with pytest.raises(ValueError):
        M.stamp_from_ns(-1)
    assert layouts.time_s_from_ns(layouts.sim_time_ns(-5e-4)) == pytest.approx(-5e-4, abs=1e-12)


def test_every_suite_topic_has_an_importable_type_and_a_qos():
    for topic, tname in layouts.suite_topics().items():
        assert M.msg_class(tname) is not None
        assert M.topic_qos(topic).reliability.name == "RELIABLE"
    assert M.topic_qos(layouts.RUN_INFO).durability.name == "TRANSIENT_LOCAL"
    assert M.topic_qos(layouts.side_topic("major", "grid")).durability.name == "TRANSIENT_LOCAL"
