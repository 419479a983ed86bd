"""What perception needs of a real cell, taught on the cell: the empty cell and each class's colour,
as the wrist camera sees them from the overview.

:func:`~stablegrasp.perception.detect.perceive` finds objects as the colour difference from an image
of the *empty* cell taken by the same camera from the same pose, and tells classes apart by colour
(then silhouette). The simulator renders both; a real cell has neither, and its parts do not wear
their models' colours under its lights. So a real cell is taught:

- the **overview**: the wrist camera the object set's ``camera.capture_height_m`` above the work
  surface's centre (world x, y = :data:`OVERVIEW_XY`), looking straight down. From there it sees the
  whole work surface; every look of a class target is taken from there, so that the empty cell's
  image lines up with it pixel for pixel;
- the **empty cell** from the overview (``stablegrasp real teach --empty``);
- each **class's colour** (``real teach --class NAME``, one part of that class on the work surface):
  a chromaticity (r, g, b) / (r + g + b) measured on the largest region that differs from the empty
  cell (:func:`class_colour`). Taught again with the part lying another way, a class keeps the more
  saturated of its colours. Each look also records the **area** the part covers as perception sees
  it (:meth:`Appearance.measured`); perception takes a class's median area as one object's when it
  counts the objects in a region (without any, the model's silhouette).

Folder (format ``stablegrasp-appearance``, version 1): ``appearance.json`` (the object set, the
intrinsics and ``world_T_camera`` of the overview, the empty image's file, and per class its
``chromaticity``, how many ``pixels`` it was measured on and, where measured, the ``areas_m2`` of each
look) and ``empty_rgb.png``; a folder without areas (taught before they were recorded) still reads. Every file is
written atomically; reading checks everything and names what is wrong in one line.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.perception.appearance import chromaticity
from stablegrasp.perception.detect import CLIPPED, WHITE, foreground
from stablegrasp.storage import atomic_write, read_json, write_json
from stablegrasp.validation import from_plain, rigid_transform

FORMAT = "stablegrasp-appearance"
VERSION = 1
INDEX = "appearance.json"
EMPTY_IMAGE = "empty_rgb.png"
OVERVIEW_XY = (0.0, 0.0)  # world metres: the work surface's centre, the world frame's origin
MIN_PIXELS = 50  # a class's region smaller than this is noise, not a part under the camera
SURFACE_SHARE = 0.05  # of a part's pixels, those least like the empty cell there: its surface's own colour
MAX_AREA_M2 = 0.36  # a part covers less than the whole top-down region perception looks at (0.6 m square)
PALETTE_SETS = ("blocks",)  # VPG's blocks wear palette colours drawn per scene: no class colour to teach
# The overview of a look must be the taught one: the arm returns to the same joints to a tenth of a
# millimetre, so more than this is another pose, whose image does not line up with the empty cell's.
VIEW_TOLERANCE_M = 0.002
VIEW_TOLERANCE_DEG = 0.5


@dataclass(frozen=True)
class Appearance:
    """A taught cell: the overview's camera and empty image, and the classes' colours so far."""

    object_set: str
    intrinsics: Intrinsics
    world_T_camera: np.ndarray  # 4x4, OpenCV axes, of the overview
    background: np.ndarray  # (H, W, 3) uint8 RGB: the empty cell from the overview
    colours: dict[str, np.ndarray] = field(default_factory=dict)  # class -> chromaticity (3,)
    pixels: dict[str, int] = field(default_factory=dict)  # class -> pixels its colour was measured on
    areas: dict[str, tuple[float, ...]] = field(default_factory=dict)  # class -> m^2 a lone part covered, per look

    @property
    def object_areas(self) -> dict[str, float]:
        """Class -> one object of it as perception sees it (:func:`median_areas` of its looks)."""
        return median_areas(self.areas)

    def measured(self, class_name: str, area_m2: float) -> Appearance:
        """This appearance with one more look's area of ``class_name`` (a part alone, as
        :func:`~stablegrasp.perception.detect.seen_area` measures it)."""
        area_m2 = lone_area(class_name, area_m2)
        return replace(self, areas={**self.areas, class_name: (*self.areas.get(class_name, ()), area_m2)})

    def taught(self, class_name: str, rgb: np.ndarray) -> Appearance:
        """This appearance with ``class_name``'s colour measured on ``rgb``, the overview with one
        part of that class on the work surface. Taught again (the part lying another way), the class
        keeps the more saturated of the two colours: perception allows a class's pixels to be whitened
        by highlights, not the other way, and a face turned up to the light shows less of the part's
        colour than one turned away (a red cap's top, pink under the light, against its inside)."""
        colour, count = class_colour(rgb, self.background, class_name)
        old = self.colours.get(class_name)
        if old is not None and _saturation(old) >= _saturation(colour):
            return self
        return replace(self, colours={**self.colours, class_name: colour}, pixels={**self.pixels, class_name: count})

    def missing(self, classes: list[str]) -> list[str]:
        """The classes of ``classes`` not taught yet (none for a set that wears a palette)."""
        return [] if self.object_set in PALETTE_SETS else [c for c in classes if c not in self.colours]

    def check_view(self, intrinsics: Intrinsics, world_T_camera: np.ndarray) -> None:
        """A UserError when an image from ``intrinsics`` and ``world_T_camera`` would not line up with
        the empty cell's: another camera mode, or another pose than the overview's."""
        if intrinsics != self.intrinsics:
            raise UserError(f"the camera gives {intrinsics.width}x{intrinsics.height} images (fx {intrinsics.fx:.1f}), "
                            f"the empty cell was taught at {self.intrinsics.width}x{self.intrinsics.height} "
                            f"(fx {self.intrinsics.fx:.1f}): teach it again (stablegrasp real teach --empty)")
        offset = float(np.linalg.norm(world_T_camera[:3, 3] - self.world_T_camera[:3, 3]))
        turn = self.world_T_camera[:3, :3].T @ world_T_camera[:3, :3]
        angle = float(np.degrees(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0))))
        if offset > VIEW_TOLERANCE_M or angle > VIEW_TOLERANCE_DEG:
            raise UserError(f"the camera is {offset * 1000:.1f} mm and {angle:.2f} deg from the overview the empty "
                            f"cell was taught from (at most {VIEW_TOLERANCE_M * 1000:.0f} mm and {VIEW_TOLERANCE_DEG} deg): "
                            "a dry run does not move the arm, so put it at the overview first; after a new hand-eye "
                            "calibration, teach the empty cell again (stablegrasp real teach --empty)")


