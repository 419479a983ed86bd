"""``SimCell``: the simulated work cell behind one small API (scene, ground truth, capture, primitives).

World frame as :mod:`stablegrasp.geometry.heightmap` states: origin at the centre of the work surface, z up, metres. ``z`` in ``grasp`` and
``push`` is the world height of the TCP, the fingertip midpoint with the fingers closed (for a grasp the
lowest point the fingertips reach; how high the open tips stand is in ``world.primitives``).

After every primitive the arm is back at home (moved kinematically through the free space above the
scene) with the fingers open, so that the side camera sees the scene unobstructed. A grasp that ends
holding an object puts that object into the drop zone (``remove_object``) before it returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import HeightmapGrid, Intrinsics, heightmap_from_depth
from stablegrasp.interfaces import ObjectState
from stablegrasp.primitive import Primitive
from stablegrasp.world import cell, cell_index, primitives
from stablegrasp.world.arm import SimArm
from stablegrasp.world.cameras import COLLISION_GROUP, ColourCamera, WristDepthCamera
from stablegrasp.world.objects.model import Placement, Scene

LIFTED_FRACTION = 0.5  # an object counts as lifted when it rose by this fraction of the lift height
ON_TOP_M = 0.005  # an object is on top in a cell where its own points read within this of the cell's height
# What a loaded scene's data starts from (load_scene, settled_state): everything mj_step reads (time,
# qpos, qvel, act, solver warm start, controls, applied forces, ...).
SETTLED_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _settled_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, SETTLED_STATE))
    mujoco.mj_getState(model, data, state, SETTLED_STATE)
    return state


@dataclass(frozen=True)
class GraspOutcome(primitives.PrimitiveResult):
    """A grasp's result with the ground truth of what it lifted and held."""

    held_id: int | None = None  # the object between the fingers at the end of the hold
    drift_xy_m: np.ndarray = field(default_factory=lambda: np.zeros(2))  # Δx, Δy of the held object, TCP frame
    rotation_rad: float = 0.0  # Δq: rotation angle of the held object in the TCP frame
    lifted_ids: tuple[int, ...] = ()  # every object that rose with the gripper


