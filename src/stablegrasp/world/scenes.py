"""Scenes of each object set, reproducible from a seed, and VPG's test cases as scenes.

World frame: origin at the centre of the work surface (the table top), z up, metres; teeth fall into
the cell's bin (``world.cell``), whose floor is at ``cell.surface_z``. A generated scene places every
object a small gap above whatever is below its footprint (the floor or objects placed before it), so
nothing starts interpenetrating; the cell then drops it and lets it settle (``Scene.settle``). Layouts (``cfg.scene.layout``):

- ``packed`` (suspension): each neighbour as close to the target as it fits on the table;
- ``clutter`` (ycb, blocks): neighbours at random within ``spread_m`` of the target, on the table
  where there is room, else on top of others;
- ``bin`` (teeth): teeth poured around the bin's centre (normal, sigma ``spread_m / 3``) in random
  orientations, stacking where they fall onto each other;
- ``rows`` (blocks' development scenes for Xu et al.'s hard cases): every block stood on its face
  nearest ``ROW_HEIGHT_M`` tall, squared to one yaw, and set edge to edge with the blocks already
  placed (a millimetre or two apart), nearest the target first: a plateau of one height with seams,
  as in Xu's cases, drawn afresh from each seed;
- ``covered`` (blocks' development scenes for Xu's case 8): the ``rows`` layout with its last block
  laid on the target's top instead, its centre within ``COVER_OFFSET_M`` of the target's: the goal
  under another block, drawn afresh from each seed.

Phase ``alone`` is the target by itself near the centre (training phase 1).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import cast

import numpy as np
import shapely
import trimesh
from shapely import affinity
from scipy.spatial.transform import Rotation

from stablegrasp.config import OBJECT_SETS, ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.world import cell
from stablegrasp.world.objects.blocks import DEFAULT_MESH_DIR, VPG_COLOURS, block_models
from stablegrasp.world.objects.convex import concatenate
from stablegrasp.world.objects.model import ObjectModel, Placement, Scene, per_shape
from stablegrasp.world.objects.suspension import suspension_models
from stablegrasp.world.objects.teeth import teeth_models
from stablegrasp.world.objects.vpg_cases import read_case, read_goals
from stablegrasp.world.objects.ycb import ycb_models

PHASES = ("alone", "clutter")
TARGET_RADIUS_M = 0.02  # the target's centre lies within this of the work surface centre
GAP_M = 0.003  # clearance between footprints, and drop height above what lies below
BIN_MARGIN_M = 0.012  # teeth start at least this far inside the bin's walls (about half a tooth)
CANDIDATES = 200  # positions tried per object
ROW_HEIGHT_M = 0.05  # the height every block of a ``rows`` scene stands to (each of VPG's blocks has such a face)
ROW_GAP_M = (0.0005, 0.002)  # the range of the gaps between neighbours in a row
ROW_NEAREST = 4  # a row's next block goes to one of the this many free places nearest the target
COVER_OFFSET_M = 0.01  # a ``covered`` scene's cover has its centre within this of the target's, in the plane
# How each set's parts are turned before the random yaw: as built (suspension parts and YCB scans are
# built resting), onto a stable face drawn by its probability (VPG's block frames are not resting
# poses), or uniformly at random (teeth tumbling into a bin).
ORIENTATION = {"suspension": "built", "ycb": "built", "blocks": "stable", "teeth": "tumble"}


def object_models(cfg: ObjectSetConfig, mesh_dir: Path | None = None) -> list[ObjectModel]:
    """The models a scene of ``cfg.name`` draws from (``mesh_dir``: the blocks' folder)."""
    return list(_models(cfg.name, Path(mesh_dir or DEFAULT_MESH_DIR)))


@functools.cache
def _models(name: str, mesh_dir: Path) -> tuple[ObjectModel, ...]:
    """Built (or read from the mesh cache) once per process: every episode's scene draws from them."""
    if name == "suspension":
        return tuple(suspension_models())
    if name == "teeth":
        return tuple(teeth_models())
    if name == "ycb":
        return tuple(ycb_models())
    if name == "blocks":
        return tuple(block_models(mesh_dir).values())
    raise UserError(f"unknown object set {name!r}; choose one of {', '.join(OBJECT_SETS)}")


def class_names(cfg: ObjectSetConfig) -> list[str]:
    """The classes of ``cfg``'s set, sorted by name."""
    return sorted({m.class_name for m in object_models(cfg)})


def make_scene(cfg: ObjectSetConfig, seed: int, phase: str = "clutter", mesh_dir: Path | None = None,
               orientation: str | None = None) -> Scene:
    """A scene of ``cfg``'s set: the same ``seed`` always gives the same scene.

    The target is drawn by the seed's generator; in phase ``clutter`` between ``cfg.scene.min_objects``
    and ``max_objects`` objects (target included) are laid out as ``cfg.scene.layout`` says. They lie
    as ``orientation`` says (``built``, ``stable`` or ``tumble``), by default as the set's parts do
    (``ORIENTATION``).
    """
    if phase not in PHASES:
        raise UserError(f"unknown scene phase {phase!r}; choose one of {', '.join(PHASES)}")
    library = object_models(cfg, mesh_dir)
    rng = np.random.default_rng(seed)
    count = 1 if phase == "alone" else int(rng.integers(cfg.scene.min_objects, cfg.scene.max_objects + 1))
    picks = rng.choice(len(library), size=count, replace=count > len(library))
    models = [library[i] for i in picks]
    if cfg.name == "blocks":  # VPG colours every block differently from its palette
        colours = rng.permutation(len(VPG_COLOURS))
        models = [dataclasses.replace(m, rgba=(*VPG_COLOURS[colours[i % len(colours)]], 1.0)) for i, m in enumerate(models)]

    floor = cell.surface_z(cfg)  # the table top, or the bin's floor
    if cfg.scene.layout in ("rows", "covered") and phase == "clutter":
        return _rows_scene(cfg, models, floor, seed, rng)
    placed: list[_Footprint] = []
    placements: list[Placement] = []
    for i, model in enumerate(models):
        rotation = _orientation(model, orientation or ORIENTATION[cfg.name], rng)
        shape = _Footprint.of(model, rotation)
        if i == 0:
            xy = _in_disc(TARGET_RADIUS_M, rng)
        else:
            xy = _choose(shape, placed, floor, placements[0].position[:2], cfg.scene.layout, cfg.scene.spread_m, rng)
        z = shape.bottom_at(xy, placed, floor) + GAP_M - shape.zmin
        placed.append(shape.moved(xy, z))
        placements.append(Placement(i, model, np.array([xy[0], xy[1], z]), rotation.as_quat(scalar_first=True)))
    return Scene(cfg.name, tuple(placements), target_id=0, seed=seed, settle=True, meta={"phase": phase, "layout": cfg.scene.layout})


def load_vpg_case(path: Path, mesh_dir: Path = DEFAULT_MESH_DIR, goals_file: Path | None = None, target_line: int | None = None) -> Scene:
    """A VPG test case as a resting scene (``settle=False``), in our world frame.

    The target is ``target_line`` if given, else the case's goal in ``goals_file`` if given (a case
    it does not list is a user error), else line 0. Parked lines (Z < -1) are left out; placement ids
    count the remaining lines in order and ``meta["lines"]`` maps each id back to its line index.
    """
    path = Path(path)
    lines = [o for o in read_case(path) if not o.parked]
    if target_line is None and goals_file is not None:
        goals = read_goals(Path(goals_file))
        if path.name not in goals:
            raise UserError(f"{goals_file}: no goal for case {path.name}")
        target_line = goals[path.name]
    target_line = lines[0].line if target_line is None else target_line
    ids = {o.line: i for i, o in enumerate(lines)}
    if target_line not in ids:
        raise UserError(f"{path}: goal line index {target_line} is not an object in the scene")

    blocks = block_models(Path(mesh_dir))
    placements = []
    for i, o in enumerate(lines):
        name = Path(o.mesh).stem
        if Path(o.mesh).suffix != ".obj" or name not in blocks:
            raise UserError(f"{path}: line {o.line + 1}: mesh {o.mesh} not found in {mesh_dir}")
        model = dataclasses.replace(blocks[name], rgba=(*o.rgb, 1.0))
        placements.append(Placement(i, model, o.position, o.quaternion))
    return Scene(
        "blocks", tuple(placements), target_id=ids[target_line], settle=False,
        meta={"case": str(path), "lines": [o.line for o in lines]},
    )


CASE_SHIFT_M = 0.005  # a perturbed case trial moves the arrangement up to this far (uniform in a disc)
CASE_TURN_RAD = float(np.radians(5.0))  # and turns it about its centre by up to this much either way


def perturb_case(scene: Scene, seed: int) -> Scene:
    """The case ``scene`` set up again, a little off: the whole arrangement moved by up to CASE_SHIFT_M
    and turned about the vertical through its centre by up to CASE_TURN_RAD, drawn from ``seed``.

    A case is a resting arrangement the simulator replays exactly; repeated trials of it (Xu et al. run
    30 a case) differ only by such a perturbation. It is rigid because the arrangements are tight:
    blocks moved one by one would start inside each other.
    """
    rng = np.random.default_rng(seed)
    shift = np.append(_in_disc(CASE_SHIFT_M, rng), 0.0)
    turn = Rotation.from_euler("z", rng.uniform(-CASE_TURN_RAD, CASE_TURN_RAD))
    xy = np.array([o.position[:2] for o in scene.objects])
    centre = np.append((xy.min(axis=0) + xy.max(axis=0)) / 2.0, 0.0)
    objects = tuple(
        dataclasses.replace(
            o,
            position=centre + shift + turn.apply(o.position - centre),
            quaternion=(turn * Rotation.from_quat(o.quaternion, scalar_first=True)).as_quat(scalar_first=True),
        )
        for o in scene.objects
    )
    return dataclasses.replace(scene, objects=objects, seed=seed, meta={**scene.meta, "perturbation_seed": seed})


@dataclasses.dataclass(frozen=True)
class _Footprint:
    """An object's outline seen from above (convex, world xy) and its height span."""

    polygon: shapely.Polygon
    zmin: float  # of the rotated model relative to its origin; for placed ones, world
    zmax: float

    @classmethod
    def of(cls, model: ObjectModel, rotation: Rotation) -> "_Footprint":
        points = rotation.apply(np.concatenate([p.vertices for p in model.collision]))
        outline = cast(shapely.Polygon, shapely.MultiPoint(points[:, :2]).convex_hull)  # a solid's: a polygon
        return cls(outline, float(points[:, 2].min()), float(points[:, 2].max()))

    def moved(self, xy: np.ndarray, z: float) -> "_Footprint":
        return _Footprint(affinity.translate(self.polygon, xy[0], xy[1]), self.zmin + z, self.zmax + z)

    def bottom_at(self, xy: np.ndarray, placed: list["_Footprint"], floor: float) -> float:
        """The highest top among placed objects under this outline at ``xy``, else ``floor``."""
        return float(self.bottoms_at(np.asarray(xy, float)[None], placed, floor)[0])

    def bottoms_at(self, xys: np.ndarray, placed: list["_Footprint"], floor: float) -> np.ndarray:
        """:meth:`bottom_at` for each of (K, 2) positions, in one vectorised shapely pass (the outline
        moved by adding the offset to its coordinates, as ``affinity.translate`` does)."""
        ring = shapely.get_coordinates(self.polygon.exterior)
        outlines = shapely.buffer(shapely.polygons(ring[None] + xys[:, None, :]), GAP_M)
        if not placed:
            return np.full(len(xys), floor)
        touching = shapely.intersects(outlines[:, None], np.array([p.polygon for p in placed])[None, :])
        tops = np.where(touching, np.array([p.zmax for p in placed])[None, :], -np.inf).max(axis=1)
        return np.where(touching.any(axis=1), tops, floor)


def _orientation(model: ObjectModel, how: str, rng: np.random.Generator) -> Rotation:
    if how == "tumble":
        return Rotation.random(rng=rng)
    yaw = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    if how == "built":
        return yaw
    transforms, probabilities = _stable_poses(model)
    face = rng.choice(len(transforms), p=probabilities / probabilities.sum())
    return yaw * Rotation.from_matrix(transforms[face][:3, :3])


@per_shape
def _stable_poses(model: ObjectModel) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's resting poses of the model's hull and their probabilities (0.1 s a block)."""
    parts = concatenate([trimesh.Trimesh(p.vertices, p.faces) for p in model.collision])
    return trimesh.poses.compute_stable_poses(parts.convex_hull, center_mass=parts.center_mass)


def _in_disc(radius_m: float, rng: np.random.Generator) -> np.ndarray:
    """A point (x, y) drawn uniformly from the disc of ``radius_m`` about the origin."""
    r, a = radius_m * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
    return np.array([r * np.cos(a), r * np.sin(a)])


def _rows_scene(cfg: ObjectSetConfig, models: list[ObjectModel], floor: float, seed: int,
                rng: np.random.Generator) -> Scene:
    """The ``rows`` and ``covered`` layouts: laid out square to the world axes, then turned as one by a
    random yaw about the target's centre."""
    frame = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
    target_xy = _in_disc(TARGET_RADIUS_M, rng)
    placed: list[_Footprint] = []
    placements: list[Placement] = []
    for i, model in enumerate(models):
        if cfg.scene.layout == "covered" and i == len(models) - 1:
            rotation = _orientation(model, "stable", rng)
            shape = _Footprint.of(model, rotation)
            xy = _in_disc(COVER_OFFSET_M, rng)
            z = placed[0].zmax + GAP_M - shape.zmin
        else:
            rotation = _squared_on_face(model, ROW_HEIGHT_M, rng)
            shape = _Footprint.of(model, rotation)
            xy = np.zeros(2) if i == 0 else _beside(shape, placed, rng)
            z = floor + GAP_M - shape.zmin
        placed.append(shape.moved(xy, z))
        world_xy = target_xy + frame.apply(np.append(xy, 0.0))[:2]
        placements.append(Placement(i, model, np.array([*world_xy, z]), (frame * rotation).as_quat(scalar_first=True)))
    return Scene(cfg.name, tuple(placements), target_id=0, seed=seed, settle=True, meta={"phase": "clutter", "layout": cfg.scene.layout})


def _squared_on_face(model: ObjectModel, height_m: float, rng: np.random.Generator) -> Rotation:
    """The model resting on the stable face that makes it nearest ``height_m`` tall, its outline's
    minimum rectangle turned square to the axes, then by a random multiple of 90 degrees."""
    transforms, _ = _stable_poses(model)
    points = np.concatenate([p.vertices for p in model.collision])
    heights = [np.ptp(points @ t[:3, :3].T[:, 2]) for t in transforms]
    face = Rotation.from_matrix(transforms[int(np.argmin(np.abs(np.array(heights) - height_m)))][:3, :3])
    outline = shapely.MultiPoint(face.apply(points)[:, :2]).minimum_rotated_rectangle
    corners = shapely.get_coordinates(outline)
    edge = corners[1] - corners[0]
    square = Rotation.from_euler("z", -np.arctan2(edge[1], edge[0]) + rng.integers(4) * np.pi / 2)
    return square * face


def _beside(shape: _Footprint, placed: list[_Footprint], rng: np.random.Generator) -> np.ndarray:
    """Where (layout xy, the target at the origin) ``shape`` goes edge to edge with a placed outline,
    beside it along x or y, its edges or centre lined up with that outline's, overlapping none."""
    own = np.array(shape.polygon.bounds)  # (minx, miny, maxx, maxy) about the shape's origin
    places: list[np.ndarray] = []
    for other in placed:
        box = np.array(other.polygon.bounds)
        for axis in (0, 1):
            across = 1 - axis
            lined_up = (box[across] - own[across], box[across + 2] - own[across + 2],
                        (box[across] + box[across + 2] - own[across] - own[across + 2]) / 2)
            for side in (-1, 1):
                gap = rng.uniform(*ROW_GAP_M)
                along = box[axis + 2] + gap - own[axis] if side > 0 else box[axis] - gap - own[axis + 2]
                for offset in lined_up:
                    xy = np.empty(2)
                    xy[axis], xy[across] = along, offset
                    places.append(xy)
    candidates = np.array(places)
    # One outline per candidate (shapely's vectorised form: an array of polygons).
    moved = np.asarray(shapely.polygons(shapely.get_coordinates(shape.polygon.exterior)[None] + candidates[:, None, :]))
    clear = ~np.asarray(shapely.intersects(moved[:, None], np.array([p.polygon for p in placed])[None, :])).any(axis=1)
    free = candidates[clear]
    nearest = np.argsort(np.linalg.norm(free, axis=1))[:ROW_NEAREST]
    return free[rng.choice(nearest)]


def _choose(
    shape: _Footprint, placed: list[_Footprint], floor: float, centre: np.ndarray, layout: str, spread: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Where (world xy) the next neighbour goes, as the layout wants."""
    if layout == "bin":  # poured around the centre: teeth fall where they fall, onto each other
        inside = cell.BIN_INNER_M / 2 - BIN_MARGIN_M
        return np.clip(centre + rng.normal(0.0, spread / 8, 2), -inside, inside)
    for radius in (spread, 1.5 * spread, 2.0 * spread):  # widen before stacking: stacks topple
        r = radius * np.sqrt(rng.uniform(size=CANDIDATES))
        a = rng.uniform(0, 2 * np.pi, CANDIDATES)
        candidates = centre + np.c_[r * np.cos(a), r * np.sin(a)]
        heights = shape.bottoms_at(candidates, placed, floor)
        on_table = np.flatnonzero(heights == floor)
        if len(on_table):
            if layout == "packed":
                return candidates[on_table[np.argmin(np.linalg.norm(candidates[on_table] - centre, axis=1))]]
            return candidates[on_table[0]]
    return candidates[int(np.argmin(heights))]  # no room on the table: the lowest spot on the others