def lone_area(class_name: str, area_m2: float) -> float:
    """``area_m2``, what one part of ``class_name`` alone covered as perception sees it, checked: a
    UserError where perception found no part."""
    if not (np.isfinite(area_m2) and area_m2 > 0):
        raise UserError(f"{class_name}: perception finds no part in the image (area {area_m2} m^2): put one part "
                        "on the work surface, in the camera's view")
    return float(area_m2)


def median_areas(looks: Mapping[str, Sequence[float]]) -> dict[str, float]:
    """Class -> the median of the areas (square metres) its lone looks covered; classes without a look left out."""
    return {name: float(np.median(areas)) for name, areas in looks.items() if len(areas)}


def class_colour(rgb: np.ndarray, background: np.ndarray, class_name: str = "the part") -> tuple[np.ndarray, int]:
    """(chromaticity (3,), pixels) of the part in ``rgb``: the largest region that differs from the
    empty cell's ``background``. Its colour is the median of the ``SURFACE_SHARE`` of its unclipped
    pixels whose chromaticity lies farthest from the empty cell's at the same pixel: the rim blends
    into what lies behind it, and a highlight moves a face towards the light's white, so the part's
    own colour is what differs most from the background (a red cap's side wall, not its top under
    the light; a white tooth's face, not its rim over a blue bin). A UserError when there is no
    region, or when most of it is clipped (the camera is overexposed)."""
    if rgb.shape != background.shape:
        raise UserError(f"the image is {rgb.shape[1]}x{rgb.shape[0]}, the empty cell's {background.shape[1]}x"
                        f"{background.shape[0]}: teach the empty cell again with this camera mode")
    count, labels, stats, _ = cv2.connectedComponentsWithStats(foreground(rgb, background), connectivity=8)
    if count < 2:
        raise UserError(f"{class_name}: nothing differs from the empty cell: put one part on the work surface, "
                        "in the camera's view")
    inside = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region, behind = rgb[inside], background[inside]
    unclipped = region.max(axis=-1) < CLIPPED
    if unclipped.sum() < MIN_PIXELS or unclipped.sum() < len(region) / 2:
        raise UserError(f"{class_name}: {len(region) - unclipped.sum()} of the part's {len(region)} pixels are clipped "
                        f"(a channel at {CLIPPED} or more; at least half, and {MIN_PIXELS}, must not be): lower the "
                        "camera's exposure or the light on the part")
    colours = chromaticity(region[unclipped])
    difference = np.linalg.norm(colours - chromaticity(behind[unclipped]), axis=-1)
    surface = colours[difference >= np.quantile(difference, 1.0 - SURFACE_SHARE)]
    return np.median(surface, axis=0).astype(float), int(unclipped.sum())


