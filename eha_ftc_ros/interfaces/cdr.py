"""Hand-packed CDR (little endian) of the hot messages, as pure codec functions (no rclpy).

Publishing and taking serialized bytes skips rclpy's Python <-> C message conversion (~20 us per
message and side).  The bytes are ordinary messages on the wire: any subscriber decodes them.
Every layout is built from one ``FRAME_ID`` (interfaces.topics) by the same alignment rules the
ROS 2 CDR serializer uses (primitives aligned to their size, relative to the body after the
4-byte encapsulation header).

``decode`` returns None for bytes in another layout (other frame_id, endianness, more joints):
the caller then takes the general path (``rclpy.serialization.deserialize_message``).  Padding
bytes are never compared: rclpy leaves them uninitialised, and ``serialize_message`` appends a
few uninitialised bytes after the last field, so bytes beyond the layout's size are ignored
(both types end with a fixed-size field or a length-checked sequence).
"""
from __future__ import annotations

import operator
import struct

from .topics import FRAME_ID

CDR_LE = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


class _Layout:
    """Builds a struct format plus which of its fields are constant (not stamp, not values, not pad)."""

    def __init__(self):
        self.fmt, self.off = ["<4s"], 0      # off: relative to the body (after the 4-byte header)
        # args: pack args (the encapsulation kind is checked on its own: CDR_LE, not its options)
        self.args = [CDR_LE]
        self.slots = []                       # (arg index, count) of the variable parts
        self.const_args = []                  # indices of the constant pack args after CDR_LE (= unpacked tuple indices)

    def align(self, a):
        pad = (-self.off) % a
        if pad:
            self.fmt.append(f"{pad}x")
            self.off += pad

    def put(self, code, size, value=None, const=True):
        self.align(size)
        self.fmt.append(code)
        self.off += size
        if const:
            self.const_args.append(len(self.args))
            self.args.append(value)
        else:
            self.slots.append((len(self.args), 1))
            self.args.append(None)

    def string(self, s: str):
        b = s.encode() + b"\0"
        self.put("I", 4, len(b))
        self.fmt.append(f"{len(b)}s")
        self.off += len(b)
        self.const_args.append(len(self.args))
        self.args.append(b)

    def doubles(self, n):
        self.align(8)
        self.fmt.append(f"{n}d")
        self.off += 8 * n
        self.slots.append((len(self.args), n))
        self.args.extend([0.0] * n)

    def header(self):
        self.put("i", 4, const=False)
        self.put("I", 4, const=False)
        self.string(FRAME_ID)

    def finish(self):
        self.S = struct.Struct("".join(self.fmt))
        ref = bytearray(self.S.size)
        self.S.pack_into(ref, 0, *[0 if v is None else v for v in self.args])
        self.ref = bytes(ref)
        # decode's layout check: the encapsulation kind, then every constant field of the unpacked
        # tuple at once (one C call; padding is never compared)
        self.kind = self.ref[:2]
        self.const_of = operator.itemgetter(*self.const_args)
        self.const_ref = self.const_of(self.S.unpack_from(self.ref))
        return self


class StampedDoublesCodec:
    """A header followed by ``n`` float64 (geometry_msgs/Vector3Stamped: x, y, z; sensor_msgs/
    FluidPressure: fluid_pressure, variance): ``encode(stamp_ns, *values) -> bytes``,
    ``decode(bytes) -> (stamp_ns, *values)`` or None (another layout)."""

    def __init__(self, n: int = 3):
        self.n = n
        L = _Layout()
        L.header()
        L.doubles(n)
        self.L = L.finish()
        self.S, self.size = L.S, L.S.size
        self.frame = L.args[3:5]  # [len, bytes] (after CDR_LE, sec, nsec)

    def encode(self, stamp_ns: int, *values: float) -> bytes:
        sec, nsec = divmod(stamp_ns, _NS)
        return self.S.pack(CDR_LE, sec, nsec, *self.frame, *values)

    def decode(self, b: bytes):
        L = self.L
        if len(b) < self.size or b[:2] != L.kind:
            return None
        v = self.S.unpack_from(b)
        if L.const_of(v) != L.const_ref:
            return None
        return (v[1] * _NS + v[2],) + v[5:]


