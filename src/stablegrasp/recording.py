"""Recordings of the wrist camera: per frame its depth image, colour image and pose, in one folder.

A recording is what a wrist camera saw, without the camera: ``stablegrasp record`` writes the
simulator's captures, ``stablegrasp real record`` the RealSense's, and ``stablegrasp real run --replay``
puts either through the heightmap and the policy with no device. Nothing in it depends on which cell
took it but ``source``, so it sits below both cells (world, hardware) and above geometry, whose
:class:`Intrinsics` and :class:`SurfaceBounds` it stores.

Folder (format ``stablegrasp-recording``, version 1)::

    recording.json          the index below
    frame_0000_depth.npy    (H, W) depth along the optical axis; value x depth_scale_m = metres
    frame_0000_rgb.png      (H, W) 8-bit colour in the depth's pixels, when the camera has colour

``recording.json``:

- ``format``, ``version``: ``"stablegrasp-recording"``, 1.
- ``object_set``, ``overrides``: the set whose heightmap box, entropy and primitives apply, and the
  ``--set`` changes made to it (``section.key=value``).
- ``source``: what took it (``{"kind": "simulation"}``, or the RealSense's name, serial and depth unit).
- ``intrinsics``: ``width``, ``height`` (pixels of every depth image), ``fx``, ``fy``, ``cx``, ``cy`` (pixels).
- ``depth_scale_m``: metres per unit of the stored depth values. The writers store float32 metres (1.0):
  lossless for the simulator's ray-cast depth and for the RealSense's z16 units times its scale alike.
  A reader also takes integer arrays or 16-bit PNGs (``.png``) in sensor units with their scale.
- ``surface``: ``z_m``, the world height heights are measured from, and ``xy_m``, the work surface
  ``[x_min, x_max, y_min, y_max]`` (a bin's floor) or null. Without them the same depth gives another
  state: a bin's walls would enter the heightmap and every height would shift.
- ``frames``, each: ``depth`` and ``rgb`` (file names in the folder; rgb null without colour),
  ``world_T_camera`` (4x4, OpenCV camera axes in the world frame, metres; null when it was not known:
  no hand-eye calibration), ``target_xy`` (the target's world x, y in metres, or null), ``scene_seed``
  (a simulated scene's seed, or null) and ``decision`` (what the policy chose on this frame when the
  writer ran one, or null: ``primitive`` grasp|push, ``rotation``, ``row``, ``col``, ``q``, ``entropy``
  in nats, ``pose`` [x, y, z, yaw] in metres and radians).

Every file goes through :func:`stablegrasp.storage.atomic_write`, and the index is rewritten after
each frame: a recording cut short (Ctrl-C, a lost camera) holds every frame taken so far. Reading
checks everything: a damaged or hand-edited recording is a :class:`UserError` of one line.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stablegrasp.config import MAX_CAMERA_PIXELS, MAX_SEED, OBJECT_SETS
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import Intrinsics, SurfaceBounds
from stablegrasp.primitive import Primitive
from stablegrasp.storage import atomic_write, read_json, write_json
from stablegrasp.validation import from_plain, rigid_transform

FORMAT = "stablegrasp-recording"
VERSION = 1
INDEX = "recording.json"
PRIMITIVES = tuple(p.name.lower() for p in Primitive)  # as decisions are written


@dataclass(frozen=True)
class RecordedDecision:
    """What the policy chose on a frame."""

    primitive: str  # grasp | push
    rotation: int  # k of the set's R rotations
    row: int  # heightmap cell
    col: int
    q: float
    entropy: float  # nats, of the heightmap the choice was made on
    pose: tuple[float, float, float, float]  # world x, y, z (metres), yaw (radians)


@dataclass(frozen=True)
class Frame:
    """One capture: its files and what was known when it was taken."""

    depth: str  # file name in the recording's folder
    rgb: str | None
    world_T_camera: np.ndarray | None  # 4x4, OpenCV axes; None: not known (no hand-eye calibration)
    target_xy: tuple[float, float] | None  # world metres; None: not known
    scene_seed: int | None = None
    decision: RecordedDecision | None = None


@dataclass(frozen=True)
class Header:
    """What holds for every frame of a recording."""

    object_set: str
    intrinsics: Intrinsics
    surface_z_m: float
    surface_bounds: SurfaceBounds | None
    source: dict[str, Any] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    depth_scale_m: float = 1.0


@dataclass(frozen=True)
class Recording:
    folder: Path
    header: Header
    frames: tuple[Frame, ...]

    def depth_m(self, frame: Frame) -> np.ndarray:
        """The frame's depth image (H, W) float32, metres; 0, NaN or inf where invalid."""
        path = self.folder / frame.depth
        if path.suffix == ".npy":
            try:
                raw = np.load(path, allow_pickle=False)
            except Exception:  # numpy raises many kinds for a damaged file
                raise UserError(f"{path}: not a readable .npy array") from None
        else:
            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.dtype != np.uint16:
                raise UserError(f"{path}: not a 16-bit PNG depth image")
        if not isinstance(raw, np.ndarray) or raw.dtype.kind not in "iuf":
            raise UserError(f"{path}: not a depth image (an array of numbers expected)")
        _check_size(path, raw.shape, self.header.intrinsics, "depth image", 2)
        return raw.astype(np.float32) * np.float32(self.header.depth_scale_m)

    def rgb(self, frame: Frame) -> np.ndarray | None:
        """The frame's colour image (H, W, 3) uint8 RGB, or None."""
        if frame.rgb is None:
            return None
        path = self.folder / frame.rgb
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise UserError(f"{path}: not a readable PNG image")
        _check_size(path, bgr.shape, self.header.intrinsics, "colour image", 3)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _check_size(path: Path, shape: tuple[int, ...], intrinsics: Intrinsics, what: str, ndim: int) -> None:
    """(H, W) for depth, (H, W, 3) for colour, of the intrinsics' size."""
    expected = (intrinsics.height, intrinsics.width, 3)[:ndim]
    if tuple(shape) != expected:
        size = "x".join(map(str, (shape[1], shape[0], *shape[2:]))) if len(shape) >= 2 else f"of shape {tuple(shape)}"
        raise UserError(f"{path}: the {what} is {size}, the recording's intrinsics say "
                        f"{'x'.join(map(str, (expected[1], expected[0], *expected[2:])))}")


