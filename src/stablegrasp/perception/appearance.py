"""What each class of an object set should look like to the side camera, derived from its models.

No training data: the colour prototype is the model's RGB as a chromaticity (r, g, b) / (r + g + b),
which the renderer's white lights leave unchanged while shading scales all three channels alike. The
shape is the *silhouette* the model casts, seen from the camera, on the horizontal plane through its
mid-height, averaged over yaws, for each way the model comes to rest: its area, sides and fill (area
over its minimum-area rectangle) tell classes apart, and the offset of its centroid from the object's
centre (the side faces lean away from the camera) is subtracted from measured centroids.

Resting poses (``resting``): ``"built"``, the model's own frame with z up (how the suspension parts
and YCB scans are built); or ``"stable"``, the stable poses of its convex hull (trimesh's quasi-static
estimate, poses likelier than ``MIN_POSE_PROBABILITY``), for parts that land on any face (blocks,
teeth). Models of one class are pooled: a class is the set of its models' poses.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.sparse
import trimesh

from stablegrasp.perception.projection import project_to_plane
from stablegrasp.world.objects.convex import concatenate
from stablegrasp.world.objects.model import ObjectModel

YAWS = 24  # yaws (a full turn) at which silhouettes are taken: 15 degrees apart
TEMPLATE_STRIDE = 2
RASTER_M = 0.001  # silhouettes are measured on this grid, the resolution of perception's top-down masks
ELONGATED = 3.0  # silhouette length / width above which a pose is found as line segments
MIN_POSE_PROBABILITY = 0.05
RESTING = ("built", "stable")

_stable_cache: dict[str, list[tuple[np.ndarray, float]]] = {}


@dataclass(frozen=True)
class Pose:
    """One class resting one way, as the side camera sees it: metres and square metres on its
    mid-height plane."""

    name: str
    probability: float  # of this pose among the class's poses
    height: float  # resting height above the surface
    area: float  # silhouette area on the mid-height plane
    length: float  # silhouette's longer side (minimum-area rectangle)
    width: float  # ... and shorter side
    fill: float  # area / (length * width)
    hull_area: float  # of the silhouette's convex hull: what a closed mask of gappy parts (coils) covers
    bias: np.ndarray  # (2,) silhouette centroid minus object centre, world x, y
    templates: np.ndarray  # (K, 2) int: each yaw's silhouette cells (col, row) from its centroid, in
    # turn; only cells with both even, one in TEMPLATE_STRIDE**2, which estimates overlaps well enough
    template_sizes: np.ndarray  # (YAWS,) cells of each yaw's silhouette in ``templates``
    template_areas: np.ndarray  # (YAWS,) each yaw's silhouette area, cells
    offsets: np.ndarray  # (YAWS, 2) per yaw: object centre minus silhouette centroid, metres

    @property
    def elongated(self) -> bool:
        return self.length > ELONGATED * self.width

    @property
    def plane_height(self) -> float:
        return self.height / 2.0


@dataclass(frozen=True)
class ClassModel:
    name: str
    chromaticity: np.ndarray  # (3,) r, g, b summing to 1
    poses: tuple[Pose, ...]


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """(r, g, b) / (r + g + b) of colours (..., 3) in any linear scale; black maps to grey."""
    rgb = np.asarray(rgb, np.float32)
    total = rgb.sum(axis=-1, keepdims=True)
    return np.where(total > 0, rgb / np.maximum(total, 1e-6), 1.0 / 3.0)


def class_models(models: Sequence[ObjectModel], camera_xyz: np.ndarray, surface_z: float,
                 resting: str = "built") -> list[ClassModel]:
    """One :class:`ClassModel` per class name, for a camera at ``camera_xyz`` (world) looking at
    objects near the world origin on the plane ``surface_z``."""
    if resting not in RESTING:
        raise ValueError(f"resting must be one of {RESTING}, not {resting!r}")
    by_name: dict[str, list[ObjectModel]] = {}
    for model in models:
        by_name.setdefault(model.class_name, []).append(model)
    camera = np.asarray(camera_xyz, float)
    classes = []
    for name, group in by_name.items():
        poses = [
            _pose(name, model, rotation, probability / len(group), camera, surface_z)
            for model in group
            for rotation, probability in _resting_rotations(model, resting)
        ]
        rgb = np.mean([m.rgba[:3] for m in group], axis=0)
        classes.append(ClassModel(name, chromaticity(rgb), tuple(poses)))
    return classes


def _vertices(model: ObjectModel) -> np.ndarray:
    return np.concatenate([part.vertices for part in model.collision])


def _resting_rotations(model: ObjectModel, resting: str) -> list[tuple[np.ndarray, float]]:
    """(rotation, probability) of each way the model rests; stable poses cached per geometry."""
    if resting == "built":
        return [(np.eye(3), 1.0)]
    key = hashlib.sha1(np.ascontiguousarray(_vertices(model), np.float64).tobytes()).hexdigest()
    if key not in _stable_cache:
        parts = concatenate([trimesh.Trimesh(p.vertices, p.faces) for p in model.collision])
        transforms, probabilities = trimesh.poses.compute_stable_poses(parts.convex_hull, center_mass=parts.center_mass)
        keep = probabilities >= MIN_POSE_PROBABILITY
        if not keep.any():
            keep = probabilities == probabilities.max()
        total = probabilities[keep].sum()
        _stable_cache[key] = [(t[:3, :3], float(p / total)) for t, p in zip(transforms[keep], probabilities[keep])]
    return _stable_cache[key]


def _pose(name: str, model: ObjectModel, rotation: np.ndarray, probability: float, camera: np.ndarray,
          surface_z: float) -> Pose:
    """Silhouette statistics of the model turned by ``rotation`` to rest (origin = object centre)."""
    parts = [part.vertices @ rotation.T for part in model.collision]
    bottom = min(float(v[:, 2].min()) for v in parts)
    height = max(float(v[:, 2].max()) for v in parts) - bottom
    stats = []
    for k in range(YAWS):
        a = 2 * np.pi * k / YAWS
        yaw = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        outlines = []
        for part in parts:
            placed = part @ yaw.T
            placed[:, 2] += surface_z - bottom
            outlines.append(project_to_plane(placed, camera, surface_z + height / 2.0))
        stats.append(silhouette_stats(outlines))
    mean = np.mean([s[0] for s in stats], axis=0)
    area, length, width, fill, hull_area = map(float, mean[:5])
    return Pose(name, probability, height, area, length, width, fill, hull_area, bias=mean[5:7],
                templates=np.concatenate([s[1][(s[1] % TEMPLATE_STRIDE == 0).all(axis=1)] for s in stats]),
                template_sizes=np.array([int((s[1] % TEMPLATE_STRIDE == 0).all(axis=1).sum()) for s in stats]),
                template_areas=np.array([len(s[1]) for s in stats]),
                offsets=-np.array([s[0][5:7] for s in stats]))


def silhouette_stats(outlines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Area, length, width, fill, hull area and centroid (x, y) of the union of the convex hulls of point sets
    (each (M, 2), metres on a plane: a convex part's projection), rasterised at ``RASTER_M`` as
    perception's top-down masks are; and its cells (K, 2) int relative to the centroid."""
    points = np.concatenate(outlines)
    origin = points.min(axis=0) - 2 * RASTER_M
    size = np.ceil((points.max(axis=0) - origin) / RASTER_M).astype(int) + 3
    mask = np.zeros((size[1], size[0]), np.uint8)
    for outline in outlines:
        hull = cv2.convexHull(np.round((outline - origin) / RASTER_M * 4).astype(np.int32))
        cv2.fillConvexPoly(mask, hull, 1, shift=2)
    rows, cols = np.nonzero(mask)
    cells = np.stack([cols, rows], axis=1).astype(np.float32)
    area, length, width, fill, centre = shape_of(cells)
    hull = cv2.convexHull(cells)
    hull_area = cv2.contourArea(hull) + cv2.arcLength(hull, True) / 2.0 + 1.0  # cells, not their centres' polygon
    stats = np.array([area * RASTER_M**2, length * RASTER_M, width * RASTER_M, fill, hull_area * RASTER_M**2,
                      *(origin + centre * RASTER_M)])
    return stats, np.round(cells - centre).astype(np.int32)


