"""Objects from one side-camera RGB image: class, id within the scene, centre on the work surface.

Nothing but the image, the camera's calibration, the empty cell's reference image, the object set's
models and, where given, the set's trained classifier is used (no ground truth).

1. Foreground: pixels whose CIE Lab colour differs from the reference image of the empty cell (the
   table, bin, drop tray and the parked arm as the camera sees them without objects).
2. Colour groups: each foreground pixel takes the colour prototype nearest in chromaticity
   (r, g, b) / (r + g + b), which the renderer's shading leaves unchanged; pixels with a clipped
   channel (highlights) take the group of the nearest unclipped pixel. Classes of almost the same
   colour form one group; for a set whose colours are drawn per scene (VPG's blocks) the palette's
   colours are the groups, any class may wear any colour and each colour is worn by one object.
3. Top-down view: each group's mask is warped onto the horizontal plane through its classes'
   mid-height (1 mm cells), where shapes keep their metric size.
4. Instances: connected regions; a region holding several objects of a compact class is split by
   k-means on its cells (k from its area against one object's: its model's silhouette, or the area
   a lone part was seen to cover where the silhouette would miscount, :meth:`_Group.object_area`),
   and elongated classes (rods) are found one line segment at a time (RANSAC), so that crossing
   rods come apart.
5. Class within a group: where a classifier is given (:mod:`stablegrasp.perception.classifier`, a
   CNN on each instance's crop of the image), its choice among the group's classes; otherwise the
   nearest resting pose's silhouette (area, length, width on a log scale, and fill), each compared
   on its own mid-height plane. Centre: the region's centroid moved to the nearest pose's plane (of
   the class chosen) minus that pose's silhouette bias (:mod:`stablegrasp.perception.appearance`).

Ids number the detections by their world position (x, then y); :class:`~stablegrasp.perception.tracking.Tracker`
keeps them stable from one image to the next.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import cv2
import numpy as np

from stablegrasp.geometry.heightmap import Intrinsics, nonzero_pixels
from stablegrasp.perception.classifier import CROP_MARGIN, CROP_PX, Classifier, instance_crop
from stablegrasp.perception.appearance import ClassModel, Pose, best_overlaps, chromaticity, class_models, shape_of
from stablegrasp.perception.projection import PlaneGrid, image_pixels, top_down_mask
from stablegrasp.world.objects.model import ObjectModel

FOREGROUND_DELTA = 8.0  # CIE Lab distance from the reference image
CHROMA_GATE = 0.05  # farther in chromaticity than this from every prototype: not an object colour
GROUP_CHROMA = 0.015  # classes whose colours are nearer than this (chromaticity) share a colour group
WHITE = np.full(3, 1.0 / 3.0)  # chromaticity of the white lights
DESATURATION = 0.5  # highlights move a colour up to this fraction of the way to white
COLOUR_WEIGHT = 1.0 / 0.02  # within a group: a chromaticity difference of 0.02 weighs as much as a
# factor e in size
CLIPPED = 250  # a channel at or above this value is clipped: its chromaticity is not the object's
CLIPPED_REACH_PX = 15  # a clipped pixel takes the group of an unclipped one at most this far away
FILL_WEIGHT = 2.0  # weight of the fill difference against the log size differences
CELL_M = 0.001  # top-down grid resolution
REGION_M = 0.60  # side of the square top-down region around the work surface centre
CLOSE_FRACTION = 0.25  # closing kernel, as a fraction of the narrowest silhouette in the group
MODEL_AREA_COUNTS = (0.75, 1.5)  # seen / model area of a part for which the model's area counts parts right
MIN_FRACTION = 0.25  # regions smaller than this fraction of the group's smallest silhouette: noise
RANSAC_TRIALS = 300
SMALL_OBJECT_M = 0.03  # sets with a class smaller than this are seen at the larger image size
IMAGE_SIZES = ((640, 480), (1280, 960))  # side image (width, height): default, and for small objects


@dataclass(frozen=True)
class Detection:
    """One object seen by the side camera.

    ``center_xy``: world metres on the work surface. ``pixel_mask_area``: image pixels of the object.
    ``area_m2``: its visible silhouette on its class's mid-height plane. ``shape_distance``: how far the
    silhouette is from the class's (0 = identical): one minus the best overlap with a resting pose's
    silhouette where shape picks the class, else log size ratios plus fill; plus the colour term
    where colour helps pick it.
    """

    id: int
    class_name: str
    center_xy: tuple[float, float]
    pixel_mask_area: int
    area_m2: float
    shape_distance: float
    crop: np.ndarray | None = field(default=None, compare=False, repr=False)  # the classifier's input


@dataclass(frozen=True)
class _Group:
    chromaticity: np.ndarray
    poses: tuple[Pose, ...]
    one_object: bool  # a palette colour: worn by one object only
    classes: tuple[ClassModel, ...]  # classes told apart by colour within the group; () for a palette

    @property
    def plane_height(self) -> float:
        """Mean mid-height of the group's poses, each class weighted alike."""
        weights = np.array([p.probability for p in self.poses])
        return float(np.average([p.plane_height for p in self.poses], weights=weights))

    @property
    def typical_area(self) -> float:
        """Area one object's closed mask covers, averaged over the group's poses."""
        return _mean_hull_area(self.poses)

    def object_area(self, seen: Mapping[str, float] | None) -> float:
        """Area (square metres) of one object of the group, to count the objects in a region by.

        Rounded, a unit of area counts a lone part right while the part covers 0.5 to 1.5 units, and
        two touching parts only from 0.75 (``MODEL_AREA_COUNTS``). So the model's silhouettes
        (:attr:`typical_area`) stay the unit unless a lone part of *every* class of the group was
        seen (``seen``: class -> area, :func:`seen_area`) to cover less than 0.75 of its class's
        silhouette, or 1.5 or more: then the model miscounts every class, and the mean seen area is
        the unit. A lone tooth covers about 0.6 of its silhouette's hull, so by the model two
        touching teeth pass for one; the suspension parts and ycb's cover 0.8-1.0, and in a group of
        differently sized classes (a banana at 0.65 beside a lemon at 1.0, both yellow) no one
        unit counts every pair right, and the model's stays.
        """
        if not seen or not self.classes or not all(c.name in seen for c in self.classes):
            return self.typical_area
        ratios = np.array([seen[c.name] / _mean_hull_area(c.poses) for c in self.classes])
        low, high = MODEL_AREA_COUNTS
        if (ratios < low).all() or (ratios >= high).all():
            return float(np.mean([seen[c.name] for c in self.classes]))
        return self.typical_area

    @property
    def elongated(self) -> bool:
        return all(p.elongated for p in self.poses)

    @property
    def close_cells(self) -> int:
        """Closing kernel of the group's top-down masks (odd, cells): it bridges gaps within one
        object (a spring's coils, shading along a rod), up to a fraction of the narrowest silhouette."""
        return max(3, int(CLOSE_FRACTION * min(p.width for p in self.poses) / CELL_M) | 1)


