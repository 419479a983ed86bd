"""A Gymnasium environment over the simulated cell: one target, a budget of push and grasp primitives.

Observation: ``{"heightmap": (N, N) float32}``, metres above the work surface, centred on the
target's current (x, y) (:mod:`stablegrasp.geometry.heightmap`); N = ``cfg.heightmap.pixels``.
With ``centre_error_m`` (training), centred that far off it instead, as perception's estimate of the
target's centre is on the real pipeline: an offset drawn once per episode (each axis normal with that
standard deviation, cut at three), which follows the target as it moves.

Action: ``(primitive, k, row, col)`` with primitive 0 = grasp, 1 = push (:class:`stablegrasp.primitive.Primitive`),
k the rotation index of ``cfg.learning.rotations`` and (row, col) a heightmap cell of the grid the
observation was made on. It becomes a world pose through :func:`stablegrasp.geometry.action.action_pose`,
the mapping the real cell uses too.

After the primitive the cell re-captures around the target's new position; the reward function
(pluggable, :mod:`stablegrasp.learning.rewards`) sees both heightmaps and the ground truth. An object
held by a grasp is removed from the scene; a held target ends the episode (``terminated``, success);
a target that left the work cell, lies where the wrist camera cannot be brought above it, or whose
centre lies outside the work surface (pushed out of a bin), ends it too (failure).
``cfg.action_budget`` actions truncate it.
A refused primitive changes nothing but still costs an action; :meth:`GraspEnv.check` asks the cell
first without spending one. With ``primitive.grasp_on_target`` (off by default) :meth:`GraspEnv.action_mask`
keeps the grasps to the cells where the target is the top surface, from the simulator's instance
segmentation of the wrist image: the target mask Xu et al. give their policy, which the paper's
method goes without (docs/design.md).

``info`` holds the ground truth: target_id, held_id, target_held, drift_mm, rotation_deg,
entropy_before, entropy_after, refused (reason or None), executed, primitive, pose (x, y, z, yaw),
actions (used so far), success, lost (why the target can no longer be observed, or None), seconds
(wall time of the primitive and of the re-capture), and for a
grasp ``grasp_outcome`` (:func:`grasp_outcome`; None for a push).
"""

from __future__ import annotations

import time
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import UserError
from stablegrasp.geometry.action import action_pose
from stablegrasp.geometry.entropy import heightmap_entropy
from stablegrasp.geometry.feasibility import action_mask
from stablegrasp.geometry.heightmap import HeightmapGrid, heightmap_from_depth
from stablegrasp.primitive import Outcome, Primitive, RewardFn
from stablegrasp.world.objects.model import Scene

PHASES = ("alone", "clutter")

# A depth noise model: (depth image (H, W) metres, rng) -> noisy depth image.
DepthNoise = Callable[[np.ndarray, np.random.Generator], np.ndarray]
SceneFactory = Callable[[ObjectSetConfig, int, str], Scene]


def named_depth_noise(name: str | None) -> DepthNoise | None:
    """The depth noise model of :mod:`stablegrasp.world.depth_noise` by name (l515, d435), or None;
    a ValueError for another name, now rather than at the first capture."""
    if name is None:
        return None
    from stablegrasp.world.depth_noise import MODELS, apply_depth_noise  # OpenCV: only when noise is asked for

    if name not in MODELS:
        raise ValueError(f"unknown depth_noise {name!r}; choose one of {', '.join(MODELS)} or None")
    return lambda depth, rng: apply_depth_noise(depth, rng, name)


GRASP_OUTCOMES = ("held_target", "held_neighbour", "closed_on_nothing", "dropped", "refused")


def grasp_outcome(executed: bool, held_id: int | None, target_id: int, detected: bool | None) -> str:
    """What a grasp came to: refused before moving; held the target or a neighbour after the lift;
    closed on nothing (the fingers met nothing); or dropped (they stopped on something that did not
    stay between them through the lift and hold). ``detected`` None (a cell that cannot tell) counts
    an empty grasp as closed on nothing."""
    if not executed:
        return "refused"
    if held_id is not None:
        return "held_target" if held_id == target_id else "held_neighbour"
    return "dropped" if detected else "closed_on_nothing"


def refusal_kind(reason: str) -> str:
    """A refusal reason without its coordinates, so that like refusals count together."""
    return reason.split("(")[0].split("[")[0].strip()


