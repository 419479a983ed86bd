"""The simulated cell behind the task planner's :class:`~stablegrasp.task.planner.Workcell`.

Side camera + OpenCV perception for `look`, OMPL-planned and Ruckig-timed moves of the wrist camera,
`SimCell`'s primitives. Nothing here hands ground truth to the planner: `holding` is what a real
gripper reports (an object between the fingers after the lift); in simulation that is read from the
finger contacts. The truth about which object was held is kept aside (`held_truth`) for the demo's
report only.

Free-space motion is kinematic in the simulator (see :mod:`stablegrasp.world.arm`): a planned path is
followed by setting the joints along its time law, which is also how the GIF is drawn. A grasp that
holds an object ends with the cell putting it into the drop zone, so `place_held` has nothing left to
do in simulation.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import SurfaceBounds
from stablegrasp.interfaces import CAMERA_VIEWS
from stablegrasp.perception.detect import Detection, side_image_size
from stablegrasp.perception.teaching import OVERVIEW_XY, PALETTE_SETS, Appearance, lone_area, median_areas
from stablegrasp.planning.motion import plan_joint_path
from stablegrasp.planning.validity import CollisionChecker
from stablegrasp.primitive import Primitive
from stablegrasp.task.planner import GraspResult
from stablegrasp.task.views import TaughtView, View
from stablegrasp.world.cell import side_intrinsics
from stablegrasp.world.cameras import WristDepthCamera
from stablegrasp.world.objects.model import Scene
from stablegrasp.world.primitives import PrimitiveResult
from stablegrasp.world.scenes import ORIENTATION, class_names, make_scene, object_models
from stablegrasp.world.sim import SimCell

FRAME_PERIOD_S = 0.25  # GIF frames along a planned motion, seconds of motion apart
PLANNING_TIMEOUT_S = 2.0
TEACH_SEED = 950_000  # scenes of one part to teach a class's colour from: seeds no other use draws
TEACH_VIEWS = 4  # scenes per class, the part dropped anyhow, as a user would show it lying each way
TEACH_TRIES = 1000

Frame = Callable[[], None]


class _RecordingArm:
    """The cell's arm, with a frame drawn after every motion a primitive commands."""

    RECORDED = ("move_joints", "move_linear", "open_gripper", "close_gripper", "wait")

    def __init__(self, arm, frame: Frame) -> None:
        self._arm, self._frame = arm, frame

    def __getattr__(self, name: str):
        attr = getattr(self._arm, name)
        if name not in self.RECORDED:
            return attr

        def recorded(*args, **kwargs):
            result = attr(*args, **kwargs)
            self._frame()
            return result

        return recorded


class SideView(View):
    """Perception of the simulated side camera for one object set, at the image size perception asks
    for the set (:func:`~stablegrasp.perception.detect.side_image_size`).

    Build it on a cell with no objects loaded and the arm at home (the reference image is taken then);
    it then measures the area one part of each class covers in its images, lying as the set's parts
    lie, as the overview is taught to (:func:`_alone_looks`), and leaves the last such scene loaded.
    ``learned``: as :class:`~stablegrasp.task.views.View`'s, with the side camera's classifier.
    """

    def __init__(self, sim: SimCell, *, learned: bool = True) -> None:
        super().__init__(sim.cfg, "side", learned=learned)
        self.size = side_image_size(self.models)
        self.intrinsics, self.world_T_camera = side_intrinsics(*self.size), sim.side_camera[1]
        self.background = sim.render_side(*self.size)
        areas: dict[str, list[float]] = {}
        for name, rgb in _alone_looks(sim, lambda: self.render(sim), ORIENTATION[sim.cfg.name]):
            areas.setdefault(name, []).append(lone_area(name, self.seen_area(rgb, sim.surface_z)))
        self.object_areas = median_areas(areas)

    def render(self, sim: SimCell) -> np.ndarray:
        """The side camera's image of the cell now, at the size perception asks for."""
        return sim.render_side(*self.size)


