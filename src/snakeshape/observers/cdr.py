"""CDR encoding of the ROS 2 messages the run log writes, at the cost of a few copies.

``mcap_ros2`` encodes a message from a dict field by field in Python: about 70 % of a
control period's work in the twin went there (``benchmarks/bench_twin.py``). These
encoders write the same bytes (little-endian CDR with its encapsulation header, the
ROS 2 wire format; tested byte for byte against ``mcap_ros2``'s encoder) for the fixed
message types of :data:`snakeshape.observers.mcap_log.TOPICS`, with float arrays
copied as blocks and each topic's constant parts (joint names, frame ids, layouts)
encoded once. Decoding stays with ``mcap_ros2`` and the ROS 2 tools.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

__all__ = [
    "Cdr",
    "float64_multi_array",
    "imu",
    "joint_state",
    "point_cloud",
    "pose_stamped",
    "pose_with_covariance_stamped",
    "string",
]

_HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation, options 0
_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_F64 = struct.Struct("<d")
_EMPTY = np.zeros(0)


class Cdr:
    """A CDR_LE message being written: alignment counts from after the 4-byte header."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_HEADER)

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b"\x00" * pad

    def u8(self, v: int) -> None:
        self.buf.append(v & 0xFF)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def string(self, s: str) -> None:
        b = s.encode()
        self.u32(len(b) + 1)
        self.buf += b
        self.buf.append(0)

    def raw4(self, block: bytes) -> None:
        """A block encoded from a 4-aligned start that holds no 8-byte field (names)."""
        self.align(4)
        self.buf += block

    def f64_fixed(self, a: np.ndarray) -> None:
        """A fixed-size float64 array (no count)."""
        self.align(8)
        self.buf += np.ascontiguousarray(a, dtype="<f8").tobytes()

    def f64_seq(self, a: np.ndarray) -> None:
        """A float64 sequence: count, then the values (aligned when there are any)."""
        self.u32(int(a.size))
        if a.size:
            self.align(8)
            self.buf += np.ascontiguousarray(a, dtype="<f8").tobytes()

    def header(self, ns: int, frame_id: str) -> None:
        """std_msgs/Header: stamp (sec, nanosec) and frame id."""
        self.align(4)
        self.buf += _I32U32.pack(ns // 1_000_000_000, ns % 1_000_000_000)
        self.string(frame_id)

    def bytes(self) -> bytes:
        return bytes(self.buf)


def string_block(names: Sequence[str]) -> bytes:
    """A ``string[]`` encoded once from a 4-aligned start (position independent)."""
    c = Cdr()
    c.u32(len(names))
    for n in names:
        c.string(n)
    return bytes(c.buf[4:])


def _floats(a: object) -> np.ndarray:
    return _EMPTY if a is None else np.asarray(a, dtype=float).ravel()


def joint_state(ns: int, names_block: bytes, position: object = None, velocity: object = None,
                effort: object = None, frame_id: str = "") -> bytes:  # fmt: skip
    """sensor_msgs/JointState; a field left None is an empty array (not measured)."""
    c = Cdr()
    c.header(ns, frame_id)
    c.raw4(names_block)
    c.f64_seq(_floats(position))
    c.f64_seq(_floats(velocity))
    c.f64_seq(_floats(effort))
    return c.bytes()


def layout_block(label: str, size: int) -> bytes:
    """std_msgs/MultiArrayLayout with one dimension (``size`` values, stride ``size``)."""
    c = Cdr()
    c.u32(1)
    c.string(label)
    c.u32(size)
    c.u32(size)
    c.u32(0)  # data_offset
    return bytes(c.buf[4:])


def float64_multi_array(layout: bytes, data: object) -> bytes:
    """std_msgs/Float64MultiArray from a :func:`layout_block` and the values."""
    c = Cdr()
    c.raw4(layout)
    c.f64_seq(_floats(data))
    return c.bytes()


def string(text: str) -> bytes:
    """std_msgs/String."""
    c = Cdr()
    c.string(text)
    return c.bytes()


_NO_ORIENTATION = np.array([-1.0] + [0.0] * 8)  # REP 145: orientation not measured
_ZERO9 = np.zeros(9)


def imu(ns: int, frame_id: str, gyro: object, acc: object) -> bytes:
    """sensor_msgs/Imu with rates and accelerations, no orientation (covariance[0] = -1)."""
    c = Cdr()
    c.header(ns, frame_id)
    c.f64_fixed(np.array([0.0, 0.0, 0.0, 1.0]))  # orientation (x, y, z, w): unused
    c.f64_fixed(_NO_ORIENTATION)
    c.f64_fixed(np.asarray(gyro, dtype=float)[:3])
    c.f64_fixed(_ZERO9)
    c.f64_fixed(np.asarray(acc, dtype=float)[:3])
    c.f64_fixed(_ZERO9)
    return c.bytes()


def _pose(c: Cdr, position: np.ndarray, quat_xyzw: np.ndarray) -> None:
    c.f64_fixed(np.concatenate([np.asarray(position, dtype=float)[:3], quat_xyzw]))


def pose_stamped(ns: int, frame_id: str, position: np.ndarray, quat_xyzw: np.ndarray) -> bytes:
    """geometry_msgs/PoseStamped (orientation as x, y, z, w)."""
    c = Cdr()
    c.header(ns, frame_id)
    _pose(c, position, quat_xyzw)
    return c.bytes()


def pose_with_covariance_stamped(
    ns: int, frame_id: str, position: np.ndarray, quat_xyzw: np.ndarray, covariance: np.ndarray
) -> bytes:
    """geometry_msgs/PoseWithCovarianceStamped (covariance 6×6 row-major)."""
    c = Cdr()
    c.header(ns, frame_id)
    _pose(c, position, quat_xyzw)
    c.f64_fixed(np.asarray(covariance, dtype=float).ravel())
    return c.bytes()


def _xyz_fields() -> bytes:
    c = Cdr()
    c.u32(3)
    for i, name in enumerate("xyz"):
        c.string(name)
        c.u32(4 * i)
        c.u8(7)  # FLOAT32
        c.u32(1)
    return bytes(c.buf[4:])


_XYZ = _xyz_fields()


def point_cloud(ns: int, frame_id: str, points: np.ndarray) -> bytes:
    """sensor_msgs/PointCloud2 of float32 x, y, z points (one row, dense)."""
    pts = np.ascontiguousarray(points, dtype="<f4")
    n = len(pts)
    c = Cdr()
    c.header(ns, frame_id)
    c.u32(1)  # height
    c.u32(n)  # width
    c.raw4(_XYZ)
    c.u8(0)  # is_bigendian
    c.u32(12)  # point_step
    c.u32(12 * n)  # row_step
    data = pts.tobytes()
    c.u32(len(data))
    c.buf += data
    c.u8(1)  # is_dense
    return c.bytes()