def shape_of(cells: np.ndarray) -> tuple[float, float, float, float, np.ndarray]:
    """Of a region given as cell coordinates (N, 2): area and sides of its minimum-area rectangle
    (cells), fill (area over that rectangle) and centroid (cells)."""
    (_, _), (w, h), _ = cv2.minAreaRect(_row_ends(cells))
    length, width = max(w, h) + 1.0, min(w, h) + 1.0  # cell centres span one cell less than the region
    return float(len(cells)), length, width, len(cells) / (length * width), cells.mean(axis=0)


def _row_ends(cells: np.ndarray) -> np.ndarray:
    """The first and last cell (col, row) of each row of a region of cells (N, 2) on an integer grid:
    every vertex of its convex hull is among them, so its minimum-area rectangle comes from two
    points a row instead of all N (a tenth of the time for a large object)."""
    rows = np.round(cells[:, 1]).astype(np.int64)
    top = int(rows.min())
    first = np.full(int(rows.max()) - top + 1, np.inf, np.float32)
    last = np.full_like(first, -np.inf)
    np.minimum.at(first, rows - top, cells[:, 0])
    np.maximum.at(last, rows - top, cells[:, 0])
    seen = np.isfinite(first)
    row = (np.flatnonzero(seen) + top).astype(np.float32)
    return np.concatenate([np.stack([first[seen], row], 1), np.stack([last[seen], row], 1)])


