"""The ``suspension`` set: a spring cap, a piston shaft and a coil spring, made by code at real sizes.

All three are solid steel (7850 kg/m^3) and built in a resting pose on the table (z up): the cap
stands on its flange with the cup open upwards, the shaft and the spring lie along x. Convex parts are
exact by construction (no decomposition needed): the cap is a disc plus wall sectors, the shaft two
cylinders, the spring a helical tube cut into short straight segments so that its coils, with 7.5 mm
gaps between them, show in a 4 mm/pixel heightmap. Colours are far apart in hue (red, blue, yellow)
for the colour-based perception of the side camera.
"""

from __future__ import annotations

import numpy as np
import trimesh

from stablegrasp.world.objects.convex import build_model, concatenate, hull, parts_volume
from stablegrasp.world.objects.model import ObjectModel

STEEL_KG_M3 = 7850.0

# Cap: flanged cup, metres.
CAP_FLANGE_RADIUS = 0.025  # 50 mm across
CAP_FLANGE_THICKNESS = 0.003
CAP_CUP_RADIUS = 0.017
CAP_WALL = 0.0025
CAP_HEIGHT = 0.020
CAP_RGBA = (0.80, 0.15, 0.12, 1.0)

# Shaft: 15 mm rod, 150 mm long, with a 10 mm threaded end of 20 mm.
SHAFT_RADIUS = 0.0075
SHAFT_LENGTH = 0.150
SHAFT_THREAD_RADIUS = 0.005
SHAFT_THREAD_LENGTH = 0.020
SHAFT_RGBA = (0.15, 0.35, 0.85, 1.0)

# Spring: 40 mm across (outside), 80 mm long, 5 mm wire, 6 turns.
SPRING_OUTER_RADIUS = 0.020
SPRING_LENGTH = 0.080
SPRING_WIRE_RADIUS = 0.0025
SPRING_TURNS = 6
SPRING_SEGMENTS_PER_TURN = 10  # collision segments; each spans 36 degrees of the helix
SPRING_RGBA = (0.95, 0.80, 0.10, 1.0)


def suspension_models() -> list[ObjectModel]:
    """The three part types: cap, shaft, spring (class names as used by perception and metrics)."""
    return [cap(), shaft(), spring()]


def cap() -> ObjectModel:
    r_in, top = CAP_CUP_RADIUS - CAP_WALL, CAP_HEIGHT
    # (radius, z) outline, revolved about z: flange, outer cup wall, rim, inner wall, cup floor.
    profile = np.array(
        [
            [0.0, 0.0],
            [CAP_FLANGE_RADIUS, 0.0],
            [CAP_FLANGE_RADIUS, CAP_FLANGE_THICKNESS],
            [CAP_CUP_RADIUS, CAP_FLANGE_THICKNESS],
            [CAP_CUP_RADIUS, top],
            [r_in, top],
            [r_in, CAP_FLANGE_THICKNESS],
            [0.0, CAP_FLANGE_THICKNESS],
        ]
    )
    visual = trimesh.creation.revolve(profile, sections=48)
    parts = [trimesh.creation.cylinder(CAP_FLANGE_RADIUS, CAP_FLANGE_THICKNESS, sections=32).apply_translation([0, 0, CAP_FLANGE_THICKNESS / 2])]
    sectors = 12
    for k in range(sectors):
        a = np.linspace(2 * np.pi * k / sectors, 2 * np.pi * (k + 1) / sectors, 4)
        ring = np.concatenate([np.c_[r * np.cos(a), r * np.sin(a)] for r in (r_in, CAP_CUP_RADIUS)])
        parts.append(hull(np.concatenate([np.c_[ring, np.full(len(ring), z)] for z in (CAP_FLANGE_THICKNESS, top)])))
    return build_model("cap", visual, parts, CAP_RGBA, STEEL_KG_M3 * parts_volume(parts))


def shaft() -> ObjectModel:
    body_length = SHAFT_LENGTH - SHAFT_THREAD_LENGTH
    sections = 24
    rod = trimesh.creation.cylinder(SHAFT_RADIUS, body_length, sections=sections).apply_translation([0, 0, body_length / 2])
    thread = trimesh.creation.cylinder(SHAFT_THREAD_RADIUS, SHAFT_THREAD_LENGTH, sections=sections).apply_translation(
        [0, 0, body_length + SHAFT_THREAD_LENGTH / 2]
    )
    # Lying along x on a flat facet of the rod (on an edge of the polygon it would roll off it).
    lay = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]) @ trimesh.transformations.rotation_matrix(
        np.pi / sections, [0, 0, 1]
    )
    parts = [m.apply_transform(lay) for m in (rod, thread)]
    lift = -parts[0].vertices[:, 2].min()
    parts = [m.apply_translation([-SHAFT_LENGTH / 2, 0, lift]) for m in parts]
    visual = concatenate(parts)
    return build_model("shaft", visual, parts, SHAFT_RGBA, STEEL_KG_M3 * parts_volume(parts))


def spring() -> ObjectModel:
    coil_radius = SPRING_OUTER_RADIUS - SPRING_WIRE_RADIUS
    pitch = (SPRING_LENGTH - 2 * SPRING_WIRE_RADIUS) / SPRING_TURNS

    def helix(samples_per_turn: int) -> np.ndarray:
        t = np.linspace(0.0, 2 * np.pi * SPRING_TURNS, SPRING_TURNS * samples_per_turn + 1)
        # Axis along x, lying on the table: the lowest wire point touches z = 0.
        return np.c_[
            SPRING_WIRE_RADIUS + pitch * t / (2 * np.pi) - SPRING_LENGTH / 2,
            coil_radius * np.cos(t),
            SPRING_OUTER_RADIUS + coil_radius * np.sin(t),
        ]

    rings = _tube_rings(helix(SPRING_SEGMENTS_PER_TURN), SPRING_WIRE_RADIUS, sides=8)
    parts = [hull(np.concatenate([a, b])) for a, b in zip(rings[:-1], rings[1:])]
    visual = _tube_mesh(_tube_rings(helix(32), SPRING_WIRE_RADIUS, sides=12))
    return build_model("spring", visual, parts, SPRING_RGBA, STEEL_KG_M3 * parts_volume(parts))


def _tube_rings(path: np.ndarray, radius: float, sides: int) -> list[np.ndarray]:
    """Circles of ``radius`` around each point of a smooth 3-D path, normal to its tangent."""
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    # The spring's axis (x) is never parallel to the helix tangent, so it gives a stable normal.
    normal = np.cross(tangent, [1.0, 0.0, 0.0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    binormal = np.cross(tangent, normal)
    a = 2 * np.pi * np.arange(sides) / sides
    return [p + radius * (np.cos(a)[:, None] * n + np.sin(a)[:, None] * b) for p, n, b in zip(path, normal, binormal)]


def _tube_mesh(rings: list[np.ndarray]) -> trimesh.Trimesh:
    """A closed tube through ``rings`` (each (S, 3)), capped at both ends."""
    sides, count = len(rings[0]), len(rings)
    vertices = np.concatenate([*rings, [rings[0].mean(0), rings[-1].mean(0)]])
    faces = []
    for i in range(count - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces += [[a, b, b + sides], [a, b + sides, a + sides]]
    start, end = len(vertices) - 2, len(vertices) - 1
    last = (count - 1) * sides
    faces += [[start, (j + 1) % sides, j] for j in range(sides)]
    faces += [[end, last + j, last + (j + 1) % sides] for j in range(sides)]
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=False)
    mesh.fix_normals()
    return mesh
