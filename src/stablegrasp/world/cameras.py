"""The cell's cameras: the wrist depth camera (``interfaces.DepthCamera``), and rendered RGB images of the
fixed side camera and of the wrist camera's colour stream.

Poses are world_T_camera in OpenCV axes (x right, y down, z along the optical axis). A MuJoCo camera
looks along its own -z with +y up, i.e. half a turn about x from the OpenCV frame.

The wrist depth image is ray-cast (``mujoco.mj_multiRay``, no OpenGL): one ray through each pixel
centre, depth = distance along the ray times its cosine to the optical axis. Returns nearer than
``cfg.camera.min_range_m`` or farther than ``max_range_m`` are invalid (0), as on an L515. During a
capture the robot's geoms and the collision twins of visual meshes (geom group 3) are made invisible
(alpha 0), which the rays skip: the camera sees the scene's visual surfaces only (the fingers would be
invalid anyway: they sit nearer than the L515's minimum range).

A capture may cast only a rectangle of pixels (``capture(region=...)``) and leave the rest 0: the
simulated cell casts the pixels that can see the heightmap's box (its footprint up to the tallest
object standing in it), a quarter to a half of the image, which gives the same heightmap for a
fraction of the rays (about 1.3 us a ray on simple parts, 3 us on the 2000-face YCB meshes).
"""

from __future__ import annotations

import mujoco
import numpy as np

from stablegrasp.config import CameraConfig
from stablegrasp.geometry.heightmap import Intrinsics, pixels_seeing
from stablegrasp.world.cell import SIDE_CAMERA_SIZE
from stablegrasp.world.cell_index import CellIndex

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
COLLISION_GROUP = 3  # Menagerie robots and world.objects.mjcf put collision-only twins here


