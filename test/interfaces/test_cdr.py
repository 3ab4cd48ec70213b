"""interfaces.cdr against rclpy.serialization: what we pack, rclpy decodes to the same values;
what rclpy serializes in our layout, we decode; other layouts are left to the general path."""
import math

import pytest
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import FluidPressure
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from eha_ftc_ros.interfaces import cdr
from eha_ftc_ros.interfaces.topics import FRAME_ID

NS = 1_000_000_000
STAMPS = [0, 1_000_000, 25_000_000_000, (2**31 - 1) * NS + NS - 1, -NS, -1]  # incl. the int32 edge, negative
VALUES = [0.0, -0.0, 1.5e-308, 1e308, -123.456, math.inf, -math.inf, math.nan]


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def stamp_ns(m):
    return m.header.stamp.sec * NS + m.header.stamp.nanosec


@pytest.mark.parametrize("ns", STAMPS)
@pytest.mark.parametrize("v", VALUES)
def test_vec3_round_trip(ns, v):
    m = deserialize_message(cdr.encode_vec3(ns, v, -1.0, 2e7), Vector3Stamped)
    assert stamp_ns(m) == ns and m.header.frame_id == FRAME_ID
    assert same(m.vector.x, v) and m.vector.y == -1.0 and m.vector.z == 2e7
    back = cdr.decode_vec3(serialize_message(m))
    assert back[0] == ns and same(back[1], v) and back[2:] == (-1.0, 2e7)


@pytest.mark.parametrize("ns", STAMPS)
@pytest.mark.parametrize("p", VALUES)
def test_fluid_pressure_round_trip(ns, p):
    m = deserialize_message(cdr.encode_fluid(ns, p), FluidPressure)
    assert stamp_ns(m) == ns and m.header.frame_id == FRAME_ID and same(m.fluid_pressure, p) and m.variance == 0.0
    back = cdr.FLUID.decode(serialize_message(m))
    assert back[0] == ns and same(back[1], p) and back[2] == 0.0


@pytest.mark.parametrize("ns", STAMPS)
@pytest.mark.parametrize("u", VALUES)
def test_pump_round_trip(ns, u):
    m = deserialize_message(cdr.encode_pump(ns, u), JointState)
    assert stamp_ns(m) == ns and list(m.name) == ["pump"] and m.header.frame_id == FRAME_ID
    assert len(m.position) == 0 and len(m.effort) == 0 and same(m.velocity[0], u)
    got = cdr.decode_pump(serialize_message(m))
    assert got[0] == ns and same(got[1], u)


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 25_000_000_000, (2**31 - 1) * NS + NS - 1, -NS, -1])
def test_clock_bytes_are_what_rclpy_serializes(ns):
    from rosgraph_msgs.msg import Clock
    m = deserialize_message(cdr.encode_clock(ns), Clock)
    assert m.clock.sec * NS + m.clock.nanosec == ns
    assert serialize_message(m) == cdr.encode_clock(ns)


@pytest.mark.parametrize("names", [("rod_pressure",), ("head_pressure", "rod_pressure"), ("position", "x", "abc")])
@pytest.mark.parametrize("fields", [(1, 0, 1), (1, 1, 1), (0, 0, 1), (0, 0, 0)])
def test_joint_round_trip(names, fields):
    n = len(names)
    codec = cdr.JointCodec(names, *(n * f for f in fields))
    vals = [tuple(float(i + 10 * j) for i in range(n)) if f else () for j, f in enumerate(fields)]
    b = codec.encode(123_456_789_012, *vals)
    m = deserialize_message(b, JointState)
    assert list(m.name) == list(names) and stamp_ns(m) == 123_456_789_012
    assert [tuple(m.position), tuple(m.velocity), tuple(m.effort)] == vals
    assert codec.decode(serialize_message(m)) == (123_456_789_012, *vals)


def test_other_layouts_go_to_the_general_path():
    m = Vector3Stamped()
    m.header.frame_id = "base_link"
    assert cdr.decode_vec3(serialize_message(m)) is None
    js = JointState(name=["motor"], velocity=[1.0])
    js.header.frame_id = FRAME_ID
    assert cdr.decode_pump(serialize_message(js)) is None          # other joint name
    js = JointState(name=["pump"], velocity=[1.0, 2.0])
    js.header.frame_id = FRAME_ID
    assert cdr.decode_pump(serialize_message(js)) is None          # other length
    js = JointState(name=["pump"], velocity=[1.0], effort=[0.0])
    js.header.frame_id = FRAME_ID
    assert cdr.decode_pump(serialize_message(js)) is None          # extra field
    assert cdr.decode_pump(b"") is None and cdr.decode_vec3(b"\x00" * 44) is None
    big_endian = b"\x00\x00" + cdr.encode_vec3(0, 1.0, 2.0, 3.0)[2:]
    assert cdr.decode_vec3(big_endian) is None


def test_joint_encode_takes_numpy_arrays_and_refuses_a_wrong_length_without_harm():
    """Fields given as numpy arrays (x-hat, f-hat) encode as the same bytes as lists, with two
    fields as with one; a sequence of the wrong length is refused and the next encode is right
    (the old encode resized the codec's shared argument list for good)."""
    import numpy as np
    c = cdr.JointCodec(("a", "b"), position=2, effort=2)
    want = c.encode(5, [1.0, 2.0], (), [3.0, 4.0])
    assert c.encode(5, np.array([1.0, 2.0]), (), np.array([3.0, 4.0])) == want
    m = deserialize_message(want, JointState)
    assert list(m.name) == ["a", "b"] and list(m.position) == [1.0, 2.0] and list(m.effort) == [3.0, 4.0]
    with pytest.raises(Exception):
        c.encode(5, [1.0, 2.0, 9.0], (), [3.0, 4.0])
    assert c.encode(5, [1.0, 2.0], (), [3.0, 4.0]) == want
