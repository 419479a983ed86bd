"""A compiled cell model and its index: the ids and addresses every simulated part looks up once by name.

:func:`compile_cell` builds the model from :func:`stablegrasp.world.cell.build_spec`; :class:`CellIndex`
names its joints, actuators, sites, cameras and object bodies; :func:`reset_robot` puts the arm home.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.world.cell import (
    ARM_JOINTS,
    DRIVER_JOINTS,
    FINGER_ACTUATOR,
    FIXTURE_PREFIX,
    HOME_JOINTS,
    PAD_GEOMS,
    SIDE_CAMERA,
    WRIST_CAMERA,
    build_spec,
    object_body_name,
)
from stablegrasp.world.objects.model import Placement

@dataclass(frozen=True)
class CellIndex:
    """Ids and addresses in a compiled cell model, looked up once by name."""

    arm_qpos: np.ndarray  # (6,) qpos addresses of the arm joints
    arm_dof: np.ndarray  # (6,) dof addresses
    arm_actuators: np.ndarray  # (6,)
    arm_range: np.ndarray  # (6, 2) joint limits, radians
    finger_actuator: int
    driver_qpos: np.ndarray  # (2,)
    robot_qpos: np.ndarray  # qpos addresses of every robot joint (arm and gripper)
    robot_dof: np.ndarray
    tcp_site: int
    base_body: int
    pad_geoms: np.ndarray
    robot_bodies: np.ndarray  # the arm's and gripper's bodies, cameras' included
    robot_geoms: np.ndarray  # every colliding geom of the arm and gripper
    fixture_geoms: np.ndarray  # table, bin, drop tray
    wrist_camera: int
    side_camera: int
    object_bodies: dict[int, int]  # scene object id -> body id
    object_qpos: dict[int, int]  # scene object id -> qpos address of its free joint

    @classmethod
    def of(cls, model: mujoco.MjModel, object_ids: Sequence[int]) -> "CellIndex":
        joints = [model.joint(name) for name in ARM_JOINTS]
        actuators = [model.actuator(name.removesuffix("_joint")).id for name in ARM_JOINTS]
        base = model.body("base").id
        robot_bodies = {b for b in range(model.nbody) if _has_ancestor(model, b, base)}
        robot_joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] in robot_bodies]
        colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        robot_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in robot_bodies and colliding[g]]
        fixtures = [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith(FIXTURE_PREFIX)]
        bodies = {i: model.body(object_body_name(i)).id for i in object_ids}
        return cls(
            arm_qpos=np.array([j.qposadr[0] for j in joints]),
            arm_dof=np.array([j.dofadr[0] for j in joints]),
            arm_actuators=np.array(actuators),
            arm_range=np.array([j.range for j in joints]),
            finger_actuator=model.actuator(FINGER_ACTUATOR).id,
            driver_qpos=np.array([model.joint(n).qposadr[0] for n in DRIVER_JOINTS]),
            robot_qpos=np.array([model.jnt_qposadr[j] for j in robot_joints]),
            robot_dof=np.array([model.jnt_dofadr[j] for j in robot_joints]),
            tcp_site=model.site("tcp").id,
            base_body=base,
            pad_geoms=np.array([model.geom(n).id for n in PAD_GEOMS]),
            robot_bodies=np.array(sorted(robot_bodies)),
            robot_geoms=np.array(robot_geoms),
            fixture_geoms=np.array(fixtures),
            wrist_camera=model.camera(WRIST_CAMERA).id,
            side_camera=model.camera(SIDE_CAMERA).id,
            object_bodies=bodies,
            object_qpos={i: int(model.jnt_qposadr[model.body_jntadr[b]]) for i, b in bodies.items()},
        )


def _has_ancestor(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


def compile_cell(cfg: ObjectSetConfig, placements: Sequence[Placement], *,
                 robot_visuals: bool = True) -> tuple[mujoco.MjModel, CellIndex]:
    """Compile the cell; the arm starts at HOME_JOINTS (see ``reset_robot``)."""
    model = build_spec(cfg, placements, robot_visuals=robot_visuals).compile()
    return model, CellIndex.of(model, [p.id for p in placements])


def reset_robot(model: mujoco.MjModel, data: mujoco.MjData, index: CellIndex) -> None:
    """Arm at home, fingers open, everything at rest; controls hold that posture."""
    data.qpos[index.robot_qpos] = model.qpos0[index.robot_qpos]
    data.qpos[index.arm_qpos] = HOME_JOINTS
    data.qvel[index.robot_dof] = 0.0
    data.ctrl[index.arm_actuators] = HOME_JOINTS
    data.ctrl[index.finger_actuator] = 0.0
    mujoco.mj_forward(model, data)
