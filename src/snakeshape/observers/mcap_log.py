"""The run as ``log.mcap``: ROS 2 messages that Foxglove, the ``mcap`` CLI and ``ros2 bag`` read.

:class:`McapLog` is an observer that writes every period as standard ROS 2 messages
(``sensor_msgs``, ``geometry_msgs``, ``std_msgs``; CDR encoded, schemas as ROS 2
``.msg`` text) through ``mcap_ros2``. Messages stream to disk in compressed chunks:
memory holds one chunk and the chunk index (under 1 kB per chunk of ~85 periods),
never the messages. The file is finalised (summary and index written) by
:meth:`McapLog.close`, which the loop calls also after an error or Ctrl-C.
Time stamps are ``k * period`` from the step count (the run starts at time 0), never
the wall clock. The topics are listed in docs/logs.md and in :data:`TOPICS`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.control.controller import Command, SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import RangeScan, Reading, RobotInterface
from snakeshape.kinematics.robot import RobotParams
from snakeshape.kinematics.so3 import quat_from_matrix
from snakeshape.loop import Driver, HeadCommand

INSTALL_HINT = "writing log.mcap needs mcap and mcap-ros2-support: pip install 'snakeshape[logs]'"

HEAD_FRAME = "head"  # the head link (IMU, range sensor)
MISSION_FRAME = "mission"  # the estimator's frame: the world the run started in
WORLD_FRAME = "world"  # the simulator's world (ground truth)
HEAD_COMMAND_LABEL = "v_c,kappa_y,kappa_p,roll"
CHUNK_SIZE = 256 * 1024  # uncompressed bytes per chunk: ~85 periods (~4 s at 20 Hz)

# ---------------------------------------------------------------- message definitions
# The .msg text of each type (as in the ROS 2 packages) and the types it uses.
_SEP = "=" * 80
_MSG: dict[str, tuple[str, tuple[str, ...]]] = {
    "builtin_interfaces/Time": ("int32 sec\nuint32 nanosec", ()),
    "std_msgs/Header": (
        "builtin_interfaces/Time stamp\nstring frame_id",
        ("builtin_interfaces/Time",),
    ),
    "std_msgs/String": ("string data", ()),
    "std_msgs/MultiArrayDimension": ("string label\nuint32 size\nuint32 stride", ()),
    "std_msgs/MultiArrayLayout": (
        "MultiArrayDimension[] dim\nuint32 data_offset",
        ("std_msgs/MultiArrayDimension",),
    ),
    "std_msgs/Float64MultiArray": (
        "MultiArrayLayout layout\nfloat64[] data",
        ("std_msgs/MultiArrayLayout",),
    ),
    "geometry_msgs/Vector3": ("float64 x\nfloat64 y\nfloat64 z", ()),
    "geometry_msgs/Point": ("float64 x\nfloat64 y\nfloat64 z", ()),
    "geometry_msgs/Quaternion": ("float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1", ()),
    "geometry_msgs/Pose": (
        "Point position\nQuaternion orientation",
        ("geometry_msgs/Point", "geometry_msgs/Quaternion"),
    ),
    "geometry_msgs/PoseStamped": (
        "std_msgs/Header header\nPose pose",
        ("std_msgs/Header", "geometry_msgs/Pose"),
    ),
    "geometry_msgs/PoseWithCovariance": (
        "Pose pose\nfloat64[36] covariance",
        ("geometry_msgs/Pose",),
    ),
    "geometry_msgs/PoseWithCovarianceStamped": (
        "std_msgs/Header header\nPoseWithCovariance pose",
        ("std_msgs/Header", "geometry_msgs/PoseWithCovariance"),
    ),
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort",
        ("std_msgs/Header",),
    ),
    "sensor_msgs/Imu": (
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        ("std_msgs/Header", "geometry_msgs/Quaternion", "geometry_msgs/Vector3"),
    ),
    "sensor_msgs/PointField": (
        "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\n"
        "uint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n"
        "string name\nuint32 offset\nuint8 datatype\nuint32 count",
        (),
    ),
    "sensor_msgs/PointCloud2": (
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense",
        ("std_msgs/Header", "sensor_msgs/PointField"),
    ),
}


def _short(datatype: str) -> str:
    """``pkg/msg/Type`` → ``pkg/Type`` (the key of :data:`_MSG`)."""
    parts = datatype.split("/")
    return f"{parts[0]}/{parts[-1]}"


def msgdef(datatype: str) -> str:
    """The concatenated ROS 2 message definition of ``datatype`` (``pkg/msg/Type``).

    The type's own text, then each type it uses (recursively, once) after a line of
    ``=`` and ``MSG: pkg/Type``, the format rosbag2 writes into MCAP schemas.
    """
    top = _short(datatype)
    order: list[str] = []

    def visit(name: str) -> None:
        for dep in _MSG[name][1]:
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(top)
    parts = [_MSG[top][0]] + [f"{_SEP}\nMSG: {d}\n{_MSG[d][0]}" for d in order]
    return "\n".join(parts) + "\n"


# topic → (ROS 2 type, what it holds)
TOPICS: dict[str, tuple[str, str]] = {
    "/joint_states": ("sensor_msgs/msg/JointState", "joint angles and speeds (measured)"),
    "/wheel_states": ("sensor_msgs/msg/JointState", "wheel motor speeds and torques (measured)"),
    "/joint_command": ("sensor_msgs/msg/JointState", "commanded joint angles"),
    "/wheel_command": ("sensor_msgs/msg/JointState", "commanded wheel motor speeds"),
    "/imu": ("sensor_msgs/msg/Imu", "head gyro and accelerometer (no orientation)"),
    "/belly_forces": ("std_msgs/msg/Float64MultiArray", "normal force under each link [N]"),
    "/joint_currents": ("std_msgs/msg/Float64MultiArray", "joint servos' present current [A]"),
    "/wheel_currents": ("std_msgs/msg/Float64MultiArray", "wheel servos' present current [A]"),
    "/head_command": ("std_msgs/msg/Float64MultiArray", "v_c, kappa_y, kappa_p, roll"),
    "/mode": ("std_msgs/msg/String", "the driver's label, when it changes"),
    "/controller_mode": ("std_msgs/msg/String", "shape_shift or local, when it changes"),
    "/events": ("std_msgs/msg/String", "the driver's events"),
    "/pose_estimate": ("geometry_msgs/msg/PoseWithCovarianceStamped", "the driver's belief"),
    "/ground_truth/pose": ("geometry_msgs/msg/PoseStamped", "the simulator's head pose"),
    "/ground_truth/belly_forces": (
        "std_msgs/msg/Float64MultiArray",
        "the simulator's normal force under each link [N]",
    ),
    "/range_scan/points": ("sensor_msgs/msg/PointCloud2", "range returns in the head frame"),
}


# ------------------------------------------------------------------------- helpers
def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _header(ns: int, frame_id: str = "") -> dict[str, Any]:
    return {"stamp": _stamp(ns), "frame_id": frame_id}


def _pose(position: np.ndarray, rotation: np.ndarray) -> dict[str, Any]:
    p = np.asarray(position, dtype=float)
    w, x, y, z = quat_from_matrix(rotation).tolist()
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": x, "y": y, "z": z, "w": w},
    }


def _vec3(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _floats(a: Any) -> list[float]:
    return [] if a is None else np.asarray(a, dtype=float).ravel().tolist()


def _joint_state(
    header: dict[str, Any],
    names: list[str],
    position: Any,
    velocity: Any = None,
    effort: Any = None,
) -> dict[str, Any]:
    """A JointState; a field left None is an empty array (not measured)."""
    return {
        "header": header,
        "name": names,
        "position": _floats(position),
        "velocity": _floats(velocity),
        "effort": _floats(effort),
    }


def _layout(label: str, size: int) -> dict[str, Any]:
    return {"dim": [{"label": label, "size": size, "stride": size}], "data_offset": 0}


def _pose_covariance(position_sigma: np.ndarray, yaw_sigma: float) -> list[float]:
    """6×6 row-major (x, y, z, rot x, rot y, rot z); roll and pitch are not estimated (0)."""
    c = np.zeros((6, 6))
    c[[0, 1, 2], [0, 1, 2]] = np.square(np.asarray(position_sigma, dtype=float))
    c[5, 5] = float(yaw_sigma) ** 2
    return c.ravel().tolist()


def _cloud(scan: RangeScan, ns: int) -> dict[str, Any]:
    """The scan's returns (rays without a return dropped) as float32 x, y, z points."""
    pts = scan.points()
    pts = pts[np.all(np.isfinite(pts), axis=1)].astype("<f4")
    n = len(pts)
    return {
        "header": _header(ns, HEAD_FRAME),
        "height": 1,
        "width": n,
        "fields": [
            {"name": c, "offset": 4 * i, "datatype": 7, "count": 1} for i, c in enumerate("xyz")
        ],
        "is_bigendian": False,
        "point_step": 12,
        "row_step": 12 * n,
        "data": pts.tobytes(),
        "is_dense": True,
    }