class _Instance(NamedTuple):
    """One object found in a colour group's mask: its top-down cells (col, row) on ``grid``, its
    image pixels (rows, cols) and the classifier's crop of it."""

    group: _Group
    grid: PlaneGrid
    cells: np.ndarray
    pixels: tuple[np.ndarray, np.ndarray]
    crop: np.ndarray


def _mean_hull_area(poses: Sequence[Pose]) -> float:
    """The area (square metres) the closed masks of these poses cover, weighted by how often each occurs."""
    return float(np.average([p.hull_area for p in poses], weights=[p.probability for p in poses]))


_Pixels = tuple[np.ndarray, np.ndarray]  # (rows, cols) of image pixels
_GroupMask = tuple[_Group, PlaneGrid, np.ndarray, _Pixels, tuple[np.ndarray, np.ndarray]]


def side_image_size(object_set: Sequence[ObjectModel]) -> tuple[int, int]:
    """Side image (width, height) at which to perceive this set: larger when a class is small."""
    smallest = min(float(np.ptp(np.concatenate([p.vertices for p in m.collision]), axis=0).max()) for m in object_set)
    return IMAGE_SIZES[1] if smallest < SMALL_OBJECT_M else IMAGE_SIZES[0]


def perceive(
    rgb: np.ndarray,
    intrinsics: Intrinsics,
    world_T_camera: np.ndarray,
    object_set: Sequence[ObjectModel],
    surface_z: float,
    background: np.ndarray,
    colours: np.ndarray | None = None,
    *,
    resting: str = "built",
    classifier: Classifier | None = None,
    class_colours: Mapping[str, np.ndarray] | None = None,
    object_areas: Mapping[str, float] | None = None,
) -> list[Detection]:
    """Every object of ``object_set``'s classes in the side image ``rgb`` (H, W, 3) uint8.

    ``background``: the same camera's image of the empty cell. ``surface_z``: world height of the work
    surface (table top or bin floor). ``colours``: (C, 3) in 0..1 when objects take their colours from
    a palette instead of their class, each colour worn by one object. ``resting``: how objects lie,
    ``"built"`` (as modelled) or ``"stable"`` (on any stable face), see
    :mod:`stablegrasp.perception.appearance`. ``classifier``: the learned class of each instance
    (:mod:`stablegrasp.perception.classifier`); without it, colour and silhouette pick the class.
    ``class_colours``: chromaticities (3,) that replace the models' own for the classes named, as a
    real cell's camera sees them under its lights (:mod:`stablegrasp.perception.teaching`).
    ``object_areas``: class -> the area (square metres) a lone part of it covers as this camera sees it
    (:func:`seen_area`), which tells how many objects a region holds (:meth:`_Group.object_area`).
    """
    camera = world_T_camera[:3, 3]
    groups = _class_groups(object_set, camera, surface_z, resting, colours, class_colours)
    side_m = classifier.side_m if classifier else crop_side_m(object_set, world_T_camera, surface_z, resting)
    instances: list[_Instance] = []
    for group, grid, image_from_grid, pixels_in, (top, corner) in _group_masks(rgb, intrinsics, world_T_camera,
                                                                                 surface_z, background, groups):
        objects = _instances(top, corner, group, group.object_area(object_areas))
        for cells, pixels in zip(objects, image_pixels(objects, grid, image_from_grid, pixels_in)):
            centre = grid.to_world(*cells.mean(axis=0))
            crop = instance_crop(rgb, pixels, intrinsics, world_T_camera, grid.z0, centre, side_m)
            instances.append(_Instance(group, grid, cells, pixels, crop))
    named: list[str | None] = [None] * len(instances)
    if classifier is not None:
        named = list(classifier.predict(np.array([i.crop for i in instances]).reshape(-1, 4, CROP_PX, CROP_PX),
                                        [{p.name for p in i.group.poses} for i in instances]))
    found = []
    for i, name in zip(instances, named):
        colour = _region_colour(rgb, i.pixels) if len(i.group.classes) > 1 and name is None else None
        pose, xy, distance, area = _classify(i.cells, i.grid, i.group, camera, surface_z, colour, name)
        found.append((pose, xy, len(i.pixels[0]), area, distance, i.crop))
    found.sort(key=lambda f: (round(float(f[1][0]), 3), float(f[1][1])))
    return [
        Detection(i, pose.name, (float(xy[0]), float(xy[1])), pixels, area, distance, crop)
        for i, (pose, xy, pixels, area, distance, crop) in enumerate(found)
    ]