def read_recording(folder: Path) -> Recording:
    """The recording in ``folder``, its index checked and every frame's files present."""
    folder = Path(folder)
    index = folder / INDEX
    if not folder.is_dir():
        raise UserError(f"recording folder not found: {folder}")
    if not index.is_file():
        raise UserError(f"{folder}: no {INDEX}, not a recording")
    header, frames = _parse(read_json(index, "a recording"), str(index))
    for i, frame in enumerate(frames):
        for name in (frame.depth, frame.rgb):
            if name is not None and not (folder / name).is_file():
                raise UserError(f"{index}: frames[{i}]'s file {name} is missing from {folder}")
    return Recording(folder, header, frames)


class RecordingWriter:
    """Writes a new recording into ``folder``, one frame at a time."""

    def __init__(self, folder: Path, header: Header) -> None:
        self.folder = Path(folder)
        self.check_new(self.folder)
        self.header = header
        self._frames: list[dict[str, Any]] = []
        where = "the recording to write"
        _header(from_plain(_IndexDoc, self._document(), where), where)  # what is written can be read back

    @staticmethod
    def check_new(folder: Path) -> None:
        """UserError when ``folder`` already holds a recording (checked before any device opens)."""
        if (Path(folder) / INDEX).exists():
            raise UserError(f"{folder} already holds a recording: choose a new folder")

    def add(self, depth_m: np.ndarray, world_T_camera: np.ndarray | None, *,
            target_xy: tuple[float, float] | None = None, rgb: np.ndarray | None = None,
            scene_seed: int | None = None, decision: RecordedDecision | None = None) -> Frame:
        """Write one frame: depth (H, W) metres, its pose and colour (H, W, 3) RGB uint8 if known."""
        name = f"frame_{len(self._frames):04d}"
        depth_file, rgb_file = f"{name}_depth.npy", f"{name}_rgb.png"
        entry: dict[str, Any] = {
            "depth": depth_file,
            "rgb": None if rgb is None else rgb_file,
            "world_T_camera": None if world_T_camera is None else np.asarray(world_T_camera, dtype=float).tolist(),
            "target_xy": None if target_xy is None else [float(v) for v in target_xy],
            "scene_seed": scene_seed,
            "decision": None if decision is None else {**asdict(decision), "pose": [float(v) for v in decision.pose]},
        }
        frame = _frame(from_plain(_FrameDoc, entry, f"frame {name}"), f"frame {name}")
        depth = np.asarray(depth_m, dtype=np.float32)
        _check_size(self.folder / depth_file, depth.shape, self.header.intrinsics, "depth image", 2)
        atomic_write(self.folder / depth_file, lambda f: np.save(f, depth, allow_pickle=False))
        if rgb is not None:
            _check_size(self.folder / rgb_file, np.shape(rgb), self.header.intrinsics, "colour image", 3)
            ok, png = cv2.imencode(".png", cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR))
            if not ok:
                raise UserError(f"{self.folder / rgb_file}: the colour image could not be encoded")
            atomic_write(self.folder / rgb_file, lambda f: f.write(png.tobytes()))
        self._frames.append(entry)
        write_json(self.folder / INDEX, self._document())
        return frame

    def _document(self) -> dict[str, Any]:
        h, intr = self.header, self.header.intrinsics
        bounds = h.surface_bounds
        return {
            "format": FORMAT,
            "version": VERSION,
            "object_set": h.object_set,
            "overrides": list(h.overrides),
            "source": h.source,
            "intrinsics": {"width": int(intr.width), "height": int(intr.height), "fx": float(intr.fx),
                           "fy": float(intr.fy), "cx": float(intr.cx), "cy": float(intr.cy)},
            "depth_scale_m": float(h.depth_scale_m),
            "surface": {"z_m": float(h.surface_z_m),
                        "xy_m": None if bounds is None else [float(v) for v in (*bounds.x, *bounds.y)]},
            "frames": self._frames,
        }


