"""The 3-D scene of the console (viser): terrain, links, wheels, backbone, contacts.

Everything the scene shows of the robot comes from the robot's own signals, as an
operator at a real robot would see it: the body from forward kinematics of the
measured joint angles placed at the head's pose estimate and IMU orientation;
contact and stuck points from the belly-force sensors (links above the stuck
rule's ``belly_force`` turn red; the detector's stuck points get a label); the
deforming part (the one under local control, else the one selected) in orange;
the shape target point p_st as a draggable handle; the preview's ghost poses.
Links and wheels are two batched meshes, so a frame is a handful of messages.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from snakeshape.autonomy.stuck import StuckReport
from snakeshape.console.recovery import PagePreview, head_pose, measured_shape
from snakeshape.interface import Reading
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import BodyPose, RobotParams, forward_kinematics
from snakeshape.sim.model import SimParams
from snakeshape.sim.terrain import Terrain

LINK = (95, 125, 165)
PART = (245, 150, 30)
LOADED = (225, 35, 35)
WHEEL = (45, 45, 50)
GHOST = (120, 200, 255)
TERRAIN = (165, 150, 125)


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A unit cube centred at the origin (8 vertices, 12 triangles, outward faces)."""
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    return v, f


def wheel_mesh(radius: float, width: float, sides: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder with its axis along y (the axle direction of a link)."""
    a = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False)
    ring = np.stack([radius * np.cos(a), np.zeros(sides), radius * np.sin(a)], axis=1)
    half = np.array([0.0, width / 2, 0.0])
    left, right = ring + half, ring - half
    v = np.vstack([left, right, [[0.0, width / 2, 0.0], [0.0, -width / 2, 0.0]]])
    cl, cr = 2 * sides, 2 * sides + 1
    faces = []
    for i in range(sides):
        j = (i + 1) % sides
        faces += [[i, sides + i, sides + j], [i, sides + j, j], [cl, j, i],
                  [cr, sides + i, sides + j]]  # fmt: skip
    return v, np.array(faces)


def quats(R: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz quaternions of (N, 3, 3) rotations."""
    import viser.transforms as tf

    return np.asarray(tf.SO3.from_matrix(R).wxyz)


def link_poses(robot: RobotParams, pose: BodyPose) -> tuple[np.ndarray, np.ndarray]:
    """Centres (2n, 3) and wxyz (2n, 4) of the links."""
    centres = 0.5 * (pose.points[:-1] + pose.points[1:])
    return centres, quats(pose.link_rotations)


def wheel_poses(robot: RobotParams, pose: BodyPose) -> tuple[np.ndarray, np.ndarray]:
    """Centres and wxyz of the 2(n+1) wheels: the head's dummy pair, then pairs 1..n."""
    rots = pose.link_rotations
    idx = [0] + [min(2 * j, robot.n_links - 1) for j in range(1, robot.n_wheels + 1)]
    pts = [pose.points[0]] + [pose.points[2 * j] for j in range(1, robot.n_wheels + 1)]
    centres, R = [], []
    for p, i in zip(pts, idx, strict=True):
        y = rots[i][:, 1]
        for s in (1.0, -1.0):
            centres.append(p + s * robot.wheel_offset * y)
            R.append(rots[i])
    return np.array(centres), quats(np.array(R))


def part_links(part: DeformingPart) -> range:
    """Links of the deforming part (between joints 2a and 2b), 1-based."""
    return range(part.first_joint + 1, part.last_joint + 1)


class TwinScene:
    """The robot and its world in a viser scene; :meth:`update` once per frame.

    Args:
        scene: a viser ``SceneApi`` (``server.scene``).
        robot: robot parameters.
        terrain: the terrain's boxes.
        sim: physical parameters (link and wheel sizes).
        belly_force: force [N] above which a link counts as loaded (stuck rule).
    """

    def __init__(
        self,
        scene: Any,
        robot: RobotParams,
        terrain: Terrain,
        sim: SimParams | None = None,
        belly_force: float = 4.0,
        target: bool = True,
    ):
        sim = sim or SimParams()
        self.robot = robot
        self.scene = scene
        self.belly_force = float(belly_force)
        n_l = robot.n_links
        l = robot.link_length
        scene.set_up_direction("+z")
        scene.add_grid("/floor", width=10.0, height=4.0, cell_size=0.1, section_size=1.0,
                       position=(0.0, 0.0, 0.0))  # fmt: skip
        for i, b in enumerate(terrain.boxes):
            scene.add_box(f"/terrain/box{i}", color=TERRAIN,
                          dimensions=(b.length, b.width, b.height),
                          position=(b.x, b.y, b.height / 2))  # fmt: skip
        v, f = box_mesh()
        eye = np.tile([1.0, 0.0, 0.0, 0.0], (n_l, 1))
        zeros = np.zeros((n_l, 3))
        dims = np.tile([sim.link_fill * l, sim.link_width, sim.link_height], (n_l, 1))
        self.links = scene.add_batched_meshes_simple(
            "/robot/links", v, f, batched_wxyzs=eye, batched_positions=zeros,
            batched_scales=dims, batched_colors=np.tile(LINK, (n_l, 1)), lod="off",
        )  # fmt: skip
        wv, wf = wheel_mesh(robot.wheel_radius, sim.wheel_width)
        n_w = 2 * (robot.n_wheels + 1)
        self.wheels = scene.add_batched_meshes_simple(
            "/robot/wheels", wv, wf, batched_wxyzs=np.tile([1.0, 0, 0, 0], (n_w, 1)),
            batched_positions=np.zeros((n_w, 3)), batched_colors=WHEEL, lod="off",
        )  # fmt: skip
        self.backbone = scene.add_spline_catmull_rom(
            "/robot/backbone", np.zeros((n_l + 1, 3)), thickness=0.008, color=(20, 20, 20)
        )
        self.stuck_label = scene.add_label("/robot/stuck", "stuck", visible=False)
        self.ghosts = [
            scene.add_spline_catmull_rom(f"/preview/ghost{i}", np.zeros((n_l + 1, 3)),
                                         thickness=0.006, color=GHOST, visible=False)
            for i in range(4)
        ]  # fmt: skip
        self.ghost_body = scene.add_batched_meshes_simple(
            "/preview/body", v, f, batched_wxyzs=eye, batched_positions=zeros,
            batched_scales=dims, batched_colors=GHOST, opacity=0.35, lod="off", visible=False,
        )  # fmt: skip
        self.target = None
        if target:
            self.target = scene.add_transform_controls(
                "/target", scale=0.18, disable_rotations=True, depth_test=False
            )
            scene.add_icosphere("/target/point", radius=0.018, color=(210, 30, 160))
            self.target_label = scene.add_label("/target/label", "p_st", position=(0, 0, 0.05))
        self.pose: BodyPose | None = None

    def body_pose(self, reading: Reading) -> BodyPose:
        pos, R = head_pose(reading)
        return forward_kinematics(self.robot, measured_shape(self.robot, reading), pos, R)

    def update(
        self,
        reading: Reading,
        part: DeformingPart | None,
        report: StuckReport | None = None,
        target_world: np.ndarray | None = None,
    ) -> BodyPose:
        """Show the robot of ``reading``; colour ``part``; label ``report``'s stuck points."""
        pose = self.body_pose(reading)
        self.pose = pose
        centres, wxyz = link_poses(self.robot, pose)
        colors = np.tile(np.array(LINK, dtype=np.uint8), (self.robot.n_links, 1))
        if part is not None:
            for k in part_links(part):
                colors[k - 1] = PART
        belly = np.asarray(reading.belly_forces, dtype=float)
        colors[belly > self.belly_force] = LOADED
        self.links.batched_positions = centres
        self.links.batched_wxyzs = wxyz
        self.links.batched_colors = colors
        wc, ww = wheel_poses(self.robot, pose)
        self.wheels.batched_positions = wc
        self.wheels.batched_wxyzs = ww
        self.backbone.points = pose.points
        if report is not None and report.points and not report.tipped_over:
            p = report.points[0]
            ks = [k - 1 for k in p.links]
            at = np.mean(centres[ks], axis=0) + np.array([0.0, 0.0, 0.12])
            self.stuck_label.text = f"stuck {p.front_wheel}-{p.rear_wheel}: {p.force:.0f} N"
            self.stuck_label.position = at
            self.stuck_label.visible = True
        else:
            self.stuck_label.visible = False
        if self.target is not None and target_world is not None:
            self.target.position = target_world
        return pose

    def show_preview(self, summary: PagePreview | None) -> None:
        """Ghost poses of a preview (None: hide them)."""
        if summary is None:
            for g in self.ghosts:
                g.visible = False
            self.ghost_body.visible = False
            return
        for g, pts in zip(self.ghosts, summary.ghosts, strict=False):
            g.points = pts
            g.visible = True
        last = summary.ghosts[-1]
        R = forward_kinematics(self.robot, summary.result.psi[-1]).link_rotations
        if self.pose is not None:  # the preview's head frame is the head's pose now
            R = self.pose.link_rotations[0] @ R
        self.ghost_body.batched_positions = 0.5 * (last[:-1] + last[1:])
        self.ghost_body.batched_wxyzs = quats(R)
        self.ghost_body.visible = True
