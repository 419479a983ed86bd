"""The ``blocks`` set: VPG's toy blocks, read from a mesh folder (``.obj`` files in metres).

A copy of VPG's data (BSD-2, LICENSE kept) ships in ``stablegrasp/assets/vpg`` in VPG's own layout
(``objects/blocks/*.obj``, ``frames.json``, ``goals.json``, ``test-cases/``), and
:data:`DEFAULT_MESH_DIR` points there. Each block's frame is the one VPG's simulator gave the imported
shape, so that case-file poses apply unchanged: ``v_obj = A (v - c)`` with ``c`` the centre of the
file's bounding box and ``A`` from ``frames.json`` (searched next to the meshes and up to two folders
above, as in VPG's layout). Convex blocks collide as their hull; concave ones (``1.obj``, a block
with a half-round groove) as a coacd decomposition, cached like the YCB parts. Wooden toy blocks:
700 kg/m^3.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from stablegrasp.errors import UserError
from stablegrasp.world.objects.convex import CoacdSettings, build_model, cache_root, decompose, parts_volume
from stablegrasp.world.objects.model import ObjectModel

WOOD_KG_M3 = 700.0
DEFAULT_MESH_DIR = Path(str(resources.files("stablegrasp"))) / "assets" / "vpg" / "objects" / "blocks"
# VPG's colour palette (robot.py), 0..1: its case files use these colours.
VPG_COLOURS = np.array(
    [[78, 121, 167], [89, 161, 79], [156, 117, 95], [242, 142, 43], [237, 201, 72],
     [186, 176, 172], [255, 87, 89], [176, 122, 161], [118, 183, 178], [255, 157, 167]]
) / 255.0
CONVEX_TOLERANCE = 0.01  # a mesh within 1% of its hull's volume collides as that hull
# Finer than the YCB settings: a cylinder rests in 1.obj's groove in some cases, so the groove must keep its shape.
COACD = CoacdSettings(threshold=0.02, max_convex_hull=16, preprocess_resolution=50, resolution=2000)


def block_models(mesh_dir: Path = DEFAULT_MESH_DIR) -> dict[str, ObjectModel]:
    """All blocks in ``mesh_dir``, keyed by file stem ("0", "1", ...)."""
    mesh_dir = Path(mesh_dir)
    if not mesh_dir.is_dir():
        raise UserError(f"block mesh folder not found: {mesh_dir}")
    names = sorted(p.stem for p in mesh_dir.glob("*.obj"))
    if not names:
        raise UserError(f"no .obj meshes in {mesh_dir}")
    frames = _frames(mesh_dir)
    return {name: block_model(mesh_dir / f"{name}.obj", frames) for name in names}


def block_model(path: Path, frames: dict[str, np.ndarray]) -> ObjectModel:
    """One block from its ``.obj`` file, in VPG's frame for it (``frames`` from ``frames.json``)."""
    if not path.is_file():
        raise UserError(f"block mesh not found: {path}")
    if path.stem not in frames:
        raise UserError(f"frames.json has no frame for mesh {path.name}")
    try:
        # force="mesh": one mesh, unless the file holds none (points only, say), which the checks below refuse
        mesh = cast(trimesh.Trimesh, trimesh.load(path, force="mesh", process=False))
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise UserError(f"cannot read mesh {path}: {type(exc).__name__}") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))))
    if len(vertices) < 4 or not len(getattr(mesh, "faces", ())) or not np.isfinite(vertices).all():
        raise UserError(f"{path}: not a solid mesh (needs 4 or more finite vertices and faces)")
    centre = mesh.bounds.mean(axis=0)
    transform = np.eye(4)
    transform[:3, :3] = frames[path.stem]
    transform[:3, 3] = -frames[path.stem] @ centre
    mesh.apply_transform(transform)
    mesh.merge_vertices()  # .obj files repeat vertices per face group; coacd wants them shared

    try:
        convex = mesh.convex_hull
    except Exception:  # qhull: the vertices span no volume
        raise UserError(f"{path}: not a solid mesh (its vertices span no volume)") from None
    if convex.volume <= 0:
        raise UserError(f"{path}: not a solid mesh (its vertices span no volume)")
    if abs(convex.volume - abs(mesh.volume)) <= CONVEX_TOLERANCE * convex.volume:
        parts = [convex]
    else:
        parts = decompose(mesh, COACD, cache_root() / "blocks")
    # Origin stays at the bounding-box centre: that is the point case files position.
    return build_model(path.stem, mesh, parts, (*VPG_COLOURS[0], 1.0), WOOD_KG_M3 * parts_volume(parts), origin=np.zeros(3))


def _frames(mesh_dir: Path) -> dict[str, np.ndarray]:
    for folder in (mesh_dir, mesh_dir.parent, mesh_dir.parent.parent):
        path = folder / "frames.json"
        if path.is_file():
            try:
                raw = json.loads(path.read_text())["frames"]
                return {name: np.array(matrix, dtype=float).reshape(3, 3) for name, matrix in raw.items()}
            except (ValueError, KeyError, TypeError) as exc:
                raise UserError(f"{path}: not a frames file ({exc})") from None
    raise UserError(f"frames.json not found in {mesh_dir} or the two folders above it")
