"""The RealSense backend against a fake pyrealsense2 module (the calls it makes, the data it returns)."""

from types import SimpleNamespace

import numpy as np
import pytest

from stablegrasp.hardware.cell_config import CameraSettings
from stablegrasp.hardware.errors import DeviceUnavailable
from stablegrasp.hardware.realsense import RealSenseCamera

H, W = 48, 64
SCALE = 0.00025  # the L515's depth unit; D4xx use 0.001


class _Frame:
    def __init__(self, data, intrinsics=None):
        self.data, self.intrinsics = data, intrinsics

    def get_data(self):
        return self.data

    def get_profile(self):
        return SimpleNamespace(as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=lambda: self.intrinsics))


class _Frames:
    def __init__(self, depth, color, aligned=False):
        self.depth, self.color, self.aligned = depth, color, aligned

    def get_depth_frame(self):
        return self.depth

    def get_color_frame(self):
        return self.color

    def get_infrared_frame(self, index):
        return _Frame(self.color.data[..., 0].copy())


def fake_rs(devices, log):
    """Just enough of pyrealsense2 for RealSenseCamera: enums, context, config, pipeline, align, filters."""
    enum = SimpleNamespace
    intr = SimpleNamespace(width=W, height=H, fx=50.0, fy=51.0, ppx=31.5, ppy=23.5, coeffs=[0.1, 0, 0, 0, 0])

    class Device:
        def __init__(self, serial):
            self.serial = serial

        def get_info(self, key):
            return {"serial": self.serial, "name": "Intel RealSense D435", "fw": "5.16.0.1"}[key]

        def first_depth_sensor(self):
            return SimpleNamespace(get_depth_scale=lambda: SCALE)

    class Pipeline:
        def start(self, config):
            log.append(("start", config.streams))
            return SimpleNamespace(get_device=lambda: Device(devices[0]))

        def stop(self):
            log.append(("stop",))

        def wait_for_frames(self, timeout_ms):
            raw = np.full((H, W), int(0.45 / SCALE), np.uint16)
            raw[10:20, 10:20] = 0  # a hole
            raw[0, 0] = int(3.0 / SCALE)  # beyond max_depth_m
            return _Frames(_Frame(raw, intr), _Frame(np.full((H, W, 3), 90, np.uint8)))

    class Config:
        def __init__(self):
            self.streams = []

        def enable_device(self, serial):
            log.append(("device", serial))

        def enable_stream(self, *args):
            self.streams.append(args[0])

    class Filter:
        def __init__(self, name, *args):
            self.name = name

        def set_option(self, option, value):
            log.append((self.name, option, value))

        def process(self, frame):
            log.append(("process", self.name))
            return frame

    def make(name):
        return lambda *args: Filter(name, *args)

    return SimpleNamespace(
        __version__="2.59.1",
        camera_info=enum(serial_number="serial", name="name", firmware_version="fw"),
        stream=enum(depth="depth", color="color", infrared="infrared"),
        format=enum(z16="z16", bgr8="bgr8", y8="y8"),
        option=enum(filter_magnitude="magnitude", filter_smooth_alpha="alpha", filter_smooth_delta="delta",
                    holes_fill="holes_fill"),
        context=lambda: SimpleNamespace(query_devices=lambda: [Device(s) for s in devices]),
        config=Config,
        pipeline=Pipeline,
        align=lambda stream: SimpleNamespace(process=lambda frames: (log.append(("align", stream)), frames)[1]),
        disparity_transform=lambda to_disparity: Filter(f"disparity_{to_disparity}"),
        spatial_filter=make("spatial"),
        temporal_filter=make("temporal"),
        hole_filling_filter=make("hole_filling"),
    )


def test_depth_in_metres_aligned_and_filtered_in_order():
    log = []
    flange = np.eye(4)
    flange[:3, 3] = [0.1, 0.2, 0.5]
    mount = np.eye(4)
    mount[:3, 3] = [0.0, 0.05, 0.02]
    settings = CameraSettings(hole_filling=True, warmup_frames=2, max_depth_m=2.0)
    camera = RealSenseCamera(settings, lambda: flange, mount, rs=fake_rs(["123"], log))
    depth = camera.capture()
    assert depth.shape == (H, W) and depth.dtype == np.float32
    assert depth[30, 30] == pytest.approx(0.45)
    assert np.all(depth[10:20, 10:20] == 0) and depth[0, 0] == 0
    assert camera.intrinsics.fx == 50.0 and camera.intrinsics.cy == 23.5
    np.testing.assert_allclose(camera.distortion, [0.1, 0, 0, 0, 0])
    np.testing.assert_allclose(camera.pose(), flange @ mount)
    assert camera.info.depth_scale_m == SCALE and camera.info.name == "Intel RealSense D435"
    assert ("start", ["depth", "color"]) in log and ("align", "color") in log
    order = [entry[1] for entry in log if entry[0] == "process"][:5]
    assert order == ["disparity_True", "spatial", "temporal", "disparity_False", "hole_filling"]
    assert ("spatial", "magnitude", settings.spatial_magnitude) in log
    assert camera.capture_image().shape == (H, W)


def test_depth_alignment_uses_infrared_and_no_align():
    log = []
    camera = RealSenseCamera(CameraSettings(align_to="depth", spatial=False, temporal=False), lambda: np.eye(4), np.eye(4),
                             rs=fake_rs(["123"], log))
    assert ("start", ["depth", "infrared"]) in log
    assert not any(entry[0] == "align" for entry in log) and not any(entry[0] == "process" for entry in log)
    assert camera.capture_image().dtype == np.uint8


@pytest.mark.parametrize("devices, serial, message", [([], "", "no RealSense camera"), (["1", "2"], "", "set camera.serial"),
                                                      (["1"], "9", "RealSense 9 not found")])
def test_device_selection_errors(devices, serial, message):
    with pytest.raises(DeviceUnavailable, match=message):
        RealSenseCamera(CameraSettings(serial=serial), lambda: np.eye(4), np.eye(4), rs=fake_rs(devices, []))