def default_names(robot: RobotParams) -> tuple[list[str], list[str]]:
    """Joint names ``j1..j(2n-1)`` (head to tail) and wheel motors ``w1l, w1r, .., wnr``."""
    joints = [f"j{j}" for j in range(1, robot.n_joints + 1)]
    wheels = [f"w{j}{s}" for j in range(1, robot.n_wheels + 1) for s in "lr"]
    return joints, wheels


# ------------------------------------------------------------------------ observer
class RosTopics:
    """An observer that turns every period into the ROS 2 messages of :data:`TOPICS`.

    Subclasses say where the messages go (:meth:`_write`): :class:`McapLog` writes
    them to a file, :class:`~snakeshape.observers.live_view.LiveView` streams them.

    Args:
        robot_params: the robot (joint and wheel counts, names in the metadata).
        joint_names: names of the 2n-1 joints, optionally followed by the 2n wheel
            motors (default :func:`default_names`).
    """

    def __init__(self, robot_params: RobotParams, joint_names: Sequence[str] | None = None):
        self.robot = robot_params
        joints, wheels = default_names(robot_params)
        if joint_names is not None:
            names = [str(n) for n in joint_names]
            nj, nw = robot_params.n_joints, 2 * robot_params.n_wheels
            if len(names) not in (nj, nj + nw):
                raise SnakeshapeError(
                    f"joint_names needs {nj} joint names (or {nj + nw} with the wheel "
                    f"motors), got {len(names)}"
                )
            joints = names[:nj]
            wheels = names[nj:] or wheels
        self.joint_names, self.wheel_names = joints, wheels
        self.period = 0.05
        self.steps = 0  # periods written
        self._writer: Any = None  # set by a subclass's start: messages flow while not None
        self._label: str | None = None
        self._mode: str | None = None
        self._n_events = 0
        self._truth_pose: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None
        self._truth_belly: Callable[[], np.ndarray] | None = None
        self._closed = False

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        """Note the period and whether the robot knows its true pose (the twin)."""
        self.period = float(robot.period)
        truth = getattr(robot, "true_head_pose", None)
        self._truth_pose = truth if callable(truth) else None
        belly = getattr(robot, "true_belly_forces", None)
        self._truth_belly = belly if callable(belly) else None

    def metadata(self) -> dict[str, str]:
        """The run's description (robot, names, frames, time base)."""
        r = self.robot
        return {
            "robot": r.name,
            "n_wheels": str(r.n_wheels),
            "link_length_m": repr(r.link_length),
            "wheel_radius_m": repr(r.wheel_radius),
            "period_s": repr(self.period),
            "joint_names": ",".join(self.joint_names),
            "wheel_names": ",".join(self.wheel_names),
            "frames": f"{HEAD_FRAME},{MISSION_FRAME},{WORLD_FRAME}",
            "time": "k * period_s from the step count; 0 at the start",
        }

    def _write(self, topic: str, msg: dict[str, Any], ns: int) -> None:
        """Send one message (``TOPICS[topic]``'s type) stamped ``ns``."""
        raise NotImplementedError

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        """Write period ``k``'s messages, stamped ``k * period``."""
        if self._writer is None or self._closed:
            return
        ns = round(k * self.period * 1e9)
        hdr = _header(ns)
        w = self._write
        js = _joint_state
        w(
            "/joint_states",
            js(hdr, self.joint_names, reading.joint_angles, reading.joint_speeds),
            ns,
        )
        wheels = js(hdr, self.wheel_names, None, reading.wheel_speeds, reading.wheel_torques)
        w("/wheel_states", wheels, ns)
        w("/joint_command", js(hdr, self.joint_names, cmd.joint_targets), ns)
        w("/wheel_command", js(hdr, self.wheel_names, None, cmd.wheel_speeds), ns)
        w(
            "/imu",
            {
                "header": _header(ns, HEAD_FRAME),
                "orientation_covariance": [-1.0] + [0.0] * 8,  # no orientation measured
                "angular_velocity": _vec3(reading.imu_gyro),
                "linear_acceleration": _vec3(reading.imu_acc),
            },
            ns,
        )
        if reading.belly_forces is not None:  # a robot without belly sensors: none
            belly = _floats(reading.belly_forces)
            w("/belly_forces", {"layout": _layout("link", len(belly)), "data": belly}, ns)
        jc, wc = _floats(reading.joint_currents), _floats(reading.wheel_currents)
        w("/joint_currents", {"layout": _layout("joint", len(jc)), "data": jc}, ns)
        w("/wheel_currents", {"layout": _layout("wheel motor", len(wc)), "data": wc}, ns)
        w(
            "/head_command",
            {
                "layout": _layout(HEAD_COMMAND_LABEL, 4),
                "data": [float(v) for v in (head.v_c, head.kappa_y, head.kappa_p, head.roll)],
            },
            ns,
        )
        label = str(driver.label)
        if label != self._label:
            self._label = label
            w("/mode", {"data": label}, ns)
        mode = str(cmd.mode)
        if mode != self._mode:
            self._mode = mode
            w("/controller_mode", {"data": mode}, ns)
        self._write_events(driver, ns)
        belief = getattr(driver, "belief", None)
        pose = getattr(belief, "pose", None)
        if pose is not None:
            w(
                "/pose_estimate",
                {
                    "header": _header(ns, MISSION_FRAME),
                    "pose": {
                        "pose": _pose(pose.position, pose.rotation),
                        "covariance": _pose_covariance(pose.position_sigma, pose.yaw_sigma),
                    },
                },
                ns,
            )
        if self._truth_pose is not None:
            p, R = self._truth_pose()
            w("/ground_truth/pose", {"header": _header(ns, WORLD_FRAME), "pose": _pose(p, R)}, ns)
        if self._truth_belly is not None:
            tb = _floats(self._truth_belly())
            w("/ground_truth/belly_forces", {"layout": _layout("link", len(tb)), "data": tb}, ns)
        if reading.range_scan is not None:
            w("/range_scan/points", _cloud(reading.range_scan, ns), ns)
        self.steps += 1

    def _write_events(self, driver: Driver, ns: int) -> None:
        """The driver's new events, each stamped with its own time (else this period's)."""
        events = getattr(driver, "events", None)
        if not isinstance(events, list):
            return
        if len(events) < self._n_events:  # the driver started a new list
            self._n_events = 0
        for e in events[self._n_events :]:
            kind, detail = str(getattr(e, "kind", "")), str(getattr(e, "detail", "") or "")
            t = getattr(e, "t", None)
            e_ns = round(t * 1e9) if isinstance(t, int | float) and math.isfinite(t) else ns
            self._write("/events", {"data": f"{kind}: {detail}" if detail else kind}, max(0, e_ns))
        self._n_events = len(events)

    def close(self, error: str | None) -> None:
        self._closed = True


