"""Task planning: which target next, and for each target the loop look -> decide -> act -> check.

The planner only talks to a :class:`Workcell` (sim or real) and to the :class:`~stablegrasp.policy.agent.Agent`;
it never reads ground truth. Per target, within the set's action budget:

1. move the wrist camera above the target's centre (motion planner) and capture a heightmap;
   if the heightmap shows nothing where perception put the target, look again (side camera) and
   re-centre, at most ``MAX_RELOOKS`` times, without spending an action;
2. the agent decides push or grasp (entropy gate) and where (Q maps, action prior), passing over
   actions the cell says it would refuse (:func:`~stablegrasp.policy.selection.best_accepted`) and
   never repeating an action that was refused or changed nothing in this same state
   (:class:`~stablegrasp.policy.repeat.RepeatGuard`);
3. execute the primitive at the pose :func:`~stablegrasp.geometry.action.action_pose` gives;
4. look again: after a grasp that holds something, the held object is placed in the drop zone and
   the target counts as grasped when the grasp was on the target's region of the heightmap and the
   target is gone from the work surface: the side camera no longer sees it, and the wrist camera,
   looking again, no longer sees its core where it stood (a core it saw empty before the grasp
   shows nothing leave, so a grasp beside a lost target's last place never counts); otherwise the target's new centre comes
   from the side camera (tracked ids; after a push, the one object in its path is looked for ahead
   of it, :class:`~stablegrasp.perception.tracking.Stroke`). A target the side camera no longer sees is
   looked for at its last place,
   and the attempt ends when the heightmap shows nothing there either. A class target
   (``run(target_class=CLASS)``) asks for any object of the class: a grasp that holds something counts
   when perception's counts from the look before it to the look after say it took one of the class
   (:func:`took_one_of`, each object counted under its track's vote,
   :class:`~stablegrasp.perception.tracking.Tracker`; where they cannot tell, when it took the one
   pursued, as above), and where
   perception loses the one pursued, the object of its class
   nearest its last place stands in (a push in a pile of teeth leaves no way to tell which tooth was
   the one chosen; any molar will do).
   The heightmap box follows the target only when it moved more than ``RECENTRE_M``: perception's
   centre wobbles by a millimetre or two, and a box that stays put lets "nothing changed" be read
   off two heightmaps.

Default order of targets: for bin picking the highest detection first (its height read off one
wrist capture over each candidate), otherwise the detection nearest to the work-surface centre.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import cv2
import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.errors import NothingFeasible
from stablegrasp.geometry.action import action_pose
from stablegrasp.geometry.feasibility import action_mask
from stablegrasp.geometry.heightmap import HeightmapGrid, SurfaceBounds
from stablegrasp.perception.detect import Detection
from stablegrasp.perception.tracking import Stroke, Tracker
from stablegrasp.policy.agent import Action, Agent
from stablegrasp.policy.repeat import RepeatGuard
from stablegrasp.policy.selection import OCCUPIED_M, Decision, occupied_cells
from stablegrasp.primitive import Primitive
from stablegrasp.world.primitives import PrimitiveResult

MAX_RELOOKS = 2
RECENTRE_M = 0.01
ON_TARGET_GAP_PX = 2
CENTRE_WINDOW_M = 0.02  # half-side of the window around the target centre that must show it
CORE_M = 0.005  # half-side of the target's core, where a grasp of the target leaves no cell as it was
SAME_HEIGHT_M = OCCUPIED_M  # a core cell within this of its height before is still the target's: a removed
# object's occupied cells fall by more
STILL_THERE_FRACTION = 0.5


@dataclass(frozen=True)
class GraspResult(PrimitiveResult):
    """A workcell's grasp, as a real cell can report it too (no ground truth)."""

    holding: bool = False  # the gripper reports an object between its fingers after the lift