class WristOverview(TaughtView):
    """The wrist camera's overview of the simulated cell, taught as ``stablegrasp real teach`` teaches
    a real one (:mod:`stablegrasp.perception.teaching`): the empty cell from the overview, then each
    class's colour from ``TEACH_VIEWS`` scenes of one part of it alone, dropped anyhow (the first
    such seeds from ``TEACH_SEED``), as a user shows a part lying each way. The colour image is the
    size the side camera's would be for the set. Once every colour is taught, the area a part covers
    is taught (``Appearance.measured``) from as many scenes of a part alone lying as the set's parts
    lie (for teeth, the colour's scenes themselves: teeth lie anyhow). Blocks wear their palette, not class
    colours: only the empty cell is taught for them. ``learned``: as :class:`~stablegrasp.task.views.TaughtView`'s.

    Build it on a cell with no objects loaded; it leaves the last teaching scene loaded.
    """

    def __init__(self, sim: SimCell, *, learned: bool = True) -> None:
        self.size = side_image_size(object_models(sim.cfg))
        intrinsics = sim.wrist_colour_intrinsics(*self.size)
        empty, world_T_camera = self._overview(sim)
        appearance = Appearance(sim.cfg.name, intrinsics, world_T_camera, empty)
        look = lambda: self._overview(sim)[0]  # noqa: E731
        looks = _alone_looks(sim, look, "tumble")
        for name, rgb in looks:
            appearance = appearance.taught(name, rgb)
        super().__init__(sim.cfg, appearance, learned=learned)
        # A part's region depends on the colour groups, which every class's colour decides.
        lying = ORIENTATION[sim.cfg.name]
        for name, rgb in looks if lying == "tumble" else _alone_looks(sim, look, lying):
            self.appearance = self.appearance.measured(name, self.seen_area(rgb, sim.surface_z))
        self.object_areas = self.appearance.object_areas

    def _overview(self, sim: SimCell) -> tuple[np.ndarray, np.ndarray]:
        sim.arm.teleport(sim.view_joints(OVERVIEW_XY))
        return sim.render_wrist(*self.size), sim.camera.pose()

    def capture_rgbd(self, sim: SimCell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(depth (H, W) metres, RGB (H, W, 3), world_T_camera) of the overview now, depth in the colour
        image's pixels, as a RealSense aligned to colour gives them (every pixel ray-cast: about half
        a second at 640x480)."""
        rgb, pose = self._overview(sim)
        depth = WristDepthCamera(sim.model, sim.data, sim.index, sim.cfg.camera, self.intrinsics).capture()
        return depth, rgb, pose

    def render(self, sim: SimCell) -> np.ndarray:
        """The wrist camera's overview of the cell now (the arm moved there)."""
        return self._overview(sim)[0]


def _alone_looks(sim: SimCell, look: Callable[[], np.ndarray], orientation: str) -> list[tuple[str, np.ndarray]]:
    """(class, image) of each of :func:`_alone`'s scenes of every class, its part lying as
    ``orientation`` says (:func:`~stablegrasp.world.scenes.make_scene`'s), loaded one after the other
    into ``sim`` and taken by ``look``; none for a set that wears a palette (one object per colour:
    nothing to teach or count)."""
    if sim.cfg.name in PALETTE_SETS:
        return []
    looks = []
    for name in class_names(sim.cfg):
        for scene in _alone(sim.cfg, name, orientation):
            sim.load_scene(scene)
            looks.append((name, look()))
    return looks


def _alone(cfg: ObjectSetConfig, class_name: str, orientation: str) -> list[Scene]:
    """The first ``TEACH_VIEWS`` scenes of one part of ``class_name`` alone, lying as ``orientation``
    says, from ``TEACH_SEED`` on."""
    scenes = []
    for seed in range(TEACH_SEED, TEACH_SEED + TEACH_TRIES):
        scene = make_scene(cfg, seed, "alone", orientation=orientation)
        if scene.objects[0].model.class_name == class_name:
            scenes.append(scene)
            if len(scenes) == TEACH_VIEWS:
                return scenes
    raise ValueError(f"fewer than {TEACH_VIEWS} scenes of {class_name!r} alone in {TEACH_TRIES} seeds from {TEACH_SEED}")