def seen_area(rgb: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray, object_set: Sequence[ObjectModel],
              surface_z: float, background: np.ndarray, colours: np.ndarray | None = None, *, resting: str = "built",
              class_colours: Mapping[str, np.ndarray] | None = None) -> float:
    """The area (square metres, on its colour group's plane) of the largest region :func:`perceive`
    finds in ``rgb`` with the same arguments, closed as its instances are; 0 if none. With one part
    alone in view, that is what one object covers as this camera sees it: the shading, the rim that
    blends into the background and the closing decide it, which the model's silhouette does not know
    (a lone tooth covers about 0.6 of its silhouette's hull, a spring or a can about 0.9)."""
    groups = _class_groups(object_set, world_T_camera[:3, 3], surface_z, resting, colours, class_colours)
    largest = 0
    for *_, (top, _corner) in _group_masks(rgb, intrinsics, world_T_camera, surface_z, background, groups):
        if top.size:
            _, _, stats, _ = cv2.connectedComponentsWithStats(top, connectivity=8)
            largest = max(largest, int(stats[1:, cv2.CC_STAT_AREA].max(initial=0)))
    return largest * CELL_M**2


def _group_masks(rgb: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray, surface_z: float,
                 background: np.ndarray, groups: list[_Group]) -> Iterator[_GroupMask]:
    """Per colour group: (group, its top-down grid, the grid's image map, the group's image pixels
    (rows, cols), and its closed top-down mask and that window's corner, :func:`top_down_mask`'s)."""
    if rgb.shape != background.shape or rgb.shape[:2] != (intrinsics.height, intrinsics.width):
        raise ValueError(f"image {rgb.shape}, background {background.shape} and intrinsics disagree")
    labels = _colour_labels(rgb, background, groups)
    for group, (rows, cols) in zip(groups, _pixels_by_label(labels, len(groups))):
        grid = PlaneGrid((0.0, 0.0), REGION_M, CELL_M, surface_z + group.plane_height)
        image_from_grid = grid.image_from_grid(intrinsics, world_T_camera)
        mask = np.zeros(labels.shape, np.uint8)
        mask[rows, cols] = 1
        yield group, grid, image_from_grid, (rows, cols), top_down_mask(mask, grid, image_from_grid, group.close_cells)


