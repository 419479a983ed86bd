"""Is an arm configuration collision-free? MuJoCo's own collision detection as the planner's test.

The checker keeps a private copy of the cell's ``MjModel`` and ``MjData``: setting the arm's joints
there, running ``mj_kinematics`` + ``mj_collision`` and counting the contacts that involve the arm never
disturbs the simulation. Everything that is not moved by the planned joints (table, bin, objects, the
arm's fixed base) is *environment*; the scene's object poses are those of the last :meth:`sync`.

Which contacts count (MoveIt's "allowed collision matrix", derived from the kinematic tree):

- environment against environment: never (objects resting on the table, touching each other);
- arm against environment: always, within ``padding`` metres (a contact is reported while the
  distance is below the geoms' margin, so the padding is a safety clearance);
- arm against arm: only between bodies that are *not* on the same or adjacent links. A "link" is the
  set of bodies moved by the same last arm joint, so the gripper's parts count as one link with the
  wrist they hang on, and the overlapping shells at each joint are ignored as MoveIt ignores adjacent
  links.

A held object can be *attached*: its geoms then move rigidly with the last link, belong to the arm
and are tested against the environment.

A start that already touches the environment (a part knocked against a link) can be *tolerated*
(:meth:`CollisionChecker.tolerating`): those arm-environment pairs count only deeper than a given
depth, as MoveIt's start-state fix lets a plan leave a start in contact.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import mujoco
import numpy as np

from stablegrasp.world.cell import ARM_JOINTS as UR5E_JOINTS  # chain order; an attach prefix matches by suffix

_ARM_BITS = 1  # contype/conaffinity bit of arm geoms
_ENV_BITS = 2  # contype bit of environment geoms: they collide with the arm, never with each other


def find_joints(model: mujoco.MjModel, names: Sequence[str] = UR5E_JOINTS) -> np.ndarray:
    """Ids of the joints whose names equal or end with ``/name`` (or ``name``), in the given order."""
    ids = []
    all_names = [model.joint(j).name for j in range(model.njnt)]
    for name in names:
        matches = [j for j, full in enumerate(all_names) if full == name or full.endswith(name)]
        if len(matches) != 1:
            raise ValueError(f"expected one joint named like {name!r} in the model, found {len(matches)}")
        ids.append(matches[0])
    return np.array(ids)


class CollisionChecker:
    """Collision test of arm configurations against a frozen copy of the scene.

    ``model``/``data``: the cell's live model and data (not modified). ``arm_joints``: the planned
    hinge joints in chain order. ``padding``: clearance in metres below which the arm counts as
    touching.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        arm_joints: Sequence[str] = UR5E_JOINTS,
        padding: float = 0.0,
    ) -> None:
        self.model = copy.deepcopy(model)
        self.data = mujoco.MjData(self.model)
        joints = find_joints(self.model, arm_joints)
        self.qpos_adr = self.model.jnt_qposadr[joints]
        limited = self.model.jnt_limited[joints].astype(bool)
        ranges = self.model.jnt_range[joints]
        self.lower = np.where(limited, ranges[:, 0], -2 * np.pi)
        self.upper = np.where(limited, ranges[:, 1], 2 * np.pi)
        self.padding = float(padding)
        self.body_link = self._body_links(self.model.jnt_bodyid[joints])
        self._attached: dict[int, np.ndarray] = {}  # geom id -> its pose in the last link's frame
        self._last_link_body = int(self.model.jnt_bodyid[joints[-1]])
        self._always: set[tuple[int, int]] = set()
        self._tolerated: set[tuple[int, int]] = set()  # geom pairs, smaller id first
        self._tolerated_depth = 0.0  # metres of penetration the tolerated pairs may reach
        self._set_collision_bits()
        self.sync(data)
        self._always = self._always_in_contact(samples=200)
        self._update_counts()
        self.sync(data)

    def _body_links(self, joint_bodies: np.ndarray) -> np.ndarray:
        """Per body: index of the last arm joint that moves it, or -1 for the environment."""
        m = self.model
        link = np.full(m.nbody, -1)
        for b in range(1, m.nbody):  # parents come before children in MuJoCo's body order
            own = np.nonzero(joint_bodies == b)[0]
            link[b] = own.max() if len(own) else link[m.body_parentid[b]]
        return link

    def _set_collision_bits(self) -> None:
        m = self.model
        collides = (m.geom_contype | m.geom_conaffinity) != 0
        arm = self.body_link[m.geom_bodyid] >= 0
        m.geom_contype[:] = np.where(collides, np.where(arm, _ARM_BITS, _ENV_BITS), 0)
        m.geom_conaffinity[:] = np.where(collides, _ARM_BITS, 0)
        m.geom_margin[:] = np.where(arm & collides, self.padding, 0.0)
        m.geom_gap[:] = 0.0
        self._geom_link = self.body_link[m.geom_bodyid].copy()
        self._update_counts()

    def _update_counts(self) -> None:
        """The (ngeom, ngeom) table of which contact pairs count, from the links of the geoms."""
        a, b = np.meshgrid(self._geom_link, self._geom_link, indexing="ij")
        same_or_adjacent = (a >= 0) & (b >= 0) & (np.abs(a - b) <= 1)
        self._counts = (np.maximum(a, b) >= 0) & ~same_or_adjacent
        for g1, g2 in self._always:
            self._counts[g1, g2] = self._counts[g2, g1] = False

    def _always_in_contact(self, samples: int) -> set[tuple[int, int]]:
        rng = np.random.default_rng(0)
        always: set[tuple[int, int]] | None = None
        for _ in range(samples):
            self._collide(rng.uniform(self.lower, self.upper))
            pairs = {(a, b) for a, b, _ in self._counted()}
            always = pairs if always is None else always & pairs
            if not always:
                break
        return always or set()

    def sync(self, data: mujoco.MjData) -> None:
        """Take the scene's current state (object poses, finger opening) from the live data."""
        self.data.qpos[:] = data.qpos
        self.data.mocap_pos[:] = data.mocap_pos
        self.data.mocap_quat[:] = data.mocap_quat

    def attach(self, body: int, data: mujoco.MjData) -> None:
        """Let a held body's geoms move rigidly with the last arm link, as part of the arm, keeping
        the relative pose they have in the live ``data`` now."""
        m, d = self.model, self.data
        self.sync(data)
        mujoco.mj_kinematics(m, d)
        link_T_world = np.linalg.inv(_pose(d.xpos[self._last_link_body], d.xmat[self._last_link_body]))
        for g in np.nonzero(m.geom_bodyid == body)[0]:
            if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue
            self._attached[int(g)] = link_T_world @ _pose(d.geom_xpos[g], d.geom_xmat[g])
            m.geom_contype[g], m.geom_conaffinity[g] = _ARM_BITS, _ARM_BITS
            m.geom_margin[g] = self.padding
            self._geom_link[g] = len(self.qpos_adr) - 1
        self._update_counts()

    def detach_all(self) -> None:
        m = self.model
        for g in self._attached:
            m.geom_contype[g], m.geom_conaffinity[g], m.geom_margin[g] = _ENV_BITS, _ARM_BITS, 0.0
            self._geom_link[g] = -1
        self._attached.clear()
        self._update_counts()

    def _collide(self, q: np.ndarray) -> None:
        m, d = self.model, self.data
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        if self._attached:
            last = _pose(d.xpos[self._last_link_body], d.xmat[self._last_link_body])
            for g, link_T_geom in self._attached.items():
                pose = last @ link_T_geom
                d.geom_xpos[g] = pose[:3, 3]
                d.geom_xmat[g] = pose[:3, :3].reshape(-1)
        mujoco.mj_collision(m, d)

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str, float]]:
        """The counted contacts at joints ``q``: (geom or body name, other, distance in metres)."""
        self._collide(np.asarray(q, dtype=float))
        pairs = []
        for g1, g2, dist in self._counted():
            pairs.append((_geom_label(self.model, g1), _geom_label(self.model, g2), float(dist)))
        return pairs

    def _counted(self) -> list[tuple[int, int, float]]:
        d = self.data
        if d.ncon == 0:
            return []
        geoms = d.contact.geom[: d.ncon]
        counted = self._counts[geoms[:, 0], geoms[:, 1]]
        dist = d.contact.dist[: d.ncon]
        return [
            (int(a), int(b), float(c))
            for (a, b), c in zip(geoms[counted], dist[counted])
            if c < -self._tolerated_depth or (min(a, b), max(a, b)) not in self._tolerated
        ]

    def touching_environment(self, q: np.ndarray, depth: float) -> set[tuple[int, int]] | None:
        """The arm-environment geom pairs in contact at joints ``q``, when every counted contact there
        is such a pair no deeper than ``depth`` metres; None when any is deeper, or is the arm
        touching itself, or ``q`` is outside the joint limits."""
        q = np.asarray(q, dtype=float)
        if not self.in_bounds(q):
            return None
        self._collide(q)
        pairs = set()
        for a, b, dist in self._counted():
            if dist < -depth or (self._geom_link[a] >= 0) == (self._geom_link[b] >= 0):
                return None
            pairs.add((min(a, b), max(a, b)))
        return pairs

    @contextmanager
    def tolerating(self, pairs: set[tuple[int, int]], depth: float) -> Iterator[None]:
        """Within the block, contacts of these geom pairs count only deeper than ``depth`` metres."""
        self._tolerated, self._tolerated_depth = set(pairs), float(depth)
        try:
            yield
        finally:
            self._tolerated, self._tolerated_depth = set(), 0.0

    def in_bounds(self, q: np.ndarray) -> bool:
        return bool(((q >= self.lower) & (q <= self.upper)).all())

    def is_valid(self, q: np.ndarray) -> bool:
        """True when ``q`` (radians) is inside the joint limits and no counted contact exists."""
        q = np.asarray(q, dtype=float)
        if not self.in_bounds(q):
            return False
        self._collide(q)
        d = self.data
        if d.ncon == 0:
            return True
        geoms = d.contact.geom[: d.ncon]
        if not self._counts[geoms[:, 0], geoms[:, 1]].any():
            return True
        return bool(self._tolerated) and not self._counted()

    def segment_valid(self, q0: np.ndarray, q1: np.ndarray, max_step: float) -> bool:
        """Every configuration on the straight joint-space segment, at most ``max_step`` rad apart in
        the L1 norm (the sum over joints). A point r metres from every axis it turns about then moves
        at most r * max_step between two checks, however many joints move at once; with the largest
        joint step alone (L-infinity) six joints moving together could carry it several times as far."""
        q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
        n = max(1, int(np.ceil(np.sum(np.abs(q1 - q0)) / max_step)))
        return all(self.is_valid(q0 + (q1 - q0) * (i / n)) for i in range(n + 1))

    def path_valid(self, path: np.ndarray, max_step: float) -> bool:
        """Every segment of a (K, dof) joint path, checked at ``max_step`` rad (L1, as segment_valid)."""
        return all(self.segment_valid(a, b, max_step) for a, b in zip(path[:-1], path[1:]))


def _pose(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(mat).reshape(3, 3)
    pose[:3, 3] = pos
    return pose


def _geom_label(model: mujoco.MjModel, g: int) -> str:
    name = model.geom(g).name
    return name or f"{model.body(model.geom_bodyid[g]).name or 'world'}#geom{g}"
