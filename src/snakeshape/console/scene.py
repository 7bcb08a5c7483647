"""The 3-D scene of the console (viser): what the robot knows, and the truth as a ghost.

The robot is drawn as it believes itself, as an operator at a real robot would see
it: the body of the period's :class:`~snakeshape.knowledge.Belief` (forward
kinematics of the measured joint angles at the pose estimate); contact and stuck
points from the belly-force sensors (links above the stuck rule's ``belly_force``
turn red; the detector's stuck points get a label); the deforming part (the one
under local control, else the one selected) in orange; the shape target point p_st
as a draggable handle; the preview's ghost poses. The ground is what the robot
knows of it: the sensed map as a grid of height tiles (:meth:`TwinScene.update_map`;
cells it has not observed are not drawn, uncertain ones fade to grey), the
terrain's boxes for the oracle (which knows them), nothing but the floor for the
blind robot. The ground truth is shown for the operator only: the true robot as
a translucent grey ghost (:meth:`TwinScene.update_truth`) and, on request, the
true terrain as wireframe boxes. Links, wheels and map tiles are batched meshes,
so a frame is a handful of messages; the map is redrawn only when a new snapshot
arrives (at most twice a second).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from snakeshape.autonomy.stuck import StuckReport
from snakeshape.console.recovery import PagePreview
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
TRUTH = (150, 150, 150)  # the true robot (ground truth, for the operator only)
MAP_LOW = np.array([150, 190, 120], dtype=float)  # map tile at MAP_RANGE[0]
MAP_HIGH = np.array([150, 95, 45], dtype=float)  # map tile at MAP_RANGE[1]
MAP_UNSURE = np.array([185, 185, 185], dtype=float)  # an uncertain cell fades to this
MAP_RANGE = (0.0, 0.2)  # heights [m] of the colour ramp
MAP_SIGMA = 0.05  # a cell with σ ≥ this is drawn grey [m]
MAP_TILES = 6000  # most tiles drawn: a finer map is shown coarser (highest cell per tile)
TILE = 0.004  # tile thickness [m]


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


def moved_body(
    body: BodyPose, frm: tuple[np.ndarray, np.ndarray], to: tuple[np.ndarray, np.ndarray]
) -> BodyPose:
    """``body`` moved rigidly so that its head pose ``frm`` becomes ``to`` (position,
    rotation): the same shape at another pose (the ghost of the true robot)."""
    p0, R0 = (np.asarray(a, dtype=float) for a in frm)
    p1, R1 = (np.asarray(a, dtype=float) for a in to)
    D = R1 @ R0.T

    def move(pts: np.ndarray) -> np.ndarray:
        return p1 + (np.asarray(pts) - p0) @ D.T

    return BodyPose(move(body.points), D @ body.link_rotations, move(body.wheel_centres),
                    np.asarray(body.wheel_axles) @ D.T)  # fmt: skip


class MapTiles(NamedTuple):
    """A gridded map as the scene draws it: one tile per display cell.

    Attributes:
        centres: (N, 3) tile centres (x, y, height) [m]; unknown cells at height 0.
        scales: (N,) tile sizes [m]; 0 for unknown cells (not drawn).
        colors: (N, 3) uint8: height ramp, fading to grey with the cell's σ.
        cell: the display cell [m] (a multiple of the map's).
        known: how many tiles are drawn.
    """

    centres: np.ndarray
    scales: np.ndarray
    colors: np.ndarray
    cell: float
    known: int


def map_tiles(view: Any, max_tiles: int = MAP_TILES) -> MapTiles:
    """Tiles of a map snapshot (``x0, y0, cell, heights, variance, observed``).

    A map with more than ``max_tiles`` cells is shown on blocks of f × f cells: a
    block's height is its highest observed cell (the obstacle stays visible), its
    variance their mean; a block with no observed cell is unknown.
    """
    h = np.asarray(view.heights, dtype=float)
    obs = np.asarray(view.observed, dtype=bool) & np.isfinite(h)
    var = np.asarray(view.variance, dtype=float)
    nx, ny = h.shape
    f = max(1, math.ceil(math.sqrt(nx * ny / max(int(max_tiles), 1))))
    mx, my = -(-nx // f), -(-ny // f)
    if f > 1:
        pad = ((0, mx * f - nx), (0, my * f - ny))
        hb = np.pad(np.where(obs, h, -np.inf), pad, constant_values=-np.inf)
        hb = hb.reshape(mx, f, my, f).max(axis=(1, 3))
        ob = np.pad(obs, pad, constant_values=False).reshape(mx, f, my, f)
        n_obs = ob.sum(axis=(1, 3))
        vb = np.pad(np.where(obs & np.isfinite(var), var, 0.0), pad).reshape(mx, f, my, f)
        known = n_obs > 0
        vb = np.where(known, vb.sum(axis=(1, 3)) / np.maximum(n_obs, 1), np.nan)
        h = np.where(known, hb, np.nan)
        var, obs = vb, known
    cell = float(view.cell) * f
    ii, jj = np.meshgrid(np.arange(mx), np.arange(my), indexing="ij")
    x = float(view.x0) + (ii.ravel() + 0.5) * cell
    y = float(view.y0) + (jj.ravel() + 0.5) * cell
    known = obs.ravel()
    z = np.where(known, h.ravel(), 0.0) - TILE / 2
    lo, hi = MAP_RANGE
    u = np.clip((np.nan_to_num(h.ravel()) - lo) / (hi - lo), 0.0, 1.0)[:, None]
    col = MAP_LOW + u * (MAP_HIGH - MAP_LOW)
    sig = np.sqrt(np.where(np.isfinite(var.ravel()), np.maximum(var.ravel(), 0.0), 0.0))
    w = (0.8 * np.clip(sig / MAP_SIGMA, 0.0, 1.0))[:, None]
    col = (1.0 - w) * col + w * MAP_UNSURE
    scales = np.where(known, 0.96 * cell, 0.0).astype(np.float32)
    return MapTiles(np.stack([x, y, z], axis=1), scales, col.astype(np.uint8), cell,
                    int(np.count_nonzero(known)))  # fmt: skip


class TwinScene:
    """The robot and what it knows of its world in a viser scene; :meth:`update` per frame.

    Args:
        scene: a viser ``SceneApi`` (``server.scene``).
        robot: robot parameters.
        terrain: terrain boxes the robot knows (the oracle's map; a replay's scenario),
            drawn solid; None: none.
        sim: physical parameters (link and wheel sizes).
        belly_force: force [N] above which a link counts as loaded (stuck rule).
        target: add the draggable shape target point.
        truth_terrain: the true terrain, drawn as wireframe boxes labelled ground truth
            and hidden until :meth:`show_truth_terrain` (None: none).
        ghost: add the translucent true robot (:meth:`update_truth`).
    """

    def __init__(
        self,
        scene: Any,
        robot: RobotParams,
        terrain: Terrain | None = None,
        sim: SimParams | None = None,
        belly_force: float = 4.0,
        target: bool = True,
        truth_terrain: Terrain | None = None,
        ghost: bool = False,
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
        for i, b in enumerate(terrain.boxes if terrain is not None else ()):
            scene.add_box(f"/terrain/box{i}", color=TERRAIN,
                          dimensions=(b.length, b.width, b.height),
                          position=(b.x, b.y, b.height / 2))  # fmt: skip
        self.truth_boxes = [
            scene.add_box(f"/truth/terrain/box{i}", color=(90, 90, 90),
                          dimensions=(b.length, b.width, b.height), wireframe=True,
                          position=(b.x, b.y, b.height / 2), visible=False)
            for i, b in enumerate(truth_terrain.boxes if truth_terrain is not None else ())
        ]  # fmt: skip
        v, f = box_mesh()
        self._box = (v, f)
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
        self.truth = None
        self.truth_label = None
        if ghost:
            self.truth = scene.add_batched_meshes_simple(
                "/truth/robot", v, f, batched_wxyzs=eye, batched_positions=zeros,
                batched_scales=dims * 1.02, batched_colors=TRUTH, opacity=0.3, lod="off",
                cast_shadow=False, receive_shadow=False, visible=False,
            )  # fmt: skip
            self.truth_label = scene.add_label("/truth/label", "ground truth", visible=False,
                                               font_screen_scale=0.8)  # fmt: skip
        self.tiles: Any = None
        self._tiles_n: tuple[int, float] = (0, 0.0)
        self.map_outline: Any = None
        self.map_serial: int | None = None  # the snapshot drawn
        self.map_known = 0  # tiles drawn
        self.target = None
        if target:
            self.target = scene.add_transform_controls(
                "/target", scale=0.18, disable_rotations=True, depth_test=False
            )
            scene.add_icosphere("/target/point", radius=0.018, color=(210, 30, 160))
            self.target_label = scene.add_label("/target/label", "p_st", position=(0, 0, 0.05))
        self.pose: BodyPose | None = None

    def update(
        self,
        body: BodyPose,
        belly_forces: np.ndarray | None,
        part: DeformingPart | None,
        report: StuckReport | None = None,
        target_world: np.ndarray | None = None,
    ) -> BodyPose:
        """Show the robot as ``body`` (the believed body); colour ``part`` and the links
        loaded by ``belly_forces`` (none marked without belly sensors: None); label
        ``report``'s stuck points."""
        pose = body
        self.pose = pose
        centres, wxyz = link_poses(self.robot, pose)
        colors = np.tile(np.array(LINK, dtype=np.uint8), (self.robot.n_links, 1))
        if part is not None:
            for k in part_links(part):
                colors[k - 1] = PART
        if belly_forces is not None:
            colors[np.asarray(belly_forces, dtype=float) > self.belly_force] = LOADED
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

    def update_truth(self, body: BodyPose | None, visible: bool = True) -> None:
        """The true robot as a translucent ghost (ground truth, for the operator only)."""
        if self.truth is None or self.truth_label is None:
            return
        if body is None or not visible:
            self.truth.visible = self.truth_label.visible = False
            return
        centres, wxyz = link_poses(self.robot, body)
        self.truth.batched_positions = centres
        self.truth.batched_wxyzs = wxyz
        self.truth.visible = True
        self.truth_label.position = body.points[0] + np.array([0.0, 0.0, 0.1])
        self.truth_label.visible = True

    def show_truth_terrain(self, on: bool) -> None:
        """Show or hide the true terrain's wireframe boxes."""
        for b in self.truth_boxes:
            b.visible = bool(on)

    def update_map(self, view: Any | None) -> bool:
        """Draw a map snapshot (:class:`~snakeshape.console.session.MapView`) as height tiles;
        unknown cells are not drawn. Returns True when it redrew (a new ``serial``)."""
        if view is None:
            if self.tiles is not None:
                self.tiles.visible = False
                if self.map_outline is not None:
                    self.map_outline.visible = False
            self.map_serial = None
            return False
        serial = getattr(view, "serial", None)
        if serial is not None and serial == self.map_serial:
            return False
        t = map_tiles(view)
        n = len(t.scales)
        size = 0.96 * t.cell
        if self.tiles is None or (n, size) != self._tiles_n:
            if self.tiles is not None:
                self.tiles.remove()
            v, f = self._box
            v = v * np.array([1.0, 1.0, TILE / size])  # scaled by size: TILE thick
            self.tiles = self.scene.add_batched_meshes_simple(
                "/map/tiles", v, f,
                batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                batched_positions=t.centres, batched_scales=t.scales, batched_colors=t.colors,
                lod="off", cast_shadow=False, receive_shadow=True,
            )  # fmt: skip
            self._tiles_n = (n, size)
        else:
            self.tiles.batched_positions = t.centres
            self.tiles.batched_scales = t.scales
            self.tiles.batched_colors = t.colors
            self.tiles.visible = True
        h = np.asarray(view.heights)
        x0, y0 = float(view.x0), float(view.y0)
        x1, y1 = x0 + h.shape[0] * float(view.cell), y0 + h.shape[1] * float(view.cell)
        c = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        seg = np.stack([c, np.roll(c, -1, axis=0)], axis=1)
        seg = np.concatenate([seg, np.full((4, 2, 1), 0.002)], axis=2)
        if self.map_outline is None:
            self.map_outline = self.scene.add_line_segments(
                "/map/window", seg, (60, 110, 60), thickness=2.0, thickness_units="screen"
            )
        else:
            self.map_outline.points = seg
            self.map_outline.visible = True
        self.map_serial = serial
        self.map_known = t.known
        return True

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