def _saturation(colour: np.ndarray) -> float:
    """How far a chromaticity lies from the white of the lights."""
    return float(np.linalg.norm(np.asarray(colour) - WHITE))


def write_appearance(folder: Path, appearance: Appearance) -> None:
    """``appearance.json`` and ``empty_rgb.png`` into ``folder`` (made if missing), each atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", cv2.cvtColor(appearance.background, cv2.COLOR_RGB2BGR))
    if not ok:
        raise UserError(f"{folder / EMPTY_IMAGE}: the empty cell's image could not be encoded")
    atomic_write(folder / EMPTY_IMAGE, lambda f: f.write(png.tobytes()))
    intr = appearance.intrinsics
    write_json(folder / INDEX, {
        "format": FORMAT,
        "version": VERSION,
        "object_set": appearance.object_set,
        "intrinsics": {"width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy},
        "world_T_camera": np.asarray(appearance.world_T_camera, float).tolist(),
        "empty": EMPTY_IMAGE,
        "classes": {name: {"chromaticity": [float(v) for v in colour], "pixels": int(appearance.pixels[name]),
                           "areas_m2": [float(a) for a in appearance.areas.get(name, ())]}
                    for name, colour in sorted(appearance.colours.items())},
    })


Row = tuple[float, float, float, float]


@dataclass(frozen=True)
class _ClassDoc:
    chromaticity: tuple[float, float, float]
    pixels: int
    areas_m2: tuple[float, ...] = ()


@dataclass(frozen=True)
class _IndexDoc:
    format: str
    version: int
    object_set: str
    intrinsics: Intrinsics
    world_T_camera: tuple[Row, Row, Row, Row]
    empty: str
    classes: dict[str, Any]  # class -> _ClassDoc, checked one by one (from_plain keeps mappings as they are)


def read_appearance(folder: Path, object_set: str | None) -> Appearance:
    """The appearance taught into ``folder`` for ``object_set`` (None: for whichever set it names),
    every value checked."""
    folder = Path(folder)
    index = folder / INDEX
    if not index.is_file():
        raise UserError(f"{folder}: no {INDEX}: teach the empty cell first (stablegrasp real teach --empty)")
    doc = from_plain(_IndexDoc, read_json(index, "a taught appearance"), str(index))
    if doc.format != FORMAT or doc.version != VERSION:
        raise UserError(f"{index}: not a {FORMAT} file of version {VERSION} (format {doc.format!r}, version {doc.version})")
    if object_set is not None and doc.object_set != object_set:
        raise UserError(f"{index}: taught for the object set {doc.object_set!r}, the cell's is {object_set!r}: "
                        "teach it again")
    intr = doc.intrinsics
    if not (0 < intr.width <= 10_000 and 0 < intr.height <= 10_000 and intr.fx > 0 and intr.fy > 0):
        raise UserError(f"{index}: intrinsics must have a size of 1..10000 pixels and focal lengths > 0")
    pose = rigid_transform(doc.world_T_camera, f"{index}: world_T_camera")
    if doc.empty != EMPTY_IMAGE:
        raise UserError(f"{index}: empty must be {EMPTY_IMAGE!r}, not {doc.empty!r:.60}")
    bgr = cv2.imread(str(folder / EMPTY_IMAGE), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserError(f"{folder / EMPTY_IMAGE}: missing or not a readable PNG image: teach the empty cell again")
    if bgr.shape[:2] != (intr.height, intr.width):
        raise UserError(f"{folder / EMPTY_IMAGE}: {bgr.shape[1]}x{bgr.shape[0]}, the intrinsics say {intr.width}x{intr.height}")
    classes = {name: from_plain(_ClassDoc, c, f"{index}: classes: {name:.40}") for name, c in doc.classes.items()}
    for name, c in classes.items():
        values = np.array(c.chromaticity)
        if not (np.all(values >= 0) and abs(values.sum() - 1.0) < 1e-3 and c.pixels >= MIN_PIXELS):
            raise UserError(f"{index}: classes: {name!r:.40}: chromaticity must be three values >= 0 summing to 1, "
                            f"pixels at least {MIN_PIXELS}")
        if not all(0 < a < MAX_AREA_M2 for a in c.areas_m2):
            raise UserError(f"{index}: classes: {name!r:.40}: areas_m2 must each be > 0 and under {MAX_AREA_M2} m^2")
    return Appearance(doc.object_set, intr, pose, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                      {n: np.array(c.chromaticity, float) for n, c in classes.items()},
                      {n: c.pixels for n, c in classes.items()},
                      {n: c.areas_m2 for n, c in classes.items() if c.areas_m2})
