"""Object models into a MuJoCo spec: free bodies with convex collision parts, and a plain table.

Contact and solver settings are the ones measured to make grasps hold (``python -m stablegrasp.world.grasp_check``): condim 4,
solref 0.005 1, solimp 0.95 0.99 0.001, 2 ms timestep, elliptic cones, impratio 10, Newton solver,
implicitfast integrator, sleeping islands on. Sliding friction 0.5 (steel, wood or enamel on a table or on each other:
0.3-0.6); with 1.0 a part pushed at its side by a finger pad (friction 1.5) jammed against the table
instead of sliding or rolling away (``python -m stablegrasp.world.grasp_check``). Grasps hold by the
pads' own friction, which applies on pad contacts (the pads have contact priority).
Geom groups: 2 = visual (no collision), 3 = collision parts (hidden in default renders).
"""

from __future__ import annotations

import hashlib

import mujoco
import numpy as np
import trimesh

from stablegrasp.world.objects.convex import concatenate
from stablegrasp.world.objects.model import Mesh, ObjectModel, Placement, per_shape

VISUAL_GROUP = 2
COLLISION_GROUP = 3
FRICTION = (0.5, 0.01, 0.0002)
SOLREF = (0.005, 1.0)
SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
CONDIM = 4
TABLE_RGBA = (0.55, 0.55, 0.52, 1.0)


def configure_physics(spec: mujoco.MjSpec) -> None:
    """Solver options under which held and resting objects stay put (see the module docstring)."""
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Objects at rest sleep (MuJoCo's sleeping islands): their contacts with the table and each other
    # are skipped until an awake body (the robot, a moving part) touches them or the cell moves them,
    # which wakes them within the step. A settled clutter scene then steps 3-8x faster.
    spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def add_object(spec: mujoco.MjSpec, placement: Placement, name_prefix: str) -> mujoco.MjsBody:
    """Add ``placement``'s model as a free body named ``name_prefix`` under the world body.

    The body's inertia is the model's mass spread uniformly over its convex parts. Meshes are shared
    between bodies of the same model, so a scene of many copies compiles once per shape.
    """
    model = placement.model
    body = spec.worldbody.add_body(
        name=name_prefix,
        pos=np.asarray(placement.position, dtype=float),
        quat=np.asarray(placement.quaternion, dtype=float),
    )
    body.add_freejoint(name=f"{name_prefix}/free")
    com, inertia = mass_properties(model)
    body.explicitinertial = True
    body.mass = model.mass_kg
    body.ipos = com
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]

    for i, part in enumerate(model.collision):
        geom = body.add_geom(
            name=f"{name_prefix}/collision{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=_mesh(spec, part, mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX),
            group=COLLISION_GROUP,
            rgba=model.rgba,
        )
        _contact(geom)
    body.add_geom(
        name=f"{name_prefix}/visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=_mesh(spec, model.visual, mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL),
        group=VISUAL_GROUP,
        contype=0,
        conaffinity=0,
        density=0.0,
        rgba=model.rgba,
    )
    return body


def add_table(spec: mujoco.MjSpec, half_size_m: tuple[float, float] = (0.5, 0.5), thickness_m: float = 0.04) -> mujoco.MjsBody:
    """A static table whose top is world z = 0, centred on the world origin (the work surface centre)."""
    body = spec.worldbody.add_body(name="table")
    geom = body.add_geom(
        name="table/top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half_size_m[0], half_size_m[1], thickness_m / 2],
        pos=[0.0, 0.0, -thickness_m / 2],
        rgba=TABLE_RGBA,
    )
    _contact(geom)
    return body


@per_shape
def mass_properties(model: ObjectModel) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (3,) and inertia about it (3, 3), object frame, for the model's mass spread
    uniformly over its convex parts (kg m^2); remembered per shape (the hulls cost 0.1 s a model)."""
    hulls = concatenate([trimesh.Trimesh(p.vertices, p.faces).convex_hull for p in model.collision])
    hulls.density = model.mass_kg / hulls.volume
    return np.asarray(hulls.center_mass), np.asarray(hulls.moment_inertia)


def _contact(geom: mujoco.MjsGeom) -> None:
    geom.condim = CONDIM
    geom.friction = FRICTION
    geom.solref = SOLREF
    geom.solimp = SOLIMP


def _mesh(spec: mujoco.MjSpec, mesh: Mesh, inertia: mujoco.mjtMeshInertia) -> str:
    digest = hashlib.sha1(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(str(int(inertia)).encode())
    name = f"mesh-{digest.hexdigest()[:16]}"
    if spec.mesh(name) is None:
        spec.add_mesh(
            name=name,
            uservert=np.asarray(mesh.vertices, dtype=float).ravel().tolist(),
            userface=np.asarray(mesh.faces, dtype=int).ravel().tolist(),
            inertia=inertia,
        )
    return name
