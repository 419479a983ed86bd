"""Convex collision parts for object meshes: coacd decomposition (cached on disk) and hull helpers.

Every object set turns its shapes into an :class:`ObjectModel` here: a visual mesh plus convex parts,
all in the object's own frame (metres). coacd is slow (seconds to tens of seconds per mesh on two
cores), so its result is stored under the cache folder keyed by the mesh's bytes and the settings;
a second run loads it in milliseconds.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import asdict, dataclass
from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from stablegrasp.world.objects.model import Mesh, ObjectModel

CACHE_ENV = "STABLEGRASP_CACHE"


@dataclass(frozen=True)
class CoacdSettings:
    """coacd parameters; modest values keep a whole YCB build to a few minutes on two cores."""

    threshold: float = 0.1  # concavity allowed per part (fraction of the mesh's size)
    max_convex_hull: int = 12
    preprocess_resolution: int = 30
    resolution: int = 1000
    mcts_nodes: int = 10
    mcts_iterations: int = 60
    mcts_max_depth: int = 2
    max_ch_vertex: int = 48
    seed: int = 0


def cache_root() -> Path:
    """The cache folder: ``$STABLEGRASP_CACHE`` if set, else ``~/.cache/stablegrasp``."""
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "stablegrasp")


def decompose(mesh: trimesh.Trimesh, settings: CoacdSettings, cache_dir: Path) -> list[trimesh.Trimesh]:
    """Convex parts of ``mesh`` from coacd, loaded from ``cache_dir`` when computed before."""
    key = hashlib.sha256()
    key.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    key.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    key.update(repr(sorted(asdict(settings).items())).encode())
    path = cache_dir / f"coacd-{key.hexdigest()[:24]}.npz"
    if path.is_file():
        with np.load(path) as data:
            counts = data["counts"]
            verts = np.split(data["vertices"], np.cumsum(counts[:, 0])[:-1])
            faces = np.split(data["faces"], np.cumsum(counts[:, 1])[:-1])
        return [trimesh.Trimesh(v, f, process=False) for v, f in zip(verts, faces)]

    import coacd  # imported here: only a cache miss needs it

    coacd.set_log_level("error")
    raw = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), decimate=True, **asdict(settings))
    parts = [hull(np.asarray(v)) for v, _ in raw]
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        vertices=np.concatenate([p.vertices for p in parts]),
        faces=np.concatenate([p.faces for p in parts]),
        counts=np.array([[len(p.vertices), len(p.faces)] for p in parts]),
    )
    tmp.replace(path)  # atomic: a run killed mid-write never leaves a half file behind
    return parts


def hull(points: np.ndarray) -> trimesh.Trimesh:
    """The convex hull of (N, 3) points, metres."""
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def concatenate(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """``trimesh.util.concatenate(meshes)``: one mesh of them all (trimesh's annotation says any Geometry)."""
    return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))


def to_mesh(mesh: trimesh.Trimesh) -> Mesh:
    return Mesh(vertices=np.asarray(mesh.vertices, dtype=float), faces=np.asarray(mesh.faces, dtype=np.int32))


def build_model(
    class_name: str,
    visual: trimesh.Trimesh,
    parts: list[trimesh.Trimesh],
    rgba: tuple[float, float, float, float],
    mass_kg: float,
    origin: np.ndarray | None = None,
) -> ObjectModel:
    """An :class:`ObjectModel` with everything moved so that ``origin`` becomes (0, 0, 0).

    ``origin`` defaults to the centre of mass of the parts (uniform density), as ``model.py`` asks.
    """
    if origin is None:
        origin = concatenate(parts).center_mass
    shift = -np.asarray(origin, dtype=float)
    moved = [p.copy().apply_translation(shift) for p in parts]
    return ObjectModel(
        class_name=class_name,
        collision=tuple(to_mesh(p) for p in moved),
        visual=to_mesh(visual.copy().apply_translation(shift)),
        rgba=rgba,
        mass_kg=float(mass_kg),
    )


def parts_volume(parts: list[trimesh.Trimesh]) -> float:
    """Total volume of convex parts, m^3 (overlaps counted twice; decompositions barely overlap)."""
    return float(sum(p.volume for p in parts))