class Workcell(Protocol):
    """What the task planner needs of a cell, simulated or real."""

    @property
    def surface_z(self) -> float: ...

    @property
    def surface_bounds(self) -> SurfaceBounds | None:
        """The work surface's extent where fixtures bound it (a bin)."""

    def look(self) -> list[Detection]:
        """Objects on the work surface seen by the side camera now."""

    def move_camera_above(self, xy: tuple[float, float]) -> str | None:
        """Plan and move so the wrist camera looks down on xy; the reason when it cannot."""

    def capture(self, xy: tuple[float, float]) -> np.ndarray:
        """The heightmap (N, N) metres centred on xy, from the wrist camera where it is."""

    def grasp(self, x: float, y: float, z: float, yaw: float) -> GraspResult: ...

    def push(self, x: float, y: float, z: float, yaw: float) -> PrimitiveResult: ...

    def check(self, primitive: Primitive, x: float, y: float, z: float, yaw: float) -> str | None:
        """Why the cell would refuse this grasp or push from where the arm is now, or None; nothing moves."""

    def place_held(self) -> None:
        """Put the object in the gripper into the drop zone."""


@dataclass
class StepRecord:
    step: int
    primitive: str
    rotation: int
    pixel: tuple[int, int]
    pose: tuple[float, float, float, float]  # x, y, z (m), yaw (rad)
    entropy: float
    threshold: float
    q_value: float
    executed: bool
    refused: str | None
    holding: bool = False
    missed: bool = False  # a grasp whose fingers closed on nothing


@dataclass
class TargetReport:
    target_id: int
    class_name: str
    center_xy: tuple[float, float]  # where perception put the target when it was chosen, world metres
    success: bool = False
    actions: int = 0
    pushes: int = 0
    grasps: int = 0
    placed_neighbours: int = 0
    ended: str = ""
    steps: list[StepRecord] = field(default_factory=list)


def took_one_of(before: Sequence[Detection], after: Sequence[Detection], class_name: str) -> bool | None:
    """What perception's counts at two looks say of whether what was taken between them is a
    ``class_name``: True where its count fell by more than any other class's, None where it fell and
    another class's fell as far (a tie tells nothing), False otherwise. Counts are noisy (a tooth
    renamed or merged, a block seen on another face, moves one between classes), so the class taken
    is the one that fell most."""
    fell = Counter(d.class_name for d in before)
    fell.subtract(Counter(d.class_name for d in after))
    mine = fell[class_name]
    others = max((n for c, n in fell.items() if c != class_name), default=0)
    if mine <= 0 or others > mine:
        return False
    return True if mine > others else None


def push_stroke(primitive: str, pose: Sequence[float], executed: bool, length_m: float) -> Stroke | None:
    """The finger stroke of a step (``StepRecord``'s primitive name, pose x, y, z metres and yaw radians,
    whether it ran) for the tracker: an executed push's, of ``length_m``; None for any other step."""
    if primitive != Primitive.PUSH.name.lower() or not executed:
        return None
    return Stroke((pose[0], pose[1]), pose[3], length_m)


def _tracked(detections: Sequence[Detection], pursued: int) -> Detection | None:
    """The detection of object ``pursued``, or None."""
    return next((d for d in detections if d.id == pursued), None)


def _nearest_of(detections: Sequence[Detection], class_name: str | None, xy: tuple[float, float]) -> Detection | None:
    """The detection of ``class_name`` nearest ``xy``; None where there is none, or no class."""
    of_class = [d for d in detections if class_name is not None and d.class_name == class_name]
    return min(of_class, key=lambda d: np.hypot(d.center_xy[0] - xy[0], d.center_xy[1] - xy[1]), default=None)


def nearest_first(detections: Sequence[Detection]) -> list[Detection]:
    """Detections by their distance from the work surface's centre (the world origin), nearest first."""
    return sorted(detections, key=lambda d: float(np.hypot(*d.center_xy)))