class GraspEnv(gym.Env):
    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        cfg: ObjectSetConfig,
        *,
        reward: RewardFn,
        phase: str = "clutter",
        depth_noise: DepthNoise | None = None,
        centre_error_m: float = 0.0,
        sim: Any = None,
        scenes: SceneFactory | None = None,
    ) -> None:
        """``sim``: a cell with SimCell's API (tests pass a fake), by default a new SimCell;
        ``scenes``: ``(cfg, seed, phase) -> Scene``, by default :func:`stablegrasp.world.scenes.make_scene`.
        With both defaults, seeded resets go through the scene cache (:mod:`stablegrasp.world.scene_cache`,
        unless ``$STABLEGRASP_SCENE_CACHE`` is ``off``), whose entries know only that cell and factory."""
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, not {phase!r}")
        self.cfg = cfg
        self.reward_fn = reward
        self.phase = phase
        self.depth_noise = depth_noise
        self.centre_error_m = centre_error_m
        self._centre_offset = np.zeros(2)
        self.scene_cache = None
        if sim is None and scenes is None:
            from stablegrasp.world.scene_cache import SceneCache

            self.scene_cache = SceneCache.from_environment()
        if sim is None:
            from stablegrasp.world.sim import SimCell

            sim = SimCell(cfg)
        self.sim = sim
        if scenes is None:
            from stablegrasp.world.scenes import make_scene

            scenes = make_scene
        self.scenes = scenes
        n, r = cfg.heightmap.pixels, cfg.learning.rotations
        self.observation_space: gym.spaces.Dict = gym.spaces.Dict(
            {"heightmap": gym.spaces.Box(0.0, np.inf, shape=(n, n), dtype=np.float32)}
        )
        self.action_space = gym.spaces.MultiDiscrete([2, r, n, n])
        self._noise_rng = np.random.default_rng(0)
        self._heightmap = np.zeros((n, n), np.float32)
        self._grid = HeightmapGrid(cfg.heightmap, (0.0, 0.0))
        self._target_cells: np.ndarray | None = None  # (N, N) bool with primitive.grasp_on_target, else None
        self._actions = 0
        self.target_id = -1
        self.scene: Scene | None = None

    # -- observation ---------------------------------------------------------------------------------

    def _target_xy(self) -> tuple[float, float] | None:
        if all(o.id != self.target_id for o in self.sim.objects()):
            return None
        x, y = self.sim.object_xy(self.target_id)
        return float(x), float(y)

    def _view_centre(self, target_xy: tuple[float, float]) -> tuple[float, float]:
        """Where the observation is centred for a target at ``target_xy``: there, or off it by the
        episode's centre error."""
        return float(target_xy[0] + self._centre_offset[0]), float(target_xy[1] + self._centre_offset[1])

    def _capture(self, center_xy: tuple[float, float], target_present: bool = True) -> tuple[np.ndarray, HeightmapGrid]:
        """The heightmap centred at ``center_xy`` and its grid; with ``primitive.grasp_on_target``
        the target's top cells in it too (``self._target_cells``; None when the target is gone)."""
        grid = HeightmapGrid(self.cfg.heightmap, center_xy)
        if self.cfg.primitive.grasp_on_target:
            heightmap, depth, world_T_camera, self._target_cells = self.sim.capture_object_cells(
                center_xy, self.target_id if target_present else None)
        else:
            heightmap, depth, world_T_camera = self.sim.capture_heightmap(center_xy)
        if self.depth_noise is not None:
            from stablegrasp.world.cell import wrist_intrinsics

            noisy = self.depth_noise(np.asarray(depth), self._noise_rng)
            heightmap = heightmap_from_depth(noisy, wrist_intrinsics(self.cfg), world_T_camera, grid,
                                             self.sim.surface_z, self.sim.surface_bounds)
        return np.asarray(heightmap, dtype=np.float32), grid

    def _obs(self) -> dict[str, np.ndarray]:
        return {"heightmap": self._heightmap.copy()}

    @property
    def grid(self) -> HeightmapGrid:
        """The grid of the current observation (its centre is where the target was at capture)."""
        return self._grid

    # -- Gymnasium API -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Build the scene of ``seed`` (or ``options["scene"]``) for ``options["phase"]`` (default: the env's);
        a seeded scene comes from the scene cache when the env has one."""
        super().reset(seed=seed)
        options = options or {}
        phase = options.get("phase", self.phase)
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, not {phase!r}")
        self.phase = phase
        scene = options.get("scene")
        if scene is None and self.scene_cache is not None:
            scene = self.scene_cache.load_scene(self.sim, 0 if seed is None else seed, phase)
        else:
            if scene is None:
                scene = self.scenes(self.cfg, 0 if seed is None else seed, phase)
            self.sim.load_scene(scene)
        self.scene = scene
        self._noise_rng = np.random.default_rng(None if seed is None else seed + 7_919)
        offset = np.random.default_rng(None if seed is None else seed + 15_485_863).standard_normal(2)
        self._centre_offset = self.centre_error_m * np.clip(offset, -3.0, 3.0)
        self.target_id = scene.target_id
        self._actions = 0
        center = self._target_xy()
        if center is None:
            raise RuntimeError(f"scene seed {seed}: the target left the cell while the scene settled")
        self._heightmap, self._grid = self._capture(self._view_centre(center))
        entropy = heightmap_entropy(self._heightmap, self.cfg.entropy)
        return self._obs(), {"target_id": self.target_id, "phase": phase, "entropy": entropy, "seed": seed}

    def action_mask(self) -> np.ndarray | None:
        """(2, R, N, N) mask of the actions on the current observation that the cell's fixtures leave
        room for, on known cells (:func:`stablegrasp.geometry.feasibility.action_mask`); None when all are.
        With ``primitive.grasp_on_target`` only the grasps closing where the target is the top surface
        stay in, where any does: a target covered whole leaves every grasp in, its cover's too."""
        mask = action_mask(self._heightmap, self._grid, self.sim.surface_bounds, self.cfg.learning.rotations,
                           self.cfg.primitive.push_length_m)
        if self._target_cells is None:
            return mask
        mask = np.ones((2, self.cfg.learning.rotations, *self._heightmap.shape), bool) if mask is None else mask
        on_target = mask[Primitive.GRASP] & self._target_cells
        if on_target.any():
            mask[Primitive.GRASP] = on_target
        return mask

    def pose_of(self, primitive: int, k: int, row: int, col: int) -> tuple[float, float, float, float]:
        """World pose (x, y, z, yaw) of an action on the current observation (:mod:`stablegrasp.geometry.action`)."""
        return action_pose(primitive, k, row, col, self._heightmap, self._grid, self.cfg.learning.rotations,
                           self.sim.surface_z, self.cfg.primitive)

    def check(self, action) -> str | None:
        """Why the cell would refuse ``action`` (as :meth:`step` takes it) on the current observation,
        or None; nothing moves and no action is spent. A greedy loop asks before it steps
        (:mod:`stablegrasp.policy.selection`); training does not, so a refusal still costs an action
        there and earns nothing."""
        primitive, k, row, col = (int(v) for v in action)
        return self.sim.check(Primitive(primitive), *self.pose_of(primitive, k, row, col))

    def _execute(self, primitive: int, x: float, y: float, z: float, yaw: float):
        """Run the primitive in the cell: (its result, the held object's id, and for a held target its
        in-hand drift (2,) metres and rotation radians; None where they do not apply)."""
        if primitive != Primitive.GRASP:
            return self.sim.push(x, y, z, yaw), None, None, None
        outcome = self.sim.grasp(x, y, z, yaw)
        if not outcome.executed or outcome.held_id is None:
            return outcome, None, None, None
        held_id = int(outcome.held_id)
        if any(o.id == held_id for o in self.sim.objects()):  # SimCell puts it aside itself
            self.sim.remove_object(held_id)
        if held_id != self.target_id:
            return outcome, held_id, None, None
        return outcome, held_id, np.asarray(outcome.drift_xy_m, dtype=float), float(outcome.rotation_rad)

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        primitive, k, row, col = (int(v) for v in action)
        if not self.action_space.contains(np.array([primitive, k, row, col])):
            raise ValueError(f"action {action} outside {self.action_space}")
        x, y, z, yaw = self.pose_of(primitive, k, row, col)
        started = time.perf_counter()
        before = self._heightmap
        entropy_before = heightmap_entropy(before, self.cfg.entropy)
        outcome, held_id, drift, rotation = self._execute(primitive, x, y, z, yaw)
        self._actions += 1
        target_held = held_id is not None and held_id == self.target_id
        center = self._target_xy()
        captured = time.perf_counter()
        lost = None
        try:
            # The target is gone once held (or lost): the last view stays centred where it was.
            self._heightmap, self._grid = self._capture(self._view_centre(center) if center is not None
                                                        else self._grid.center, target_present=center is not None)
        except UserError as exc:
            # The action knocked the target where the wrist camera cannot look: the episode fails.
            # The view is unknown, so the "after" state repeats the "before" one (no push reward).
            lost = str(exc)
        bounds = self.sim.surface_bounds
        if lost is None and center is not None and bounds is not None and not bounds.contains(*center):
            # Pushed over a bin wall: every action on it would reach into the wall, and the cell
            # refuses each one, so an episode that went on would spend its budget on refusals.
            lost = f"the target left the work surface: its centre at ({center[0]:.3f}, {center[1]:.3f}) m is outside it"
        seconds = {"primitive": captured - started, "capture": time.perf_counter() - captured}
        entropy_after = heightmap_entropy(self._heightmap, self.cfg.entropy)
        name = Primitive(primitive).name.lower()
        reward = float(
            self.reward_fn(
                Outcome(name, bool(outcome.executed), target_held, drift, rotation, before, self._heightmap, entropy_before, entropy_after)
            )
        )
        terminated = target_held or center is None or lost is not None
        truncated = not terminated and self._actions >= self.cfg.action_budget
        refused = getattr(outcome, "refused", None)
        info = {
            "target_id": self.target_id,
            "held_id": held_id,
            "target_held": target_held,
            "drift_mm": None if drift is None else float(np.hypot(*drift) * 1000.0),
            "rotation_deg": None if rotation is None else float(np.degrees(abs(rotation))),
            "entropy_before": entropy_before,
            "entropy_after": entropy_after,
            "refused": (refused or None) if not outcome.executed else None,
            "executed": bool(outcome.executed),
            "primitive": name,
            "pose": (x, y, z, yaw),
            "actions": self._actions,
            "success": target_held,
            "lost": lost,  # why the target can no longer be observed, or None
            "seconds": seconds,  # wall time of the primitive and of the re-capture
            "grasp_outcome": grasp_outcome(bool(outcome.executed), held_id, self.target_id,
                                           getattr(outcome, "object_detected", None)) if primitive == Primitive.GRASP else None,
        }
        return self._obs(), reward, terminated, truncated, info