class _Templates:
    """Every yaw's silhouette of a list of poses as one sparse matrix: row y (a pose's yaw, in pose
    order) holds a 1 at each template cell of that yaw, as a flat index into one (pose, row, col)
    grid of side ``2 * reach + 1`` per pose, centred on the centroid. A region's cells on that grid,
    times the matrix, are every yaw's common cells at once."""

    def __init__(self, poses: Sequence[Pose]) -> None:
        self.poses = tuple(poses)  # held: the cache below is keyed by their ids
        cells = np.concatenate([p.templates for p in poses])
        self.reach = int(np.abs(cells).max())
        self.side = 2 * self.reach + 1
        self.yaws_per_pose = np.array([len(p.template_sizes) for p in poses])
        sizes = np.concatenate([p.template_sizes for p in poses])
        self.areas = np.concatenate([p.template_areas for p in poses])
        self.scale = self.areas / np.maximum(sizes, 1)  # a yaw's area per template cell counted
        of_pose = np.repeat(np.arange(len(poses)), [len(p.templates) for p in poses])
        flat = (of_pose * self.side + cells[:, 1] + self.reach) * self.side + cells[:, 0] + self.reach
        indptr = np.r_[0, np.cumsum(sizes)]
        self.matrix = scipy.sparse.csr_array((np.ones(len(flat), np.int32), flat, indptr),
                                             shape=(len(sizes), len(poses) * self.side**2))


_TEMPLATES: dict[tuple[int, ...], _Templates] = {}
TEMPLATE_CACHE = 256  # pose lists remembered: a set's groups and classes give a few dozen


def _templates(poses: Sequence[Pose]) -> _Templates:
    key = tuple(map(id, poses))
    if key not in _TEMPLATES:
        if len(_TEMPLATES) >= TEMPLATE_CACHE:
            _TEMPLATES.clear()
        _TEMPLATES[key] = _Templates(poses)
    return _TEMPLATES[key]


def best_overlaps(regions: np.ndarray, poses: Sequence[Pose]) -> tuple[np.ndarray, np.ndarray]:
    """Per pose, the largest intersection over union of a region's cells and any of the pose's yaw
    silhouettes, all relative to their centroids, and that yaw's index: ``regions`` (P, K, 2) holds
    the region's cells (col, row) as seen on each pose's plane."""
    t = _templates(poses)
    reach, side = t.reach, t.side
    inside = (np.abs(regions[..., 0]) <= reach) & (np.abs(regions[..., 1]) <= reach)  # beyond it, a cell hits none
    of_pose = np.broadcast_to(np.arange(len(poses))[:, None], inside.shape)
    occupied = np.zeros(len(poses) * side * side, np.int32)
    occupied[(of_pose[inside] * side + regions[..., 1][inside] + reach) * side + regions[..., 0][inside] + reach] = 1
    count = occupied.reshape(len(poses), -1).sum(axis=1)  # distinct cells of the region, per pose
    if not inside.all():
        outside = regions[~inside]
        half = int(np.abs(outside).max())
        wide = 2 * half + 1
        distinct = np.unique((of_pose[~inside] * wide + outside[:, 1] + half) * wide + outside[:, 0] + half)
        count = count + np.bincount(distinct // (wide * wide), minlength=len(poses))
    common = (t.matrix @ occupied).astype(float) * t.scale  # template cells on the region, per yaw
    iou = common / (np.repeat(count, t.yaws_per_pose) + t.areas - common)
    starts = np.r_[0, np.cumsum(t.yaws_per_pose)[:-1]]
    best = np.maximum.reduceat(iou, starts)
    # Each pose's first yaw at its best, as np.argmax picks it, for every pose at once.
    at_best = np.where(iou == np.repeat(best, t.yaws_per_pose), np.arange(len(iou)), len(iou))
    yaws = np.minimum.reduceat(at_best, starts) - starts
    return best, yaws