Vec3Codec = StampedDoublesCodec


class JointCodec:
    """sensor_msgs/JointState with fixed ``names`` and fixed lengths of position/velocity/effort
    (each 0 or len(names)): ``encode(stamp_ns, position, velocity, effort) -> bytes`` (sequences
    of the declared lengths), ``decode(bytes) -> (stamp_ns, position, velocity, effort)`` as
    tuples, or None (another layout)."""

    def __init__(self, names, position=0, velocity=0, effort=0):
        self.names, self.lengths = tuple(names), (position, velocity, effort)
        L = _Layout()
        L.header()
        L.put("I", 4, len(self.names))
        for n in self.names:
            L.string(n)
        self._fields = []
        for ln in self.lengths:
            L.put("I", 4, ln)
            if ln:
                L.doubles(ln)
                self._fields.append(L.slots[-1])
            else:
                self._fields.append(None)
        self.L = L.finish()
        self.S, self.size = L.S, L.S.size
        self.args = list(L.args)
        # unpacked tuple index = pack arg index (struct skips the 'x' pads in both)
        self.spans = [(s[0], s[0] + s[1]) if s is not None else None for s in self._fields]
        # encode: the constant pack args before, between and after the variable fields
        cuts = [s for s in self.spans if s is not None]
        edges = [3] + [i for s in cuts for i in s] + [len(self.args)]
        self._chunks = [tuple(self.args[edges[2 * i]:edges[2 * i + 1]]) for i in range(len(cuts) + 1)]
        self._present = [i for i, s in enumerate(self.spans) if s is not None]
        self._slices = tuple(slice(*s) if s is not None else slice(0, 0) for s in self.spans)  # () if absent

    def encode(self, stamp_ns: int, position=(), velocity=(), effort=()) -> bytes:
        sec, nsec = divmod(stamp_ns, _NS)
        fields, c = (position, velocity, effort), self._chunks
        if len(c) == 2:  # one field (the pump's velocity, alpha's position or effort alone)
            return self.S.pack(CDR_LE, sec, nsec, *c[0], *fields[self._present[0]], *c[1])
        out = [CDR_LE, sec, nsec, *c[0]]
        for i, chunk in zip(self._present, c[1:]):
            out.extend(fields[i])  # (not +=: a numpy array would add element-wise)
            out.extend(chunk)
        return self.S.pack(*out)

    def decode(self, b: bytes):
        L = self.L
        if len(b) < self.size or b[:2] != L.kind:
            return None
        v = self.S.unpack_from(b)
        if L.const_of(v) != L.const_ref:
            return None
        p, q, e = self._slices
        return v[1] * _NS + v[2], v[p], v[q], v[e]


VEC3 = StampedDoublesCodec(3)
FLUID = StampedDoublesCodec(2)
PUMP = JointCodec(("pump",), velocity=1)


def encode_fluid(stamp_ns: int, pressure_pa: float) -> bytes:
    """sensor_msgs/FluidPressure bytes: fluid_pressure [Pa], variance 0."""
    return FLUID.encode(stamp_ns, pressure_pa, 0.0)


def encode_vec3(stamp_ns: int, x: float, y: float, z: float) -> bytes:
    """Vector3Stamped bytes stamped ``stamp_ns`` (integer ns since 0) with frame FRAME_ID."""
    return VEC3.encode(stamp_ns, x, y, z)


def decode_vec3(b: bytes):
    """(stamp_ns, x, y, z) of Vector3Stamped bytes in our layout, or None."""
    return VEC3.decode(b)


def encode_pump(stamp_ns: int, u: float) -> bytes:
    """JointState ``[pump]`` bytes with velocity [u] rad/s, position = effort = []."""
    return PUMP.encode(stamp_ns, (), (u,), ())


def decode_pump(b: bytes):
    """(stamp_ns, u) of a pump JointState in our layout, or None."""
    r = PUMP.decode(b)
    return None if r is None else (r[0], r[2][0])


_CLOCK = struct.Struct("<4siI")


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock bytes: clock = ``stamp_ns`` (integer ns since 0)."""
    sec, nsec = divmod(int(stamp_ns), _NS)
    return _CLOCK.pack(CDR_LE, sec, nsec)