# Called with (step, heightmap, grid, action, pose) after each decision, before it is executed.
DecisionHook = Callable[[int, np.ndarray, HeightmapGrid, Action, tuple[float, float, float, float]], None]


class TaskPlanner:
    def __init__(
        self,
        cell: Workcell,
        agent: Agent,
        cfg: ObjectSetConfig,
        *,
        on_decision: DecisionHook | None = None,
        log: Callable[[str], None] = print,
    ) -> None:
        self.cell, self.agent, self.cfg = cell, agent, cfg
        self.on_decision = on_decision
        self.log = log
        self.tracker = Tracker.for_push(cfg.primitive.push_length_m)
        self.seen: list[Detection] = []  # the last look's detections
        self.steps = 0  # actions over all targets

    def look(self, taken: bool = False, pushed: Stroke | None = None) -> list[Detection]:
        """What the side camera sees now, tracked (kept as ``seen``); ``taken``: a grasp took an object
        away since the last look; ``pushed``: the push made since."""
        self.seen = self.tracker.update(self.cell.look(), taken, pushed)
        return self.seen

    def order(self, detections: Sequence[Detection], target_class: str | None = None,
              target_id: int | None = None) -> list[Detection]:
        """Targets in the order to pursue: the objects of the class named, or the object of the
        perception id named, else the default order."""
        if target_class is not None or target_id is not None:
            return nearest_first([d for d in detections if d.class_name == target_class or d.id == target_id])
        if self.cfg.surface == "bin":
            return sorted(detections, key=self._height_at, reverse=True)
        return nearest_first(detections)

    def _height_at(self, d: Detection) -> float:
        if self.cell.move_camera_above(d.center_xy) is not None:
            return -np.inf
        return float(self._centre(self.cell.capture(d.center_xy)).max())

    def run(self, target_class: str | None = None, max_targets: int = 1, *,
            target_id: int | None = None) -> list[TargetReport]:
        """Pursue up to ``max_targets`` targets one after another: any object of ``target_class``, or
        perception's object ``target_id``, or (neither given) the planner's own choice."""
        detections = self.look()
        self.log(f"perception: {len(detections)} objects: " + ", ".join(
            f"#{d.id} {d.class_name} ({d.center_xy[0]:+.3f}, {d.center_xy[1]:+.3f})" for d in detections))
        queue = self.order(detections, target_class, target_id)
        if not queue:
            wanted = f"#{target_id}" if target_id is not None else "object"
            self.log(f"no {wanted if target_class is None else repr(target_class)} to grasp")
            return []
        reports = []
        for _ in range(max_targets):
            if not queue:
                break
            reports.append(self.pursue(queue[0], any_of_class=target_class is not None))
            queue = self.order(self.look(), target_class, target_id)
        return reports

    def pursue(self, target: Detection, any_of_class: bool = False) -> TargetReport:
        """Grasp ``target`` and place it in the drop zone; ``any_of_class``: the user asked for a class,
        so where perception loses the target, the object of its class nearest its last place stands in."""
        report = TargetReport(target.id, target.class_name, target.center_xy)
        xy, pursued = target.center_xy, target.id
        stand_in = target.class_name if any_of_class else None
        self.log(f"target #{target.id} {target.class_name} at ({xy[0]:+.3f}, {xy[1]:+.3f})")
        relooks = 0
        guard = RepeatGuard(self.cfg.reward)
        while report.actions < self.cfg.action_budget:
            if (reason := self.cell.move_camera_above(xy)) is not None:
                report.ended = f"cannot view the target: {reason}"
                break
            heightmap = self.cell.capture(xy)
            excluded = guard.skip(xy, heightmap)
            if not self._shows_target(heightmap):
                relooks += 1
                detections = self.look()
                seen = _tracked(detections, pursued) or _nearest_of(detections, stand_in, xy)
                if relooks > MAX_RELOOKS or seen is None:
                    report.ended = "perception and heightmap disagree about the target"
                    break
                pursued, xy = seen.id, seen.center_xy
                self.log(f"  the heightmap shows nothing at the target: looked again, now at {xy}")
                continue
            relooks = 0
            grid = HeightmapGrid(self.cfg.heightmap, xy)
            before = self.seen
            try:
                record, decision = self._act(heightmap, grid, report, excluded, guard.primitive())
            except NothingFeasible as e:  # a target in a bin corner: this attempt is over, not the task
                report.ended = f"out of the cell's reach: {e}"
                break
            guard.tried(xy, heightmap, decision, refused=record.refused is not None, missed=record.missed)
            if record.holding:
                self.cell.place_held()
            stroke = push_stroke(record.primitive, record.pose, record.executed, self.cfg.primitive.push_length_m)
            detections = self.look(taken=record.holding, pushed=stroke)
            seen = _tracked(detections, pursued)
            if record.holding:
                # Any object of a class target's class will do, and perception's counts say whether the
                # grasp took one; where they cannot tell, and for one object, whether it took this one.
                took = took_one_of(before, detections, stand_in) if stand_in is not None else None
                if took is None:
                    took = self._took_this_one(seen, heightmap, record.pixel, xy)
                if took:
                    report.success = True
                    report.ended = "grasped and placed in the drop zone"
                    self.log(f"  held the target: placed it in the drop zone after {report.actions} actions")
                    break
                report.placed_neighbours += 1
                self.log("  held a neighbour: placed it aside" + (
                    f" (perception's counts do not say a {stand_in} was taken)" if stand_in is not None else ""))
            if seen is None and (seen := _nearest_of(detections, stand_in, xy)) is not None:
                self.log(f"  perception no longer sees #{pursued}: #{seen.id}, the {stand_in} nearest its last "
                         "place, stands in")
            if seen is None:
                # Perception misses objects (a tooth under others, a renamed class): look at the
                # target's last place; the heightmap check above ends the attempt if nothing is there.
                self.log("  perception no longer sees the target: looking at its last place")
                continue
            pursued = seen.id
            if np.hypot(seen.center_xy[0] - xy[0], seen.center_xy[1] - xy[1]) > RECENTRE_M:
                xy = seen.center_xy
        else:
            report.ended = f"action budget of {self.cfg.action_budget} spent"
        self.log(f"target #{target.id}: {'SUCCESS' if report.success else 'failed'} ({report.ended})")
        return report

    def _centre(self, heightmap: np.ndarray, half_side_m: float = CENTRE_WINDOW_M) -> np.ndarray:
        """The cells within ``half_side_m`` of the heightmap's centre, where the target should be."""
        n, half = heightmap.shape[0], max(1, int(half_side_m / self.cfg.heightmap.resolution_m))
        return heightmap[n // 2 - half:n // 2 + half + 1, n // 2 - half:n // 2 + half + 1]

    def _took_this_one(self, seen: Detection | None, heightmap: np.ndarray, pixel: tuple[int, int],
                       xy: tuple[float, float]) -> bool:
        """Whether a grasp at ``pixel`` of ``heightmap`` (centred on ``xy``, captured before it) that
        held something took the pursued object itself: perception lost its track (``seen`` None), the
        grasp was on its region, and the wrist camera no longer sees it at its place."""
        return seen is None and self._on_target(heightmap, *pixel) and self._left_its_place(xy, heightmap)

    def _left_its_place(self, xy: tuple[float, float], before: np.ndarray) -> bool:
        """Whether the wrist camera, looking again at ``xy``, no longer sees the target's core there:
        of the cells within CORE_M of the centre that were occupied before the grasp, at most
        STILL_THERE_FRACTION still stand within SAME_HEIGHT_M of their height. The side camera's "gone"
        alone is not enough: it misses objects (a tooth under others), and a neighbour held while the
        target stays put must not count. A lower object uncovered under the target reads as gone. Where
        the core showed nothing before the grasp (the target had moved off it: a push, or a grasp that
        closed on nothing, left the heightmap on its last place), there is nothing to see leave, and
        a neighbour held from beside that place must not count either."""
        if self.cell.move_camera_above(xy) is not None:
            return True  # nowhere to look from: the side camera's word stands
        core_before = self._centre(before, CORE_M)
        occupied = occupied_cells(core_before)
        if not occupied.any():
            return False
        core_after = np.nan_to_num(self._centre(self.cell.capture(xy), CORE_M), nan=0.0)
        same = np.abs(core_after - np.nan_to_num(core_before, nan=0.0)) < SAME_HEIGHT_M
        return float(same[occupied].mean()) <= STILL_THERE_FRACTION

    def _shows_target(self, heightmap: np.ndarray) -> bool:
        return bool(occupied_cells(self._centre(heightmap)).any())

    def _on_target(self, heightmap: np.ndarray, row: int, col: int) -> bool:
        """Whether a grasp at (row, col) was on the target: on the occupied region (closed over
        ON_TARGET_GAP_PX) that covers the heightmap's centre. Parts that touch the target are one
        region with it, so this rules out only grasps clearly on a neighbour: a held neighbour
        must not count as the target just because perception lost sight of the target."""
        occupied = cv2.dilate(occupied_cells(heightmap).astype(np.uint8), np.ones((2 * ON_TARGET_GAP_PX + 1,) * 2, np.uint8))
        _, labels = cv2.connectedComponents(occupied)
        return int(labels[row, col]) in set(np.unique(self._centre(labels)).tolist()) - {0}

    def _act(self, heightmap: np.ndarray, grid: HeightmapGrid, report: TargetReport,
             excluded: Sequence[Decision], primitive: Primitive | None) -> tuple[StepRecord, Decision]:
        feasible = action_mask(heightmap, grid, self.cell.surface_bounds, self.agent.rotations,
                               self.cfg.primitive.push_length_m)

        def pose_of(d: Decision) -> tuple[float, float, float, float]:
            return action_pose(d.primitive, d.rotation, d.row, d.col, heightmap, grid, self.agent.rotations,
                               self.cell.surface_z, self.cfg.primitive)

        action = self.agent.act(heightmap, primitive=primitive, excluded=excluded, feasible=feasible,
                                check=lambda d: self.cell.check(d.primitive, *pose_of(d)))
        d = action.decision
        pose = pose_of(d)
        if action.refused_ahead:
            self.log(f"  passed over {len(action.refused_ahead)} better actions the cell would refuse "
                     f"(first: {action.refused_ahead[0][1]})")
        name = Primitive(d.primitive).name.lower()
        why = ("the last grasp closed on nothing" if primitive is not None
               else f"entropy {action.entropy:.3f} vs threshold {self.agent.rule.threshold:.3f}")
        self.log(f"  step {self.steps}: {why} -> "
                 f"{name} at ({pose[0]:+.3f}, {pose[1]:+.3f}, {pose[2]:.3f}) m, yaw {np.degrees(pose[3]):.0f} deg")
        if self.on_decision:
            self.on_decision(self.steps, heightmap, grid, action, pose)
        holding = missed = False
        result: PrimitiveResult
        if d.primitive == Primitive.GRASP:
            result = self.cell.grasp(*pose)
            holding = result.holding
            missed = result.executed and not result.object_detected
            report.grasps += 1
        else:
            result = self.cell.push(*pose)
            report.pushes += 1
        executed, refused = result.executed, result.refused
        if refused:
            self.log(f"  refused: {refused}")
        record = StepRecord(self.steps, name, d.rotation, (d.row, d.col), pose, action.entropy,
                            self.agent.rule.threshold, d.q_value, executed, refused, holding, missed)
        report.steps.append(record)
        report.actions += 1
        self.steps += 1
        return record, d