def camera_pose(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """world_T_camera (4x4, OpenCV axes) of a MuJoCo camera in the current state."""
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ _MJ_TO_CV
    pose[:3, 3] = data.cam_xpos[camera_id]
    return pose


class WristDepthCamera:
    """The wrist camera of the simulated cell: a pinhole ray caster with ``cfg.camera``'s intrinsics."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, index: CellIndex,
                 config: CameraConfig, intrinsics: Intrinsics) -> None:
        self.model, self.data, self.index, self.config = model, data, index, config
        self._intrinsics = intrinsics
        robot = np.isin(model.geom_bodyid, index.robot_bodies)
        self._hidden = np.flatnonzero(robot | (model.geom_group == COLLISION_GROUP))
        self._groups = np.array([g != COLLISION_GROUP for g in range(mujoco.mjNGROUP)], np.uint8)
        u, v = np.meshgrid(np.arange(intrinsics.width), np.arange(intrinsics.height))
        rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)], -1)
        self._rays_camera = rays / np.linalg.norm(rays, axis=-1, keepdims=True)  # (H, W, 3) unit, OpenCV axes
        self._body = int(model.cam_bodyid[index.wrist_camera])

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    def pose(self) -> np.ndarray:
        return camera_pose(self.data, self.index.wrist_camera)

    def capture(self, region: tuple[slice, slice] | None = None) -> np.ndarray:
        """Depth image (H, W) float32, metres along the optical axis, 0 where invalid; with ``region``
        (rows, cols) only those pixels are cast and the rest are 0."""
        return self.capture_labelled(region)[0]

    def capture_labelled(self, region: tuple[slice, slice] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`capture`'s depth image, and beside it (H, W) int32 the body each pixel's ray met
        (-1 where it met none or was not cast): the simulator's instance segmentation."""
        h, w = self._intrinsics.height, self._intrinsics.width
        rows, cols = region or (slice(0, h), slice(0, w))
        rays = self._rays_camera[rows, cols]
        world_T_camera = self.pose()
        directions = np.ascontiguousarray((rays @ world_T_camera[:3, :3].T).reshape(-1))
        n = rays.shape[0] * rays.shape[1]
        distance, geom = np.zeros(n), np.zeros(n, np.int32)
        alpha = self.model.geom_rgba[self._hidden, 3].copy()
        self.model.geom_rgba[self._hidden, 3] = 0.0
        try:
            mujoco.mj_multiRay(self.model, self.data, world_T_camera[:3, 3].copy(), directions, self._groups, 1,
                               self._body, geom, distance, None, n, self.config.max_range_m / float(rays[..., 2].min()))
        finally:
            self.model.geom_rgba[self._hidden, 3] = alpha
        depth = np.zeros((h, w), np.float32)
        depth[rows, cols] = np.where(distance >= 0, distance * rays[..., 2].reshape(-1), 0.0).reshape(rays.shape[:2])
        depth[(depth < self.config.min_range_m) | (depth > self.config.max_range_m)] = 0.0
        body = np.full((h, w), -1, np.int32)
        body[rows, cols] = np.where(geom >= 0, self.model.geom_bodyid[np.maximum(geom, 0)], -1).reshape(rays.shape[:2])
        return depth, body

    def region_seeing(self, corners_world: np.ndarray, margin_px: int = 2) -> tuple[slice, slice]:
        """The pixel rectangle (rows, cols) that sees every point of the convex hull of these world
        points (K, 3), widened by ``margin_px`` (:func:`~stablegrasp.geometry.heightmap.pixels_seeing`)."""
        return pixels_seeing(corners_world, self._intrinsics, self.pose(), margin_px)


class ColourCamera:
    """A rendered RGB camera of the cell (the fixed side camera, or the wrist camera's colour
    stream); one renderer per image size, created on first use.

    ``headlight=False`` renders without the diffuse light of MuJoCo's headlight, which shines from the
    camera itself: from the wrist's view straight down it adds to the overhead light on every top face,
    where a real wrist camera carries no light. ``exposure`` scales every light for this camera's
    images, as a real camera's exposure time would: straight below the overhead light a flat top face
    reflects it into the camera, and at 1.0 a red cap's top clips to 255 in red.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, camera_id: int, *, headlight: bool = True,
                 exposure: float = 1.0) -> None:
        self.model, self.data, self.camera_id = model, data, camera_id
        self.headlight, self.exposure = headlight, exposure
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def pose(self) -> np.ndarray:
        return camera_pose(self.data, self.camera_id)

    def render(self, width: int = SIDE_CAMERA_SIZE[0], height: int = SIDE_CAMERA_SIZE[1]) -> np.ndarray:
        """RGB image (H, W, 3) uint8; shadows and reflections off (they cost 5x the render time)."""
        renderer = self._renderer(width, height)
        m, head = self.model, self.model.vis.headlight
        lights = (m.light_diffuse, m.light_specular, m.light_ambient, head.diffuse, head.ambient, head.specular)
        saved = [light.copy() for light in lights]
        for light in lights:
            light *= self.exposure
        if not self.headlight:
            head.diffuse[:] = 0.0
        try:
            renderer.update_scene(self.data, camera=self.camera_id)
            image: np.ndarray = renderer.render().copy()
        finally:
            for light, value in zip(lights, saved):
                light[:] = value
        return image

    def segment(self, width: int, height: int) -> np.ndarray:
        """(H, W) int: the id of the geom seen at each pixel of the image :meth:`render` gives at this size,
        -1 where none (geoms with alpha 0 are not seen)."""
        renderer = self._renderer(width, height)
        renderer.enable_segmentation_rendering()
        try:
            renderer.update_scene(self.data, camera=self.camera_id)
            ids, kinds = np.moveaxis(renderer.render(), -1, 0)
        finally:
            renderer.disable_segmentation_rendering()
        return np.where(kinds == int(mujoco.mjtObj.mjOBJ_GEOM), ids, -1)

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        """The renderer of this image size, made on first use; shadows and reflections off."""
        renderer = self._renderers.get((width, height))
        if renderer is None:
            renderer = mujoco.Renderer(self.model, height=height, width=width)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            self._renderers[(width, height)] = renderer
        return renderer

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