def crop_side_m(object_set: Sequence[ObjectModel], world_T_camera: np.ndarray, surface_z: float, resting: str) -> float:
    """Side (metres) of the classifier's crops for a set: ``CROP_MARGIN`` times its longest silhouette."""
    classes = _class_models(object_set, world_T_camera[:3, 3], surface_z, resting)
    return CROP_MARGIN * max(p.length for c in classes for p in c.poses)


# The last object set's class models, and its colour groups by palette and taught colours.
_cached: list[tuple[tuple, list[ClassModel], dict[tuple, list[_Group]]]] = []


def _class_models(object_set: Sequence[ObjectModel], camera: np.ndarray, surface_z: float, resting: str) -> list[ClassModel]:
    """class_models, remembered for the last object set (the same models, by identity) and camera."""
    key = (tuple(object_set), tuple(np.round(camera, 6)), surface_z, resting)
    for old, classes, _ in _cached:
        if len(old[0]) == len(key[0]) and all(a is b for a, b in zip(old[0], key[0])) and old[1:] == key[1:]:
            return classes
    classes = class_models(object_set, camera, surface_z, resting)
    _cached[:] = [(key, classes, {})]
    return classes


def _class_groups(object_set: Sequence[ObjectModel], camera: np.ndarray, surface_z: float, resting: str,
                  colours: np.ndarray | None, class_colours: Mapping[str, np.ndarray] | None = None) -> list[_Group]:
    """The colour groups of :func:`_class_models` (their colours replaced by ``class_colours``'),
    remembered with them: comparing a dozen classes' colours pair by pair costs a few milliseconds an image."""
    classes = _class_models(object_set, camera, surface_z, resting)
    taught = sorted((name, np.asarray(c, float).tobytes()) for name, c in (class_colours or {}).items())
    key = (None if colours is None else np.asarray(colours, float).tobytes(), tuple(taught))
    by_colours = _cached[0][2]
    if key not in by_colours:
        if class_colours:
            classes = [replace(c, chromaticity=np.asarray(class_colours[c.name], float)) if c.name in class_colours
                       else c for c in classes]
        by_colours[key] = _groups(classes, colours)
    return by_colours[key]


def _lab(rgb: np.ndarray) -> np.ndarray:
    """CIE Lab of RGB values in 0..1 (any shape ending in 3): L in 0..100, a and b signed."""
    rgb = np.asarray(rgb, np.float32)
    if rgb.size == 0:
        return rgb
    return cv2.cvtColor(_one_row(rgb), cv2.COLOR_RGB2LAB).reshape(rgb.shape)


def colour_distance(chroma: np.ndarray, prototype: np.ndarray) -> np.ndarray:
    """Chromaticity distance from pixels (..., 3) to a colour as lit: the prototype desaturated
    towards white by up to ``DESATURATION`` (specular highlights add white light)."""
    towards = WHITE - prototype
    t = np.clip((chroma - prototype) @ towards / float(towards @ towards + 1e-12), 0.0, DESATURATION)
    return _length(chroma - prototype - t[..., None] * towards)