# -- checking the index ------------------------------------------------------------------------------

Row = tuple[float, float, float, float]


@dataclass(frozen=True)
class _SurfaceDoc:
    z_m: float
    xy_m: tuple[float, float, float, float] | None = None  # x_min, x_max, y_min, y_max


@dataclass(frozen=True)
class _FrameDoc:
    depth: str
    rgb: str | None = None
    world_T_camera: tuple[Row, Row, Row, Row] | None = None
    target_xy: tuple[float, float] | None = None
    scene_seed: int | None = None
    decision: RecordedDecision | None = None


@dataclass(frozen=True)
class _IndexDoc:
    format: str
    version: int
    object_set: str
    overrides: tuple[str, ...]
    source: dict[str, Any]
    intrinsics: Intrinsics
    depth_scale_m: float
    surface: _SurfaceDoc
    frames: tuple[_FrameDoc, ...]


def _parse(raw: Any, where: str) -> tuple[Header, tuple[Frame, ...]]:
    doc = from_plain(_IndexDoc, raw, where)
    if not doc.frames:
        raise UserError(f"{where}: frames must be a list of at least one frame")
    return _header(doc, where), tuple(_frame(f, f"{where}: frames[{i}]") for i, f in enumerate(doc.frames))


def _header(doc: _IndexDoc, where: str) -> Header:
    """Everything of the index but its frames, its values checked."""
    if doc.format != FORMAT:
        raise UserError(f"{where}: not a stablegrasp recording (format {doc.format!r}, expected {FORMAT!r})")
    if doc.version != VERSION:
        raise UserError(f"{where}: recording version {doc.version}; this version reads {VERSION}")
    if doc.object_set not in OBJECT_SETS:
        raise UserError(f"{where}: object_set must be one of {', '.join(OBJECT_SETS)}, not {doc.object_set!r}")
    intr = doc.intrinsics
    for name in ("width", "height"):
        _in_range(getattr(intr, name), f"{where}: intrinsics: {name}", 1, MAX_CAMERA_PIXELS)
    for name, value in (("intrinsics: fx", intr.fx), ("intrinsics: fy", intr.fy), ("depth_scale_m", doc.depth_scale_m)):
        if value <= 0:
            raise UserError(f"{where}: {name} must be > 0, not {value}")
    xy = doc.surface.xy_m
    if xy is not None and (xy[0] >= xy[1] or xy[2] >= xy[3]):
        raise UserError(f"{where}: surface: xy_m must be [x_min, x_max, y_min, y_max] with min < max")
    return Header(
        object_set=doc.object_set,
        intrinsics=intr,
        surface_z_m=doc.surface.z_m,
        surface_bounds=None if xy is None else SurfaceBounds((xy[0], xy[1]), (xy[2], xy[3])),
        source=doc.source,
        overrides=doc.overrides,
        depth_scale_m=doc.depth_scale_m,
    )


def _frame(doc: _FrameDoc, where: str) -> Frame:
    pose = None if doc.world_T_camera is None else rigid_transform(doc.world_T_camera, f"{where}: world_T_camera")
    if doc.scene_seed is not None:
        _in_range(doc.scene_seed, f"{where}: scene_seed", 0, MAX_SEED)
    if doc.decision is not None:
        _decision(doc.decision, f"{where}: decision")
    return Frame(
        depth=_file_name(doc.depth, f"{where}: depth", (".npy", ".png")),
        rgb=None if doc.rgb is None else _file_name(doc.rgb, f"{where}: rgb", (".png",)),
        world_T_camera=pose, target_xy=doc.target_xy, scene_seed=doc.scene_seed, decision=doc.decision,
    )


def _decision(d: RecordedDecision, where: str) -> None:
    if d.primitive not in PRIMITIVES:
        raise UserError(f"{where}: primitive must be grasp or push, not {d.primitive!r}")
    for name in ("rotation", "row", "col"):
        _in_range(getattr(d, name), f"{where}: {name}", 0, MAX_CAMERA_PIXELS)
    if d.entropy < 0:
        raise UserError(f"{where}: entropy must be >= 0 nats, not {d.entropy}")


def _in_range(value: int, where: str, low: int, high: int) -> None:
    if not low <= value <= high:
        raise UserError(f"{where} must be a whole number in {low}..{high}, not {value}")


def _file_name(value: Any, where: str, suffixes: tuple[str, ...]) -> str:
    """A plain file name in the recording's folder: nothing outside it can be named."""
    if (not isinstance(value, str) or value in ("", ".", "..") or any(c in value for c in "/\\\0")
            or not value.endswith(suffixes)):
        raise UserError(f"{where} must be a file name in the recording's folder ending in "
                        f"{' or '.join(suffixes)}, not {value!r:.60}")
    return value
