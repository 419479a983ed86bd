"""Wrist RealSense through pyrealsense2: :class:`stablegrasp.interfaces.DepthCamera`.

Depth is aligned to the stream the heightmap and the hand-eye calibration use (``camera.align_to``):
``color`` aligns depth to the colour stream (``rs.align``), so depth pixels, intrinsics and the
calibrated camera frame are the colour camera's; ``depth`` keeps the depth stream and uses its
infrared image 1, which shares the depth camera's frame. Intrinsics and depth scale are read from the
device; the SDK's spatial, temporal and hole-filling filters run on the aligned depth (in disparity
space, as librealsense recommends, for spatial and temporal) with the settings' parameters.

Supported devices: current librealsense (pyrealsense2 2.59 is pinned here) supports the D400 family
(D405, D415, D435/D435i, D455, D457). The L515 the paper used was removed in librealsense 2.54.1;
the last releases that drive it are 2.50.0 and 2.51.1. A D435 or D455 is the usual substitute; see
docs/real-cell.md for using either. pyrealsense2 is imported only when a camera is opened.

Frames: ``pose()`` is world_T_camera = world_T_flange (from the arm) @ flange_T_camera (hand-eye),
OpenCV axes. Depth images are metres along the optical axis, 0 where invalid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.hardware.cell_config import CameraSettings
from stablegrasp.hardware.errors import DeviceUnavailable, HardwareError


def import_pyrealsense2() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise DeviceUnavailable("pyrealsense2 is not installed: pip install 'stablegrasp[real]'") from None
    return rs


@dataclass(frozen=True)
class CameraInfo:
    """What `stablegrasp real check` reports."""

    name: str
    serial: str
    firmware: str
    sdk_version: str
    depth_scale_m: float


class RealSenseCamera:
    """A started RealSense pipeline on the wrist."""

    def __init__(
        self,
        settings: CameraSettings,
        flange_pose: Callable[[], np.ndarray],
        flange_T_camera: np.ndarray,
        rs: Any | None = None,
    ) -> None:
        """``flange_pose()``: world_T_flange now; ``rs``: the pyrealsense2 module (imported when None)."""
        self._rs = rs = rs or import_pyrealsense2()
        self._settings = s = settings
        self._flange_pose = flange_pose
        self._flange_T_camera = np.asarray(flange_T_camera, dtype=float)
        device = self._find_device()
        config = rs.config()
        config.enable_device(device.get_info(rs.camera_info.serial_number))
        config.enable_stream(rs.stream.depth, s.width, s.height, rs.format.z16, s.fps)
        if s.align_to == "color":
            config.enable_stream(rs.stream.color, s.color_width, s.color_height, rs.format.bgr8, s.fps)
        else:
            config.enable_stream(rs.stream.infrared, 1, s.width, s.height, rs.format.y8, s.fps)
        self._pipeline = rs.pipeline()
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as exc:
            raise DeviceUnavailable(f"RealSense would not start the configured streams ({exc}); check camera.* sizes")
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._align = rs.align(rs.stream.color) if s.align_to == "color" else None
        self._filters = self._build_filters()
        self.info = CameraInfo(
            name=device.get_info(rs.camera_info.name),
            serial=device.get_info(rs.camera_info.serial_number),
            firmware=device.get_info(rs.camera_info.firmware_version),
            sdk_version=getattr(rs, "__version__", "unknown"),
            depth_scale_m=self._depth_scale,
        )
        self._intrinsics: Intrinsics | None = None
        self.distortion = np.zeros(5)
        for _ in range(s.warmup_frames + 1):
            self._frames()

    def _find_device(self) -> Any:
        devices = list(self._rs.context().query_devices())
        serials = [d.get_info(self._rs.camera_info.serial_number) for d in devices]
        if not devices:
            raise DeviceUnavailable("no RealSense camera is connected (check the USB 3 cable; `rs-enumerate-devices`)")
        if self._settings.serial:
            if self._settings.serial not in serials:
                raise DeviceUnavailable(f"RealSense {self._settings.serial} not found; connected: {', '.join(serials)}")
            return devices[serials.index(self._settings.serial)]
        if len(devices) > 1:
            raise DeviceUnavailable(f"several RealSense cameras connected ({', '.join(serials)}): set camera.serial")
        return devices[0]

    def _build_filters(self) -> list[Any]:
        rs, s = self._rs, self._settings
        option = rs.option
        chain: list[Any] = []
        if s.spatial or s.temporal:
            chain.append(rs.disparity_transform(True))
        if s.spatial:
            spatial = rs.spatial_filter()
            spatial.set_option(option.filter_magnitude, s.spatial_magnitude)
            spatial.set_option(option.filter_smooth_alpha, s.spatial_alpha)
            spatial.set_option(option.filter_smooth_delta, s.spatial_delta)
            chain.append(spatial)
        if s.temporal:
            temporal = rs.temporal_filter()
            temporal.set_option(option.filter_smooth_alpha, s.temporal_alpha)
            temporal.set_option(option.filter_smooth_delta, s.temporal_delta)
            chain.append(temporal)
        if s.spatial or s.temporal:
            chain.append(rs.disparity_transform(False))
        if s.hole_filling:
            hole_filling = rs.hole_filling_filter()
            hole_filling.set_option(option.holes_fill, s.hole_filling_mode)
            chain.append(hole_filling)
        return chain

    def _frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(depth metres, grey image, RGB image or None) of the next frame set, all in the aligned
        stream's pixels; RGB only when depth is aligned to colour (the infrared stream has none)."""
        try:
            frames = self._pipeline.wait_for_frames(self._settings.timeout_ms)
        except RuntimeError as exc:
            raise HardwareError(f"RealSense gave no frames within {self._settings.timeout_ms} ms ({exc})") from None
        rgb = None
        if self._align is not None:
            frames = self._align.process(frames)
            bgr = np.asanyarray(frames.get_color_frame().get_data())
            image, rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        else:
            image = np.asanyarray(frames.get_infrared_frame(1).get_data()).copy()
        depth_frame = frames.get_depth_frame()
        for block in self._filters:
            depth_frame = block.process(depth_frame)
        depth = np.asanyarray(depth_frame.get_data()).astype(np.float32) * self._depth_scale
        depth[depth > self._settings.max_depth_m] = 0.0
        if self._intrinsics is None:
            intr = depth_frame.get_profile().as_video_stream_profile().get_intrinsics()
            self._intrinsics = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)
            self.distortion = np.asarray(intr.coeffs, dtype=float)
        return depth, image, rgb

    @property
    def intrinsics(self) -> Intrinsics:
        assert self._intrinsics is not None  # read from the first frame in __init__
        return self._intrinsics

    def pose(self) -> np.ndarray:
        return self._flange_pose() @ self._flange_T_camera

    def capture(self) -> np.ndarray:
        return self._frames()[0]

    def capture_image(self) -> np.ndarray:
        """A grey (H, W) uint8 image in the same pixels as the depth (for the ChArUco board)."""
        return self._frames()[1]

    def capture_rgbd(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Depth (H, W) metres and the RGB (H, W, 3) uint8 image of the same frame set, in the same
        pixels; RGB None when depth is aligned to the infrared stream (for recordings)."""
        depth, _, rgb = self._frames()
        return depth, rgb

    def stop(self) -> None:
        self._pipeline.stop()