def _length(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length of vectors (..., 3), as ``np.linalg.norm(vectors, axis=-1)`` gives it to
    the bit (the same sum, in the same order), without its slow reduction over a 3-long axis."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    return np.sqrt(x * x + y * y + z * z)


def _groups(classes: list[ClassModel], colours: np.ndarray | None) -> list[_Group]:
    if colours is not None:
        every = tuple(p for c in classes for p in c.poses)
        return [_Group(chromaticity(c), every, True, ()) for c in np.asarray(colours, float)]
    groups: list[list[ClassModel]] = []
    for c in classes:
        # One group for colours a highlight can turn into each other (a lit banana looks like a lemon).
        near = [g for g in groups if any(min(colour_distance(c.chromaticity, o.chromaticity),
                                             colour_distance(o.chromaticity, c.chromaticity)) < GROUP_CHROMA
                                         for o in g)]
        merged = [c, *(o for g in near for o in g)]
        groups = [g for g in groups if not any(g is n for n in near)] + [merged]
    return [_Group(max((c.chromaticity for c in g), key=lambda x: float(np.linalg.norm(x - WHITE))),
                   tuple(p for c in g for p in c.poses), False, tuple(g)) for g in groups]


def _colour_labels(rgb: np.ndarray, background: np.ndarray, groups: list[_Group]) -> np.ndarray:
    """Per pixel: index of its colour group, or -1 (background or no object colour)."""
    width = rgb.shape[1]
    pixels = rgb.reshape(-1, 3)
    mask = foreground(rgb, background)
    rows, cols = nonzero_pixels(mask)  # colours of the foreground only: a small part of the image
    flat = rows * width + cols
    values = pixels[flat]
    colours, of = _distinct(values)
    chroma = chromaticity(colours)
    distance = np.stack([np.min([colour_distance(chroma, c.chromaticity) for c in g.classes]
                                if g.classes else [colour_distance(chroma, g.chromaticity)], axis=0)
                         for g in groups], axis=-1).reshape(len(colours), len(groups))
    # Which group, and whether any, per distinct colour; then per pixel.
    clipped_colour = colours.max(axis=-1, initial=0) >= CLIPPED
    keep_colour = (distance.min(axis=-1, initial=np.inf) <= CHROMA_GATE) & ~clipped_colour
    label_colour = np.argmin(distance, axis=-1) if len(groups) else np.zeros(len(colours), int)
    labels = np.full(mask.shape, -1, np.int16)
    clipped, keep = clipped_colour[of], keep_colour[of]
    labels.reshape(-1)[flat[keep]] = label_colour[of[keep]]
    if clipped.any():
        # Each clipped pixel takes the label of the nearest labelled pixel (a Voronoi labelling), found
        # in the foreground's bounding box, which holds every labelled pixel, and a rim for the
        # transform's steps.
        rim = 3
        top, left = max(int(rows.min()) - rim, 0), max(int(cols.min()) - rim, 0)
        window = labels[top:int(rows.max()) + rim + 1, left:int(cols.max()) + rim + 1]
        reach, nearest = cv2.distanceTransformWithLabels((window < 0).astype(np.uint8), cv2.DIST_L2, 5,
                                                         labelType=cv2.DIST_LABEL_PIXEL)
        seeds = np.zeros(nearest.max() + 1, labels.dtype) - 1
        seeds[nearest[window >= 0]] = window[window >= 0]
        r, c = rows[clipped] - top, cols[clipped] - left
        fill = reach[r, c] <= CLIPPED_REACH_PX
        window[r[fill], c[fill]] = seeds[nearest[r[fill], c[fill]]]
    return labels


def foreground(rgb: np.ndarray, background: np.ndarray) -> np.ndarray:
    """(H, W) uint8, 1 where the image (H, W, 3) RGB differs from the empty cell's: a CIE Lab
    distance above ``FOREGROUND_DELTA``, opened by a 2x2 square so that single pixels of noise drop out."""
    # Lab only where the pixel differs from the reference at all: an unchanged pixel is background,
    # and the conversion of the whole image costs more than the rest of this stage.
    # Pixels by flat index (row * width + col): one index array gathers a third faster than two.
    pixels, reference = rgb.reshape(-1, 3), background.reshape(-1, 3)
    rows, cols = nonzero_pixels(_packed(rgb) != _packed(background))
    changed = rows * rgb.shape[1] + cols
    differs = np.zeros(rgb.shape[:2], np.uint8)
    differs.reshape(-1)[changed] = _length(_lab(pixels[changed] / 255.0) - _lab(reference[changed] / 255.0)) \
        > FOREGROUND_DELTA
    return cv2.morphologyEx(differs, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))