class McapLog(RosTopics):
    """Observer writing the run to an MCAP file of ROS 2 messages (see :data:`TOPICS`).

    Args:
        path: the file to write, or a directory (then ``path / "log.mcap"``).
        robot_params: the robot (joint and wheel counts, names in the metadata).
        joint_names: names of the 2n-1 joints, optionally followed by the 2n wheel
            motors (default :func:`default_names`).

    Raises :class:`~snakeshape.errors.SnakeshapeError` when mcap is not installed or
    the names do not fit the robot. The file is opened in :meth:`start`.
    """

    def __init__(
        self,
        path: Path | str,
        robot_params: RobotParams,
        joint_names: Sequence[str] | None = None,
    ):
        try:
            from mcap_ros2.writer import Writer
        except ImportError:
            raise SnakeshapeError(INSTALL_HINT) from None
        super().__init__(robot_params, joint_names)
        self._writer_class = Writer
        p = Path(path)
        self.path = p / "log.mcap" if p.is_dir() else p
        self._file: Any = None
        self._schemas: dict[str, Any] = {}

    # -- observer protocol
    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        """Open the file, write schemas and the run's metadata."""
        super().start(robot, controller, reading)
        try:
            self._file = self.path.open("wb")
        except OSError as exc:
            raise SnakeshapeError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        try:
            self._writer = self._writer_class(self._file, chunk_size=CHUNK_SIZE)
            for datatype in {t for t, _ in TOPICS.values()}:
                self._schemas[datatype] = self._writer.register_msgdef(datatype, msgdef(datatype))
            self._writer.add_metadata("snakeshape", self.metadata())
        except BaseException:
            self._writer = None
            self._file.close()
            raise

    def _write(self, topic: str, msg: dict[str, Any], ns: int) -> None:
        self._writer.write_message(
            topic, self._schemas[TOPICS[topic][0]], msg, log_time=ns, publish_time=ns
        )

    def close(self, error: str | None) -> None:
        """Write the run's end (steps, error) and the summary; close the file (once)."""
        if self._closed:
            return
        self._closed = True
        if self._writer is None:
            return
        try:
            self._writer.add_metadata(
                "run",
                {
                    "steps": str(self.steps),
                    "status": "error" if error else "ok",
                    "error": error or "",
                },
            )
            self._writer.finish()
            self._file.close()
        except OSError as exc:
            raise SnakeshapeError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        finally:
            if not self._file.closed:
                with contextlib.suppress(OSError):
                    self._file.close()