class SimWorkcell:
    """``view``: ``"side"``, the side camera (the simulated cell's own), or ``"wrist"``, the wrist
    camera's taught overview, as a real cell perceives (:class:`WristOverview`)."""

    def __init__(self, sim: SimCell, scene: Scene, *, frame: Frame | None = None, view: str = "side") -> None:
        self.sim = sim
        self.cfg = sim.cfg
        if view not in CAMERA_VIEWS:
            raise ValueError(f"view must be one of {CAMERA_VIEWS}, not {view!r}")
        self.view: SideView | WristOverview = SideView(sim) if view == "side" else WristOverview(sim)
        sim.load_scene(scene)
        self.checker = CollisionChecker(sim.model, sim.data)
        self.frame = frame or (lambda: None)
        self.held_truth: list[int] = []  # sim only, for the report: ids of the objects grasps held
        self.planning_times_s: list[float] = []

    @property
    def surface_z(self) -> float:
        return self.sim.surface_z

    @property
    def surface_bounds(self) -> SurfaceBounds | None:
        return self.sim.surface_bounds

    def look(self) -> list[Detection]:
        if isinstance(self.view, WristOverview):
            if (reason := self.move_camera_above(OVERVIEW_XY)) is not None:
                raise UserError(f"cannot reach the overview to look: {reason}")
        else:
            self._move_to(self.sim.home)  # out of the side camera's view, as in its reference image
        return self.view.detect(self.view.render(self.sim), self.sim.surface_z)

    def move_camera_above(self, xy: tuple[float, float]) -> str | None:
        try:
            goal = self.sim.view_joints(xy)
        except UserError as exc:
            return str(exc)
        return self._move_to(goal)

    def _move_to(self, goal: np.ndarray) -> str | None:
        start = self.sim.arm.joints()
        if np.allclose(start, goal, atol=1e-4):
            return None
        self.checker.sync(self.sim.data)
        path = plan_joint_path(self.checker, start, goal, timeout=PLANNING_TIMEOUT_S)
        if path is None:
            return "no collision-free path found"
        self.planning_times_s.append(path.planning_time_s)
        traj = path.trajectory
        for t in np.arange(FRAME_PERIOD_S, traj.duration, FRAME_PERIOD_S):
            i = int(np.searchsorted(traj.times, t))
            self.sim.arm.teleport(traj.positions[min(i, len(traj.positions) - 1)])
            self.frame()
        self.sim.arm.teleport(goal)
        self.frame()
        return None

    def capture(self, xy: tuple[float, float]) -> np.ndarray:
        heightmap, _, _ = self.sim.capture_heightmap(xy)
        return heightmap

    def grasp(self, x: float, y: float, z: float, yaw: float) -> GraspResult:
        outcome = self._recorded(lambda: self.sim.grasp(x, y, z, yaw))
        if outcome.held_id is not None:
            self.held_truth.append(int(outcome.held_id))
        return GraspResult(outcome.executed, outcome.refused, outcome.object_detected, holding=outcome.held_id is not None)

    def push(self, x: float, y: float, z: float, yaw: float) -> PrimitiveResult:
        return self._recorded(lambda: self.sim.push(x, y, z, yaw))

    def check(self, primitive: Primitive, x: float, y: float, z: float, yaw: float) -> str | None:
        return self.sim.check(primitive, x, y, z, yaw)

    def place_held(self) -> None:
        """Nothing left to do: the simulated grasp already put the held object into the drop zone."""

    def _recorded(self, primitive):
        arm = self.sim.arm
        self.sim.arm = _RecordingArm(arm, self.frame)
        try:
            return primitive()
        finally:
            self.sim.arm = arm
        