def _distinct(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct colours (K, 3) of pixels (N, 3) uint8 and each pixel's index among them: an
    object shows a few thousand colours over tens of thousands of pixels, so what is computed per
    colour is computed once."""
    _, first, of = np.unique(_packed(values), return_index=True, return_inverse=True)
    return values[first], of.ravel()


def _pixels_by_label(labels: np.ndarray, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(rows, cols) of the pixels of each label 0..count-1, in row-major order: one pass over the
    image instead of one per label."""
    rows, cols = nonzero_pixels(labels >= 0)
    of = labels[rows, cols]
    order = np.argsort(of, kind="stable")
    bounds = np.searchsorted(of[order], np.arange(count + 1))
    return [(rows[order[a:b]], cols[order[a:b]]) for a, b in zip(bounds[:-1], bounds[1:])]


def _packed(rgb: np.ndarray) -> np.ndarray:
    """RGB pixels (..., 3) uint8 (an image, or a list of pixels) as one 32-bit word each: equal
    words, equal pixels (a tenth of the time of comparing the channels)."""
    rgb = np.ascontiguousarray(rgb)
    if rgb.size == 0:
        return np.zeros(rgb.shape[:-1], np.uint32)
    return cv2.cvtColor(_one_row(rgb), cv2.COLOR_RGB2RGBA).view(np.uint32).reshape(rgb.shape[:-1])


def _one_row(pixels: np.ndarray) -> np.ndarray:
    """Pixels (..., 3) as an image of one row (1, N, 3): OpenCV converts an image row by row, and
    the same pixels as one column of N rows take thirty times as long."""
    return pixels.reshape(1, -1, 3)


def _instances(top: np.ndarray, corner: np.ndarray, group: _Group, object_area: float) -> list[np.ndarray]:
    """Cell coordinates (N, 2) as (col, row) of each object in a group's top-down mask, a window of
    the grid whose corner cell is ``corner`` (col, row); a region holds as many objects as
    ``object_area`` (square metres, :meth:`_Group.object_area`) goes into its area, rounded."""
    if top.size == 0:
        return []
    smallest = min(p.area for p in group.poses) / CELL_M**2
    typical = object_area / CELL_M**2
    count, labels, stats, _ = cv2.connectedComponentsWithStats(top, connectivity=8)
    regions = []
    for k in range(1, count):
        if stats[k, cv2.CC_STAT_AREA] < MIN_FRACTION * smallest:
            continue
        left, top, width, height = stats[k, :4]  # the region's bounding box: a small part of the window
        rows, cols = np.nonzero(labels[top:top + height, left:left + width] == k)
        regions.append(np.stack([cols + left + corner[0], rows + top + corner[1]], axis=1).astype(np.float32))
    if group.one_object:
        return [np.concatenate(regions)] if regions else []
    objects = []
    for cells in regions:
        if group.elongated:
            objects.extend(_segments(cells, group.poses[0], smallest))
            continue
        parts = max(1, int(round(len(cells) / typical)))
        if parts == 1:
            objects.append(cells)
            continue
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.1)
        cv2.setRNGSeed(0)
        _, assignment, _ = cv2.kmeans(cells, parts, None, criteria, 3, cv2.KMEANS_PP_CENTERS)
        objects.extend(cells[assignment.ravel() == j] for j in range(parts))
    return objects


def _segments(cells: np.ndarray, model: Pose, smallest: float) -> list[np.ndarray]:
    """Rods one at a time: the line with most cells within half a rod's width, its cells removed."""
    rng = np.random.default_rng(0)
    half_width = model.width / CELL_M / 2.0
    length = model.length / CELL_M
    objects = []
    left = cells
    while len(left) >= MIN_FRACTION * smallest:
        pairs = rng.integers(0, len(left), size=(RANSAC_TRIALS, 2))
        direction = left[pairs[:, 1]] - left[pairs[:, 0]]
        norm = np.linalg.norm(direction, axis=1)
        keep = norm > length / 4  # two cells far apart define a direction well
        if not keep.any():
            objects.append(left)
            break
        origin, direction = left[pairs[keep, 0]], direction[keep] / norm[keep, None]
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        dx, dy = left[None, :, 0] - origin[:, 0, None], left[None, :, 1] - origin[:, 1, None]  # (T, N)
        near = np.abs(dx * normal[:, 0, None] + dy * normal[:, 1, None]) < half_width
        along = dx * direction[:, 0, None] + dy * direction[:, 1, None]
        # Count only cells within one rod length of the sample: a rod is a segment, not a line.
        centre_along = _masked_median(along, near)
        inside = near & (np.abs(along - centre_along[:, None]) < length / 2 + half_width)
        best = int(np.argmax(inside.sum(axis=1)))
        members = inside[best]
        if members.sum() < MIN_FRACTION * smallest:
            break
        objects.append(left[members])
        left = left[~members]
    return objects


