"""The CDR encoders write what mcap_ros2's encoder writes, byte for byte."""

import numpy as np
import pytest

from snakeshape.observers import cdr
from snakeshape.observers.mcap_log import msgdef

pytest.importorskip("mcap_ros2")
from mcap_ros2._dynamic import serialize_dynamic


def _encoder(datatype):
    return serialize_dynamic(datatype, msgdef(datatype))[datatype]


def _hdr(ns, frame):
    return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": frame}


@pytest.mark.parametrize("seed", range(6))
def test_bytes_equal_mcap_ros2(seed):
    rng = np.random.default_rng(seed)
    ns = int(rng.integers(0, 10**12))
    frame = ["", "head", "mission", "world"][seed % 4]
    names = [f"j{i}" * int(rng.integers(1, 4)) for i in range(int(rng.integers(0, 20)))]
    pos, vel = rng.standard_normal(len(names)), rng.standard_normal(len(names))
    eff = None if seed % 2 else rng.standard_normal(len(names))
    enc = _encoder("sensor_msgs/msg/JointState")
    want = enc(
        {
            "header": _hdr(ns, frame),
            "name": names,
            "position": pos.tolist(),
            "velocity": vel.tolist(),
            "effort": [] if eff is None else eff.tolist(),
        }
    )
    got = cdr.joint_state(ns, cdr.string_block(names), pos, vel, eff, frame_id=frame)
    assert got == want

    label = "link" * (seed + 1)
    data = rng.standard_normal(int(rng.integers(0, 30)))
    want = _encoder("std_msgs/msg/Float64MultiArray")({
        "layout": {"dim": [{"label": label, "size": len(data), "stride": len(data)}],
                   "data_offset": 0}, "data": data.tolist()})  # fmt: skip
    assert cdr.float64_multi_array(cdr.layout_block(label, len(data)), data) == want

    gyro, acc = rng.standard_normal(3), rng.standard_normal(3)
    want = _encoder("sensor_msgs/msg/Imu")({
        "header": _hdr(ns, frame), "orientation_covariance": [-1.0] + [0.0] * 8,
        "angular_velocity": dict(zip("xyz", gyro.tolist(), strict=True)),
        "linear_acceleration": dict(zip("xyz", acc.tolist(), strict=True))})  # fmt: skip
    assert cdr.imu(ns, frame, gyro, acc) == want

    p, q, cov = rng.standard_normal(3), rng.standard_normal(4), rng.standard_normal(36)
    pose = {"position": dict(zip("xyz", p.tolist(), strict=True)),
            "orientation": dict(zip("xyzw", q.tolist(), strict=True))}  # fmt: skip
    want = _encoder("geometry_msgs/msg/PoseStamped")({"header": _hdr(ns, frame), "pose": pose})
    assert cdr.pose_stamped(ns, frame, p, q) == want
    want = _encoder("geometry_msgs/msg/PoseWithCovarianceStamped")(
        {"header": _hdr(ns, frame), "pose": {"pose": pose, "covariance": cov.tolist()}}
    )
    assert cdr.pose_with_covariance_stamped(ns, frame, p, q, cov) == want

    text = "recover: 3-7" * seed
    assert cdr.string(text) == _encoder("std_msgs/msg/String")({"data": text})

    pts = rng.standard_normal((int(rng.integers(0, 50)), 3)).astype("<f4")
    want = _encoder("sensor_msgs/msg/PointCloud2")({
        "header": _hdr(ns, frame), "height": 1, "width": len(pts),
        "fields": [{"name": c, "offset": 4 * i, "datatype": 7, "count": 1}
                   for i, c in enumerate("xyz")],
        "is_bigendian": False, "point_step": 12, "row_step": 12 * len(pts),
        "data": pts.tobytes(), "is_dense": True})  # fmt: skip
    assert cdr.point_cloud(ns, frame, pts) == want
