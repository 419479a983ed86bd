"""Stable object ids from one side image to the next, and matching detections to known positions.

Objects move only when the robot acts on them, so a detection keeps the id of the previous detection
nearest to it (an optimal one-to-one assignment, within ``gate_m``); a new object gets a new id.
Perception sometimes names an object's class differently from one image to the next (a block seen on
another face, a tooth turned over), so a change of class does not break the track; it costs
``CLASS_CHANGE_M`` of distance, so that a detection of the same class wins when there is one. What the
tracker returns names each object by its track's vote: the class perception gave it in most of its
looks since the last match in doubt (another detection less than ``CLASS_CHANGE_M`` farther than the
one matched), the one given first where two tie. A block a push turned onto another face keeps the
name of its earlier looks; in a pile of teeth, where a track can pass to a neighbour, each look's own
name stands.

A push can carry an object farther than the gate (a can rolls on after the finger stops) or leave it
renamed beyond it. When, after that, exactly one known object is gone and exactly one new one
appears, within ``reach_m`` of each other, they are one object: it keeps its id. Not after a grasp
took an object away: the one gone is then the one taken, and the one new was under or behind it.
Where several go and come at once (teeth in a pile) nothing tells them apart, and the new ones get
new ids.

The robot knows where it pushed: before matching, the one known object in the push's path
(:class:`Stroke`) is moved to where the stroke would leave it, just ahead of its end, so that it is
looked for where it went and not where it was (a block pushed 10 cm was otherwise paired with
whatever perception saw nearer its old place). Where several lie in the path, nothing is moved: a
stroke through a heap (teeth) leaves its objects anywhere from short of its end to beyond it, and
one predicted place for all of them paired them by chance (development scenes, README "0.8.18").
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from stablegrasp.perception.detect import Detection

CLASS_CHANGE_M = 0.03
PATH_HALF_WIDTH_M = 0.035  # a pushed object's half-size (a 50 mm block) plus half the 2F-85's 22 mm finger
AHEAD_M = 0.02  # a pushed object's centre ends about its half-size ahead of the finger's end


@dataclass(frozen=True)
class Stroke:
    """A push's finger stroke on the work surface: ``length_m`` from ``start_xy`` (world metres) along
    ``yaw`` (radians from world +x)."""

    start_xy: tuple[float, float]
    yaw: float
    length_m: float

    def carried(self, xy: np.ndarray) -> np.ndarray:
        """Where the stroke leaves objects centred at ``xy`` (N, 2) world metres: the one in its path
        (within PATH_HALF_WIDTH_M of its line, from its start to AHEAD_M beyond its end) ends AHEAD_M
        beyond the end; the others stay, and so do all where several are in the path."""
        along_xy = np.array([np.cos(self.yaw), np.sin(self.yaw)])
        offset = np.asarray(xy, float).reshape(-1, 2) - np.asarray(self.start_xy)
        along, across = offset @ along_xy, offset @ np.array([-along_xy[1], along_xy[0]])
        end = self.length_m + AHEAD_M
        in_path = (np.abs(across) < PATH_HALF_WIDTH_M) & (along >= 0.0) & (along < end)
        if in_path.sum() != 1:
            return np.asarray(xy, float).reshape(-1, 2)
        return np.where(in_path[:, None], offset + (end - along)[:, None] * along_xy, offset) + self.start_xy


def match(a_xy: np.ndarray, b_xy: np.ndarray, gate_m: float, extra: np.ndarray | None = None) -> list[tuple[int, int]]:
    """Optimal one-to-one pairs (i, j) of points a_xy (N, 2) and b_xy (M, 2) nearer than ``gate_m``;
    ``extra`` (N, M) metres is added to the distances (a pair's cost beyond its distance)."""
    if len(a_xy) == 0 or len(b_xy) == 0:
        return []
    distance = np.linalg.norm(np.asarray(a_xy)[:, None, :] - np.asarray(b_xy)[None, :, :], axis=-1)
    if extra is not None:
        distance = distance + extra
    rows, cols = linear_sum_assignment(distance)
    return [(int(i), int(j)) for i, j in zip(rows, cols) if distance[i, j] < gate_m]


class Tracker:
    """Gives each object the same id in every image; ``gate_m``: how far an object may move unseen;
    ``reach_m``: how far the one object gone and the one new may lie apart to be one object
    (``gate_m`` by default)."""

    def __init__(self, gate_m: float = 0.05, reach_m: float | None = None) -> None:
        self.gate_m = gate_m
        self.reach_m = gate_m if reach_m is None else reach_m
        self._known: list[Detection] = []  # the last image's detections with their ids, as perception named them
        self._looks: dict[int, Counter[str]] = {}  # per id, since its last doubtful match: how often
        # perception gave each class, first given first
        self._next_id = 0

    @classmethod
    def for_push(cls, stroke_m: float) -> Tracker:
        """The task planner's tracker for a push stroke of ``stroke_m``: a push may carry an object a
        whole stroke away between two looks, and one object rolling or sliding on after the stroke (a
        can pushed 13 cm by a 10 cm stroke) another stroke beyond."""
        return cls(gate_m=stroke_m + 0.03, reach_m=2 * stroke_m + 0.03)

    def update(self, detections: Sequence[Detection], taken: bool = False,
               pushed: Stroke | None = None) -> list[Detection]:
        """The detections of a new image with the ids of the objects they continue, each named by its
        track's vote; ``taken``: an object was taken off the work surface since the last image;
        ``pushed``: the push made since."""
        old = self._known
        old_xy = np.array([d.center_xy for d in old]).reshape(-1, 2)
        if pushed is not None:
            old_xy = pushed.carried(old_xy)
        new_xy = np.array([d.center_xy for d in detections]).reshape(-1, 2)
        pairs = match(old_xy, new_xy, self.gate_m, self.pair_cost(old, detections))
        gone = sorted(set(range(len(old))) - {i for i, _ in pairs})
        new = sorted(set(range(len(detections))) - {j for _, j in pairs})
        if not taken and len(gone) == 1 and len(new) == 1 and np.hypot(
                *np.subtract(old_xy[gone[0]], new_xy[new[0]])) < self.reach_m:
            pairs.append((gone[0], new[0]))
        ids = {j: old[i].id for i, j in pairs}
        doubtful = {j for i, j in pairs if not self._clear(old_xy[i], new_xy, j)}
        tracked = []
        for k, d in enumerate(detections):
            if k not in ids:
                ids[k] = self._next_id
                self._next_id += 1
            tracked.append(replace(d, id=ids[k]))
            looks = Counter() if k in doubtful else self._looks.get(ids[k], Counter())
            looks[d.class_name] += 1
            self._looks[ids[k]] = looks
        self._known = tracked
        self._next_id = max([self._next_id, *(d.id + 1 for d in tracked)])
        return [replace(d, class_name=self.voted_class(d.id)) for d in tracked]

    @staticmethod
    def _clear(was_xy: np.ndarray, xy: np.ndarray, given: int) -> bool:
        """Whether the detection ``given`` of ``xy`` (M, 2) continues the object last at ``was_xy`` beyond
        doubt: every other detection lies at least CLASS_CHANGE_M farther from it, so that no class
        perception gave could have decided the match."""
        distance = np.linalg.norm(xy - was_xy, axis=1)
        return bool(np.all(np.delete(distance, given) >= distance[given] + CLASS_CHANGE_M))

    def voted_class(self, object_id: int) -> str:
        """The class perception gave object ``object_id`` in most of its looks since its last doubtful
        match; of a tie, the first given."""
        looks = self._looks[object_id]
        return max(looks, key=looks.__getitem__)  # max keeps the first of equals, in the order first given

    def pair_cost(self, old: Sequence[Detection], new: Sequence[Detection]) -> np.ndarray:
        """What pairing each known object with each new detection costs beyond their distance,
        (len(old), len(new)) metres: CLASS_CHANGE_M where the class changed."""
        changed = np.array([[a.class_name != b.class_name for b in new] for a in old], float)
        return CLASS_CHANGE_M * changed.reshape(len(old), len(new))