def _masked_median(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Per row of ``values`` (T, N), the median of the entries ``keep`` marks (0 where none), as
    ``np.median`` gives it, for all rows at once."""
    count = keep.sum(axis=1)
    ordered = np.sort(np.where(keep, values, np.inf), axis=1)
    rows = np.arange(len(values))
    low, high = ordered[rows, np.maximum(count - 1, 0) // 2], ordered[rows, count // 2 - (count == 0)]
    return np.where(count > 0, (low + high) / 2.0, 0.0)


def _classify(cells: np.ndarray, grid: PlaneGrid, group: _Group, camera: np.ndarray, surface_z: float,
              colour: np.ndarray | None, name: str | None = None) -> tuple[Pose, np.ndarray, float, float]:
    """The group's resting pose nearest in silhouette (and in colour, given the region's
    chromaticity ``colour``; among class ``name``'s poses where the classifier named it), the
    object's centre (world x, y), that distance and the silhouette's area (square metres on the
    pose's mid-height plane).

    The region is measured on the group's plane; seen from the camera centre, the same region on
    another horizontal plane is scaled about the camera's foot point by the ratio of the planes'
    depths below the camera, so each pose is compared on its own plane.
    """
    area, length, width, fill, centre = shape_of(cells)
    if group.elongated and len(cells) > 1:
        axis = np.linalg.svd(cells - centre, full_matrices=False)[2][0]
        along = (cells - centre) @ axis
        centre = centre + axis * (along.min() + along.max()) / 2.0  # midpoint of the visible extent
    xy = grid.to_world(centre[0:1], centre[1:2])[0]
    poses = [p for p in group.poses if name is None or p.name == name]
    by_shape = len({p.name for p in group.poses}) > 1 and not group.elongated
    world = grid.to_world(cells[:, 0], cells[:, 1])
    scales = np.array([(camera[2] - surface_z - p.plane_height) / (camera[2] - grid.z0) for p in poses])
    if by_shape:
        # Which yaw's silhouette overlaps the region most, both centred on their centroids.
        seen = (world - world.mean(axis=0))[None] * scales[:, None, None] / CELL_M
        overlaps, yaws = best_overlaps(np.round(seen).astype(np.int64), poses)
        distances = 1.0 - overlaps
    else:
        stats = np.array([(p.area, p.length, p.width, p.fill) for p in poses])
        distances = (np.abs(np.log(scales**2 * area * CELL_M**2 / stats[:, 0]))
                     + np.abs(np.log(scales * length * CELL_M / stats[:, 1]))
                     + np.abs(np.log(scales * width * CELL_M / stats[:, 2]))
                     + FILL_WEIGHT * np.abs(fill - stats[:, 3]))
    if colour is not None:
        cost = {c.name: COLOUR_WEIGHT * float(colour_distance(colour, c.chromaticity)) for c in group.classes}
        distances = distances + np.array([cost.get(p.name, 0.0) for p in poses])
    j = int(np.argmin(distances))
    if not np.isfinite(distances[j]):
        return poses[0], xy, float("inf"), area
    pose, scale = poses[j], scales[j]
    shift = pose.offsets[yaws[j]] if by_shape else -pose.bias
    return pose, camera[:2] + scale * (xy - camera[:2]) + shift, float(distances[j]), float(scale**2 * area * CELL_M**2)


def _region_colour(rgb: np.ndarray, pixels: tuple[np.ndarray, np.ndarray]) -> np.ndarray | None:
    """Median chromaticity of a region's unclipped pixels (None if it has none)."""
    values = rgb[pixels]
    values = values[values.max(axis=-1) < CLIPPED]
    return np.median(chromaticity(values), axis=0) if len(values) else None
