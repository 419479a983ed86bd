"""The ``teeth`` set: molars, premolars and incisors (8 to 25 mm) made by code, with seeded variation.

Each tooth is a composite of convex hulls that are also its collision parts: a crown (a rounded
prism through cervical, widest and occlusal outlines), cusps (ellipsoids whose gaps form the occlusal
fossae) and tapered roots. Base sizes follow average permanent-tooth dimensions (crown width,
thickness and height, root length); every tooth is scaled and reshaped by its own random draw, so no
two are alike. Density 2000 kg/m^3, about a natural tooth's (a molar weighs about 2 g). Frame: crown
up, roots down, origin at the centre of mass; a scene drops them in random orientations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
import trimesh

from stablegrasp.world.objects.convex import build_model, concatenate, hull, parts_volume
from stablegrasp.world.objects.model import ObjectModel

TOOTH_KG_M3 = 2000.0
KINDS = ("molar", "premolar", "incisor")
RGBA = (0.93, 0.90, 0.80, 1.0)  # ivory



class _Shape(TypedDict):
    width: float
    thickness: float
    crown: float
    root: float
    roots: int
    cusps: list[tuple[float, float]]


# Average dimensions, metres: crown width (mesio-distal), thickness (bucco-lingual), crown height,
# root length, number of roots, cusps as (x, y) offsets in units of the crown's half sizes.
_BASE: dict[str, _Shape] = {
    "molar": dict(width=0.0105, thickness=0.0105, crown=0.0065, root=0.0110, roots=3,
                  cusps=[(-0.45, -0.45), (0.45, -0.45), (-0.45, 0.45), (0.45, 0.45)]),
    "premolar": dict(width=0.0075, thickness=0.0090, crown=0.0075, root=0.0125, roots=1,
                     cusps=[(0.0, -0.45), (0.0, 0.45)]),
    "incisor": dict(width=0.0085, thickness=0.0070, crown=0.0095, root=0.0115, roots=1, cusps=[]),
}


def teeth_models(per_kind: int = 8, seed: int = 0) -> list[ObjectModel]:
    """A library of ``per_kind`` teeth of each kind, all different, reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    return [tooth(kind, rng) for kind in KINDS for _ in range(per_kind)]


def tooth(kind: str, rng: np.random.Generator) -> ObjectModel:
    """One tooth of ``kind`` ("molar", "premolar" or "incisor") with shape drawn from ``rng``."""
    base = _BASE[kind]
    scale = rng.uniform(0.9, 1.08)
    hw = base["width"] / 2 * scale * rng.uniform(0.93, 1.07)
    ht = base["thickness"] / 2 * scale * rng.uniform(0.93, 1.07)
    crown = base["crown"] * scale * rng.uniform(0.92, 1.08)
    root = base["root"] * scale * rng.uniform(0.9, 1.1)

    if kind == "incisor":
        # Chisel crown: a cervical oval narrowing to a thin incisal edge.
        outlines = [(0.0, 0.80, 0.85), (0.35 * crown, 1.0, 1.0), (crown, 1.05, 0.2)]
    else:
        outlines = [(0.0, 0.82, 0.82), (0.45 * crown, 1.0, 1.0), (0.75 * crown, 0.9, 0.9)]
    squareness = 4.0 if kind == "molar" else 2.6
    parts = [hull(np.concatenate([_superellipse(hw * sx, ht * sy, squareness, z) for z, sx, sy in outlines]))]

    cusp_r = np.array([0.45 * hw, 0.45 * ht, 0.30 * crown])  # radii of the cusps, if the kind has any
    for cx, cy in base["cusps"]:
        height = rng.uniform(0.8, 1.2)
        centre = [cx * hw, cy * ht, 0.75 * crown + 0.05 * crown * (height - 1)]
        parts.append(_ellipsoid(centre, cusp_r * [1.0, 1.0, height]))

    # Roots: tapered from the cervical outline to an apex, splayed apart for multi-rooted teeth.
    neck = 0.8 * np.array([hw, ht])
    count = base["roots"]
    for k in range(count):
        angle = 2 * np.pi * k / count + rng.uniform(-0.3, 0.3)
        spread = 0.5 if count > 1 else 0.0
        top_centre = np.array([np.cos(angle), np.sin(angle)]) * neck * spread
        splay = rng.uniform(0.2, 0.4) if count > 1 else rng.uniform(0.0, 0.1)
        apex = top_centre * (1 + splay * 2) + rng.uniform(-0.1, 0.1, 2) * neck
        top_half = neck / (1.7 if count > 1 else 1.0)
        ring_top = _superellipse(top_half[0], top_half[1], 2.4, 0.0, top_centre)
        ring_apex = _superellipse(0.25 * top_half[0], 0.25 * top_half[1], 2.0, -root, apex)
        parts.append(hull(np.concatenate([ring_top, ring_apex])))

    visual = concatenate(parts)
    return build_model(kind, visual, parts, RGBA, TOOTH_KG_M3 * parts_volume(parts))


def _superellipse(a: float, b: float, exponent: float, z: float, centre: tuple[float, float] | np.ndarray = (0.0, 0.0),
                  n: int = 20) -> np.ndarray:
    """(n, 3) points of |x/a|^e + |y/b|^e = 1 at height z: e = 2 an ellipse, larger a rounded box."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    x = a * np.sign(c) * np.abs(c) ** (2 / exponent) + centre[0]
    y = b * np.sign(s) * np.abs(s) ** (2 / exponent) + centre[1]
    return np.c_[x, y, np.full(n, z)]


def _ellipsoid(centre: Sequence[float], radii: np.ndarray) -> trimesh.Trimesh:
    sphere = trimesh.creation.icosphere(subdivisions=1)
    return hull(sphere.vertices * radii + centre)
