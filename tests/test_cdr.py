"""The raw decoders of the loop's 1 kHz messages (deap_common.cdr) against rclpy's serialization.

rclpy serializes as every node does (little-endian here); the big-endian
copies are rebuilt field by field the way CDR lays them out, so that a
publisher on a big-endian machine of a two-host bench decodes the same.
"""

import math
import struct

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, String

from deap_common import cdr
from deap_msgs.msg import WireSample


def _wrench(frame_id: str, sec: int, nanosec: int, values: tuple[float, ...]) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = values
    return msg


def _big_endian_wrench(frame_id: str, sec: int, nanosec: int, values: tuple[float, ...]) -> bytes:
    text = frame_id.encode() + b'\0'
    body = struct.pack('>iiI', sec, nanosec, len(text)) + text
    body += b'\0' * (-len(body) % 8)
    return b'\x00\x00\x00\x00' + body + struct.pack('>6d', *values)


@pytest.mark.parametrize('value', [0.0, -0.0, 3.25, -1e-300, 9.999, math.inf])
def test_float64(value):
    assert cdr.decode_float64(serialize_message(Float64(data=value))) == value
    assert cdr.decode_float64(b'\x00\x00\x00\x00' + struct.pack('>d', value)) == value


def test_float64_nan_stays_nan():
    assert math.isnan(cdr.decode_float64(serialize_message(Float64(data=math.nan))))


def test_wire_sample():
    msg = WireSample(value_v=1.234e-3)
    msg.stamp.sec, msg.stamp.nanosec = 1_700_000_123, 999_999_999
    decoded = cdr.decode_wire_sample(serialize_message(msg))
    assert decoded == (1_700_000_123, 999_999_999, 1.234e-3)
    assert decoded.stamp_ns == 1_700_000_123_999_999_999
    big = b'\x00\x00\x00\x00' + struct.pack('>iId', -5, 7, 2.5)
    assert cdr.decode_wire_sample(big) == (-5, 7, 2.5)


# frame_id lengths that put the doubles at every alignment (the padding after the string)
@pytest.mark.parametrize('frame_id', ['', 'a', 'load_cell', 'abcdefg', 'abcdefgh', 'ß-frame'])
def test_wrench_stamped(frame_id):
    values = (0.125, 4.6, -3.0, 1e-9, -2.5e3, 7.0)
    decoded = cdr.decode_wrench_stamped(serialize_message(_wrench(frame_id, 12, 345, values)))
    assert decoded == (12, 345, frame_id, *values)
    assert decoded.stamp_s == pytest.approx(12.000000345, abs=1e-12)
    assert cdr.decode_wrench_stamped(_big_endian_wrench(frame_id, 12, 345, values)) == decoded


@pytest.mark.parametrize('data, match', [
    (b'', 'encapsulation header empty'),
    (b'\x00\x07\x00\x00' + bytes(8), 'not plain CDR'),   # an XCDR2 kind, not read here
    (b'\x01\x01\x00\x00' + bytes(8), 'not plain CDR'),
])
def test_not_plain_cdr_is_refused(data, match):
    with pytest.raises(ValueError, match=match):
        cdr.decode_float64(data)


def test_truncated_messages_are_refused():
    raw = serialize_message(_wrench('load_cell', 1, 2, (1.0,) * 6))
    with pytest.raises(struct.error):
        cdr.decode_wrench_stamped(raw[:-8])
    with pytest.raises(ValueError, match='frame_id of 10 bytes'):
        cdr.decode_wrench_stamped(raw[:20])
    with pytest.raises(struct.error):
        cdr.decode_float64(serialize_message(Float64(data=1.0))[:8])


def test_decoder_for_names_what_it_knows():
    assert cdr.decoder_for(Float64) is cdr.decode_float64
    assert cdr.decoder_for(WireSample) is cdr.decode_wire_sample
    assert cdr.decoder_for(WrenchStamped) is cdr.decode_wrench_stamped
    with pytest.raises(KeyError, match='no CDR decoder for std_msgs/msg/String; known: '):
        cdr.decoder_for(String)