class SimCell:
    """The MuJoCo cell: load a scene, read ground truth, capture heightmaps, run primitives."""

    def __init__(self, cfg: ObjectSetConfig, *, render_side: bool = False) -> None:
        self.cfg = cfg
        self.surface_z = cell.surface_z(cfg)
        self.surface_bounds = cell.surface_bounds(cfg)
        # The robot's visual meshes only matter to side-camera images (cell.build_spec).
        self.robot_visuals = render_side
        self._intrinsics = cell.wrist_intrinsics(cfg)
        self._scene: Scene | None = None
        self._side: ColourCamera | None = None
        self._wrist_colour: ColourCamera | None = None
        self._build((), *cell_index.compile_cell(cfg, (), robot_visuals=render_side))

    # ---- scene
    def load_scene(self, scene: Scene, settled: tuple[mujoco.MjModel, np.ndarray] | None = None) -> None:
        """(Re)build the cell with these objects; let them come to rest if scene.settle.

        The cell's data is a new MjData set to the SETTLED_STATE they came to rest in (its sleeping
        islands start awake), so ``settled``, the model and :meth:`settled_state` of an earlier load of
        this scene (:mod:`world.scene_cache`), gives the same cell bit for bit with nothing compiled or
        simulated. That model becomes this cell's.
        """
        if settled is None:
            model, index = cell_index.compile_cell(self.cfg, scene.objects, robot_visuals=self.robot_visuals)
            state = self._rest_state(model, index, scene.settle)
        else:
            (model, state), index = settled, cell_index.CellIndex.of(settled[0], [p.id for p in scene.objects])
        self._build(scene.objects, model, index)
        self._scene = scene
        mujoco.mj_setState(self.model, self.data, state, SETTLED_STATE)
        mujoco.mj_forward(self.model, self.data)

    def settled_state(self) -> np.ndarray:
        """The data's SETTLED_STATE; right after load_scene, the state the scene came to rest in."""
        return _settled_state(self.model, self.data)

    def _rest_state(self, model: mujoco.MjModel, index: cell_index.CellIndex, settle: bool) -> np.ndarray:
        """SETTLED_STATE of the cell at its placements with the arm at home, after settle_s of letting
        the objects fall and come to rest (the arm holding still), velocities then zeroed. A scratch
        MjData: a data that slept keeps caches of its sleeping bodies that no saved state can restore."""
        data = mujoco.MjData(model)
        cell_index.reset_robot(model, data, index)
        if settle:
            mujoco.mj_step(model, data, nstep=round(self.cfg.scene.settle_s / cell.TIMESTEP_S))
            data.qvel[:] = 0.0
        return _settled_state(model, data)

    def _build(self, placements: Sequence[Placement], model: mujoco.MjModel, index: cell_index.CellIndex) -> None:
        """The cell of this compiled model with the arm at home."""
        for camera in (self._side, self._wrist_colour):
            if camera is not None:
                camera.close()
        self.model, self.index = model, index
        self.data = mujoco.MjData(self.model)
        cell_index.reset_robot(self.model, self.data, self.index)
        self.arm = SimArm(self.model, self.data, self.index)
        self.home = self.arm.joints()
        self.camera = WristDepthCamera(self.model, self.data, self.index, self.cfg.camera, self._intrinsics)
        self._side = ColourCamera(self.model, self.data, self.index.side_camera)
        self._wrist_colour = ColourCamera(self.model, self.data, self.index.wrist_camera, headlight=False,
                                          exposure=cell.WRIST_EXPOSURE)
        self._classes = {p.id: p.model.class_name for p in placements}
        self._removed: set[int] = set()
        self._camera_T_tcp = self._camera_to_tcp()
        object_bodies = list(self.index.object_bodies.values())
        self._object_geoms = np.flatnonzero(np.isin(self.model.geom_bodyid, object_bodies)
                                            & (self.model.geom_group != COLLISION_GROUP))

    def _camera_to_tcp(self) -> np.ndarray:
        world_T_tcp = self.arm.state().tcp_pose
        camera_T_tcp: np.ndarray = np.linalg.inv(self.camera.pose()) @ world_T_tcp
        return camera_T_tcp

    # ---- ground truth
    def objects(self) -> list[ObjectState]:
        """Every object still in the scene: id, class, world_T_object."""
        return [ObjectState(i, self._classes[i], self._object_pose(i))
                for i in sorted(self._classes) if i not in self._removed]

    def object_xy(self, object_id: int) -> tuple[float, float]:
        x, y = self.data.xpos[self.index.object_bodies[object_id]][:2]
        return float(x), float(y)

    def _object_pose(self, object_id: int) -> np.ndarray:
        body = self.index.object_bodies[object_id]
        pose = np.eye(4)
        pose[:3, :3] = self.data.xmat[body].reshape(3, 3)
        pose[:3, 3] = self.data.xpos[body]
        return pose

    def remove_object(self, object_id: int) -> None:
        """Take an object out of the scene: parked above the drop zone, invisible, colliding with nothing.

        It floats (gravity compensated) so that it never disturbs anything, and has alpha 0 so that
        neither the wrist camera's rays nor the side camera see it.
        """
        body = self.index.object_bodies[object_id]
        geoms = np.flatnonzero(self.model.geom_bodyid == body)
        self.model.geom_contype[geoms] = 0
        self.model.geom_conaffinity[geoms] = 0
        self.model.geom_rgba[geoms, 3] = 0.0
        self.model.body_gravcomp[body] = 1.0
        adr = self.index.object_qpos[object_id]
        slot = len(self._removed)
        self.data.qpos[adr:adr + 3] = (cell.DROP_ZONE_XY[0], cell.DROP_ZONE_XY[1], 0.1 + 0.05 * slot)
        dof = self.model.jnt_dofadr[self.model.body_jntadr[body]]
        self.data.qvel[dof:dof + 6] = 0.0
        self._removed.add(object_id)
        mujoco.mj_forward(self.model, self.data)

    # ---- cameras
    def capture_heightmap(self, center_xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wrist camera straight down above center_xy at capture_height_m: (heightmap, depth, world_T_camera)."""
        heightmap, depth, pose, _ = self.capture_object_cells(center_xy, None)
        return heightmap, depth, pose

    def capture_object_cells(self, center_xy: tuple[float, float], object_id: int | None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`capture_heightmap`, and the heightmap's cells (N, N) bool where the wrist camera sees
        object ``object_id`` on top (None for no object): its points make the cell's height, within
        ``ON_TOP_M``: what an instance mask of the wrist image would give a real cell, which has none."""
        self.arm.teleport(self.view_joints(center_xy))
        grid = HeightmapGrid(self.cfg.heightmap, (float(center_xy[0]), float(center_xy[1])))
        depth, body = self.camera.capture_labelled(self.camera.region_seeing(self._box_column(grid)))
        pose = self.camera.pose()
        heightmap = heightmap_from_depth(depth, self._intrinsics, pose, grid, self.surface_z, self.surface_bounds)
        if object_id is None:
            return heightmap, depth, pose, None
        own = np.where(body == self.index.object_bodies[object_id], depth, 0.0)
        own_heights = heightmap_from_depth(own, self._intrinsics, pose, grid, self.surface_z, self.surface_bounds)
        with np.errstate(invalid="ignore"):
            cells = (own_heights > 0) & (np.abs(own_heights - heightmap) < ON_TOP_M)  # False where unseen (NaN)
        return heightmap, depth, pose, cells

    def _box_column(self, grid: HeightmapGrid) -> np.ndarray:
        """The 8 world corners of the heightmap's box from the surface up to the top of the tallest
        visible object that reaches into it: every depth pixel whose point can fall in the heightmap
        sees this column, so a capture casts only those (the depth image is 0 elsewhere)."""
        (x0, x1), (y0, y1) = grid.extent
        geoms = self._object_geoms[self.model.geom_rgba[self._object_geoms, 3] > 0]
        rot = self.data.geom_xmat[geoms].reshape(-1, 3, 3)
        centre = self.data.geom_xpos[geoms] + np.einsum("gij,gj->gi", rot, self.model.geom_aabb[geoms, :3])
        half = np.einsum("gij,gj->gi", np.abs(rot), self.model.geom_aabb[geoms, 3:])
        inside = ((centre[:, 0] + half[:, 0] > x0) & (centre[:, 0] - half[:, 0] < x1)
                  & (centre[:, 1] + half[:, 1] > y0) & (centre[:, 1] - half[:, 1] < y1))
        top = float((centre[inside, 2] + half[inside, 2]).max(initial=self.surface_z))
        return grid.column(self.surface_z, top)

    def view_joints(self, center_xy: tuple[float, float]) -> np.ndarray:
        """Arm joints that put the wrist camera capture_height_m above center_xy looking straight down
        (any camera yaw will do); a UserError when no arm pose does.

        The primitives start from here, so the pose is the one the straight tool line from home ends
        on: the IK solution nearest home is, for targets near (-0.14, 0.17) m, on the other shoulder
        branch, from which every grasp's descent put the forearm into the table (docs/diagnosis.md).
        Where that line has no path, the solution nearest home."""
        height = self.surface_z + self.cfg.camera.capture_height_m
        for yaw in (0.0, np.pi / 2, -np.pi / 2, np.pi):
            # The camera's OpenCV axes are parallel to the TCP's (cell.py), so the same down pose fits.
            world_T_tcp = primitives.top_down_pose(center_xy[0], center_xy[1], height, yaw) @ self._camera_T_tcp
            path = self.arm.kin.linear_path(self.home, world_T_tcp)
            q = path[-1] if not isinstance(path, str) else self.arm.kin.ik(world_T_tcp, self.home)
            # Only the view pose itself is checked: capture puts the arm there kinematically, and the
            # demo's motion planner finds (and checks) its own way there.
            if q is not None and self.arm.check_joints(q, along_path=False) is None:
                return q
        raise UserError(f"no arm pose puts the wrist camera above {tuple(np.round(center_xy, 3))}")

    def render_side(self, width: int = cell.SIDE_CAMERA_SIZE[0], height: int = cell.SIDE_CAMERA_SIZE[1]) -> np.ndarray:
        """The side camera's RGB image (H, W, 3) uint8."""
        assert self._side is not None  # made by _build, which __init__ calls
        return self._side.render(width, height)

    @property
    def side_camera(self) -> tuple[Intrinsics, np.ndarray]:
        """(intrinsics at the default 640x480, world_T_camera in OpenCV axes)."""
        assert self._side is not None  # made by _build, which __init__ calls
        return cell.side_intrinsics(*cell.SIDE_CAMERA_SIZE), self._side.pose()

    def render_wrist(self, width: int, height: int) -> np.ndarray:
        """The wrist camera's colour image (H, W, 3) uint8 from where the arm is, with the depth
        image's fields of view (:meth:`wrist_colour_intrinsics`), as a RealSense's colour stream
        aligned to its depth would give it at that size."""
        assert self._wrist_colour is not None  # made by _build, which __init__ calls
        return self._wrist_colour.render(width, height)

    def visible_fractions(self, camera: str, width: int, height: int) -> dict[int, float]:
        """Object id -> the share of the object that the others leave in sight of ``camera`` (``"side"``
        or ``"wrist"``, the wrist camera's colour stream from where the arm is now) in a ``width`` x
        ``height`` image: its pixels in the scene over its pixels with every other object hidden (0 for
        an object that shows no pixel alone). What the arm hides counts against neither."""
        colour = self._side if camera == "side" else self._wrist_colour
        assert colour is not None  # made by _build, which __init__ calls
        bodies = {i: self.index.object_bodies[i] for i in self._classes if i not in self._removed}

        def body_seen() -> np.ndarray:  # (H, W) body id at each pixel, -1 where no geom
            geoms = colour.segment(width, height)
            return np.where(geoms >= 0, self.model.geom_bodyid[geoms], -1)

        seen = body_seen()
        alpha = self.model.geom_rgba[:, 3].copy()
        fractions = {}
        try:
            for i, body in bodies.items():
                others = np.isin(self.model.geom_bodyid, [b for b in bodies.values() if b != body])
                self.model.geom_rgba[others, 3] = 0.0
                alone = int((body_seen() == body).sum())
                self.model.geom_rgba[:, 3] = alpha
                fractions[i] = int((seen == body).sum()) / alone if alone else 0.0
        finally:
            self.model.geom_rgba[:, 3] = alpha
        return fractions

    def wrist_colour_intrinsics(self, width: int, height: int) -> Intrinsics:
        c = self.cfg.camera
        return Intrinsics.from_fov(width, height, c.hfov_deg, c.vfov_deg)

    # ---- primitives
    def grasp(self, x: float, y: float, z: float, yaw: float) -> GraspOutcome:
        records: dict[str, tuple[np.ndarray, dict[int, np.ndarray]]] = {}

        def snapshot(name: str) -> None:
            records[name] = (self.arm.state().tcp_pose, {o.id: o.pose for o in self.objects()})

        result = primitives.grasp(self.arm, x, y, z, yaw, self.cfg.primitive,
                                  on_closed=lambda: snapshot("closed"), on_held=lambda: snapshot("held"))
        if not result.executed:
            return GraspOutcome(False, result.refused)
        (tcp0, poses0), (tcp1, poses1) = records["closed"], records["held"]
        rise = self.cfg.primitive.lift_height_m * LIFTED_FRACTION
        lifted = tuple(i for i in poses1 if poses1[i][2, 3] - poses0[i][2, 3] > rise)
        held = self._held_object(lifted)
        drift, rotation = np.zeros(2), 0.0
        if held is not None:
            before = np.linalg.inv(tcp0) @ poses0[held]
            after = np.linalg.inv(tcp1) @ poses1[held]
            drift = after[:2, 3] - before[:2, 3]
            turn = before[:3, :3].T @ after[:3, :3]
            rotation = float(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
            self.remove_object(held)
        self._return_home()
        return GraspOutcome(True, object_detected=result.object_detected, held_id=held, drift_xy_m=drift,
                            rotation_rad=rotation, lifted_ids=lifted)

    def check(self, primitive: Primitive, x: float, y: float, z: float, yaw: float) -> str | None:
        """Why :meth:`grasp` or :meth:`push` at this pose would be refused now, or None; nothing moves."""
        return primitives.check(self.arm, primitive, x, y, z, yaw, self.cfg.primitive)

    def push(self, x: float, y: float, z: float, yaw: float) -> primitives.PrimitiveResult:
        result = primitives.push(self.arm, x, y, z, yaw, self.cfg.primitive)
        if result.executed:
            self._return_home()
        return result

    def _held_object(self, lifted: tuple[int, ...]) -> int | None:
        """The lifted object touching most finger pads (pads of both fingers first)."""
        pads = {int(g): k // 2 for k, g in enumerate(self.index.pad_geoms)}  # geom -> finger 0 / 1
        bodies = {self.index.object_bodies[i]: i for i in lifted}
        touching: dict[int, set[int]] = {}
        for g1, g2 in self.data.contact.geom[: self.data.ncon].tolist():
            for pad, other in ((g1, g2), (g2, g1)):
                if pad in pads and self.model.geom_bodyid[other] in bodies:
                    touching.setdefault(bodies[self.model.geom_bodyid[other]], set()).add(pads[pad])
        if not touching:
            return None
        return max(touching, key=lambda i: len(touching[i]))

    def _return_home(self) -> None:
        self.arm.open_gripper()
        self.arm.teleport(self.home)
