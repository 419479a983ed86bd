"""Which primitive, which rotation and which pixel: the entropy gate and the action prior (paper eq. 1, 4, 5).

Ours: push when the heightmap's entropy H exceeds the calibrated threshold (eq. 1), else grasp. A push
is the argmax of the push Q maps. A grasp is

    a = argmax_a  max(Q(s, a), 0) * AP(s, a) + s~,     AP = [s > OCCUPIED_M]       (eq. 4, 5)

over every rotation and pixel, where s is the heightmap (metres above the work surface). The paper's
AP = [s > 0] taken literally counts the bare table: the simulated wrist camera returns it at about
1e-8 m above the surface, and a real camera within its noise (1-2 mm at capture height), so a cell
counts as occupied above OCCUPIED_M = 2 mm (the thinnest part of any set is thicker than that).

Scale (the paper leaves it open): s~ = clip(s, 0, max_height_m) / prior_height_unit_m
(``learning.prior_height_unit_m``). Q values live on the reward scale (a held target earns up to 1).
With the default unit of 1 m (s in metres, the paper's literal eq. 5) the height term adds at most
0.06-0.2 (the set's tallest expected height): it decides where Q is flat -- early in training, or
between equally good grasps -- and so still grasps a pile from the top, but it cannot overrule a
learnt difference in Q. Dividing by max_height_m instead (the first shipped weights) added up to 1
and pulled greedy grasps onto the highest point nearby (the empty grasps of a ycb run lay a median
16 mm off the target's centre); on those weights the metre scale alone moved grasp success from 51%
to 56% of about 60 evaluation grasps (docs/diagnosis.md).

VPG's rule: no gate and no prior; the primitive whose Q map has the larger maximum, at its argmax.
Ablations switch the gate (then the larger maximum of the raw Q maps chooses the primitive) or the
prior (then a grasp is the plain argmax of Q) off one at a time.

Arrays: Q maps are (R, N, N) indexed [rotation k, row, col]; the heightmap is (N, N), NaN where a
cell is unknown. An unknown cell adds no height term and is not occupied; the feasibility mask
(:func:`stablegrasp.geometry.feasibility.action_mask`) keeps every primitive off it.

``excluded``: actions a caller rules out (those that were refused or changed nothing in this very
state, :mod:`stablegrasp.policy.repeat`): each removes its primitive's pixels within
``EXCLUDE_RADIUS_PX`` at every rotation, so the greedy policy moves on to another place instead of
repeating itself until the budget is spent. Every rotation, because the Q maps of neighbouring
rotations peak at the same place: excluding one rotation at a time, a push that touched nothing
(over a part, in the air) was tried again at eight other yaws on the same spot.

``check`` (:func:`best_accepted`): the greedy loops (evaluation, the task planner) ask the cell about
the greedy action before they execute it; an action it would refuse (a push whose stroke leaves the
workspace box, a pose with no IK solution, a path into the table or a bin wall) is passed over,
with its 8 neighbouring pixels at that rotation, for the next best of the same primitive, and costs
no action. 0.6.1's loop spent the action: on suspension 40 of the evaluation's 42 refused actions
fell in the 17 episodes that failed, most of which spent the budget (docs/diagnosis.md). Refusals
come in regions (every push near the best one strokes out of the box, or has no IK solution), so
the search goes far down the ranking. Asked one action at a time, the suspension episodes the
check rescued needed 6 to 3549 questions in one decision; a cap of 32 rescued almost none, and one
of 4096 kept a teeth evaluation running past ten minutes, unfinished (bin-wall collisions are the
slowest to check). Ruling out the refused action's neighbours too covers nine actions a question.
The fixtures' mask (``feasible``) rules out in one array what it can tell from the heightmap's
geometry; the check covers what it cannot (reach, joint limits, the arm's links). Training does not
check: there a refused action earns nothing, and the networks learn from it
(:mod:`stablegrasp.world.env`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from stablegrasp.geometry.fingers import pads_clear
from stablegrasp.method import Method
from stablegrasp.primitive import Primitive

OCCUPIED_M = 0.002  # metres: AP's "s > 0" (see the module docstring)
TARGET_CORE_M = 0.010  # the finger check looks at the occupied cells this near the map's centre (the target's)
EXCLUDE_RADIUS_PX = 1  # an excluded action also rules out its 8 neighbouring pixels
# Actions the cell is asked about for one decision before the best goes ahead unchecked: a bound on
# time, about 0.1 s of workspace-box refusals (0.15 ms each), 4 s of IK refusals (8-9 ms each), 13 s of
# collision refusals (about 26 ms each).
MAX_CHECKS = 512

# Why the cell would refuse a decision made on the current observation, or None (asked, nothing moves).
Check = Callable[["Decision"], str | None]


@dataclass(frozen=True)
class FingerCheck:
    """What the gate's finger check (``entropy.finger_check``, :func:`boxed_in`) needs of the grasp."""

    resolution_m: float  # of a heightmap cell
    rotations: int
    grasp_depth_m: float


@dataclass(frozen=True)
class SelectionRule:
    entropy_gate: bool
    action_prior: bool
    threshold: float  # nats; push when H > threshold (used only with the gate)
    max_height_m: float  # heights are clipped to this for the prior (see the module docstring)
    prior_height_unit_m: float = 1.0  # and then divided by this
    fingers: FingerCheck | None = None  # with the gate: its finger check (gated_primitive), else None

    @classmethod
    def for_method(
        cls, method: Method, threshold: float, max_height_m: float, *, prior_height_unit_m: float = 1.0,
        fingers: FingerCheck | None = None,
    ) -> "SelectionRule":
        """The rule of ``ours`` (with its ablation switches) or of ``vpg`` (neither gate nor prior)."""
        if method.name == "vpg":
            return cls(False, False, threshold, max_height_m, prior_height_unit_m)
        return cls(method.entropy_gate, method.action_prior, threshold, max_height_m, prior_height_unit_m,
                   fingers if method.entropy_gate else None)


@dataclass(frozen=True)
class Decision:
    primitive: Primitive
    rotation: int
    row: int
    col: int
    q_value: float  # Q of the chosen primitive at (rotation, row, col)


def occupied_cells(heightmap: np.ndarray) -> np.ndarray:
    """AP(s) of eq. 4 as a boolean (N, N) mask: known cells above OCCUPIED_M (an unknown cell, NaN,
    is not occupied: the prior only draws grasps to what the camera saw)."""
    return np.nan_to_num(np.asarray(heightmap, dtype=np.float32), nan=0.0) > OCCUPIED_M


def grasp_scores(grasp_q: np.ndarray, heightmap: np.ndarray, rule: SelectionRule) -> np.ndarray:
    """max(Q, 0) * AP + s~ (eq. 4, 5) with the prior, else Q itself; (R, N, N)."""
    if not rule.action_prior:
        return grasp_q
    occupied = occupied_cells(heightmap)[None]
    height = np.clip(np.nan_to_num(np.asarray(heightmap, dtype=np.float32), nan=0.0), 0.0, rule.max_height_m)
    height /= rule.prior_height_unit_m
    # Grasp labels are never negative, so Q < 0 is an untrained network's artefact; clipped, an
    # occupied cell can never score below the bare table, which is what AP means.
    return np.maximum(grasp_q, 0.0) * occupied + height[None]


def restrict(scores: np.ndarray, primitive: Primitive, feasible: np.ndarray | None) -> np.ndarray:
    """``scores`` (R, N, N) with the actions the mask rules out at -inf (unchanged if it rules out all)."""
    if feasible is None or not feasible[primitive].any():
        return scores
    return np.where(feasible[primitive], scores, -np.inf)


def _argmax(scores: np.ndarray) -> tuple[int, int, int]:
    k, row, col = np.unravel_index(int(np.argmax(scores)), scores.shape)
    return int(k), int(row), int(col)


def nothing_to_grasp(heightmap: np.ndarray, feasible: np.ndarray | None) -> bool:
    """Whether the feasibility mask leaves no grasp on an occupied cell (a bin wall beside the target)."""
    if feasible is None:
        return False
    return not (occupied_cells(heightmap)[None] & feasible[Primitive.GRASP]).any()


def boxed_in(heightmap: np.ndarray, fingers: FingerCheck) -> bool:
    """Whether no grasp on the target leaves both open finger pads clear (:func:`pads_clear`) at any
    rotation. The target is the occupied cells within TARGET_CORE_M of the map's centre, where the state
    centres it; with none occupied there is nothing to judge (False)."""
    n = heightmap.shape[0]
    offsets = (np.arange(n) + 0.5 - n / 2.0) * fingers.resolution_m
    core = (offsets[:, None] ** 2 + offsets[None, :] ** 2 <= TARGET_CORE_M ** 2) & occupied_cells(heightmap)
    if not core.any():
        return False
    clear = pads_clear(heightmap, fingers.resolution_m, fingers.rotations, fingers.grasp_depth_m, OCCUPIED_M)
    return not clear[:, core].any()


def fingers_clear(decision: Decision, heightmap: np.ndarray, fingers: FingerCheck) -> bool:
    """Whether the grasp ``decision`` lowers both open finger pads clear of what stands beside it."""
    clear = pads_clear(heightmap, fingers.resolution_m, fingers.rotations, fingers.grasp_depth_m, OCCUPIED_M)
    return bool(clear[decision.rotation, decision.row, decision.col])


def gated_primitive(entropy: float, rule: SelectionRule, heightmap: np.ndarray,
                    feasible: np.ndarray | None = None) -> Primitive:
    """The entropy gate (eq. 1): push when H > threshold, else grasp -- unless nothing is left to grasp,
    or, with the finger check, the target is boxed in.

    The paper's gate reads the entropy alone, which knows nothing of fixtures. Beside a bin wall the mask
    can rule out every grasp on an occupied cell; the argmax then lies on empty floor, and grasping
    there cannot hold anything (0.5.0 on teeth: 69 of 195 evaluation grasps, all wasted, in 7 of 50
    episodes; docs/diagnosis.md). Such a state pushes instead, which can move the target off the wall.

    Nor does the entropy know how close the neighbours stand. Blocks packed side by side at one height
    are a plateau of few heights, below the threshold, where the open fingers come down on the
    neighbours' tops and close on nothing (Xu et al.'s hard cases; docs/diagnosis.md, 0.8.14). With
    ``rule.fingers`` (``entropy.finger_check``) the gate pushes where no grasp on the target leaves the
    fingers clear (:func:`boxed_in`), and the agent pushes where the greedy grasp would not
    (:func:`fingers_clear`, ``Agent.act``: that needs the grasp Q maps, which this rule does not see)."""
    if entropy > rule.threshold or nothing_to_grasp(heightmap, feasible):
        return Primitive.PUSH
    if rule.fingers is not None and boxed_in(heightmap, rule.fingers):
        return Primitive.PUSH
    return Primitive.GRASP


def choose_primitive(
    push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray, entropy: float,
    rule: SelectionRule, feasible: np.ndarray | None = None,
) -> Primitive:
    """Gate or, without it, the primitive with the larger (feasible) Q maximum; with the gate the
    other primitive's Q map may be None (it is not looked at)."""
    if push_q is None:
        return Primitive.GRASP
    if rule.entropy_gate:
        return gated_primitive(entropy, rule, heightmap, feasible)
    push_max = float(restrict(push_q, Primitive.PUSH, feasible).max())
    # grasp_q is None only with the gate, which returned above: hence the ignore.
    return Primitive.PUSH if push_max > float(restrict(grasp_q, Primitive.GRASP, feasible).max()) else Primitive.GRASP  # type: ignore[arg-type]


def _without(scores: np.ndarray, primitive: Primitive, excluded: Sequence[Decision]) -> np.ndarray:
    """``scores`` with the excluded actions' places of ``primitive`` (and their neighbours) at -inf, at
    every rotation."""
    mine = [d for d in excluded if d.primitive == primitive]
    if not mine:
        return scores
    scores = scores.copy()
    for d in mine:
        scores[(slice(None), *_around(d.row, d.col))] = -np.inf
    return scores


def _around(row: int, col: int) -> tuple[slice, slice]:
    """The (rows, cols) slices of a pixel and its neighbours within EXCLUDE_RADIUS_PX."""
    r = EXCLUDE_RADIUS_PX
    return slice(max(0, row - r), row + r + 1), slice(max(0, col - r), col + r + 1)


def _scores(primitive: Primitive, push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray,
            rule: SelectionRule, excluded: Sequence[Decision], feasible: np.ndarray | None
            ) -> tuple[np.ndarray, np.ndarray]:
    """(what the greedy choice of ``primitive`` maximises, that primitive's Q maps), both (R, N, N)."""
    if primitive == Primitive.PUSH:
        if push_q is None:
            raise ValueError("a push needs push Q maps")
        return _without(restrict(push_q, Primitive.PUSH, feasible), Primitive.PUSH, excluded), push_q
    # A grasp is chosen only where its Q maps were computed (grasp_q not None): hence the ignore.
    scores = restrict(grasp_scores(grasp_q, heightmap, rule), Primitive.GRASP, feasible)  # type: ignore[arg-type]
    return _without(scores, Primitive.GRASP, excluded), grasp_q  # type: ignore[return-value]


def best_pixel(primitive: Primitive, push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray,
               rule: SelectionRule, excluded: Sequence[Decision] = (), feasible: np.ndarray | None = None) -> Decision:
    """The greedy rotation and pixel of a given primitive, leaving out ``excluded`` and infeasible actions."""
    scores, q_maps = _scores(primitive, push_q, grasp_q, heightmap, rule, excluded, feasible)
    k, row, col = _argmax(scores)
    return Decision(primitive, k, row, col, float(q_maps[k, row, col]))


def best_accepted(primitive: Primitive, push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray,
                  rule: SelectionRule, check: Check, excluded: Sequence[Decision] = (),
                  feasible: np.ndarray | None = None) -> tuple[Decision, list[str]]:
    """The greedy action of ``primitive`` that the cell accepts, and the reasons it gave for refusing
    the better-scored ones before it (see the module docstring). When it refuses the first
    MAX_CHECKS, the best of all: executed, it is refused and costs its action, as without the check."""
    scores, q_maps = _scores(primitive, push_q, grasp_q, heightmap, rule, excluded, feasible)
    scores = scores.copy()
    first: Decision | None = None
    refusals: list[str] = []
    for _ in range(MAX_CHECKS):
        k, row, col = _argmax(scores)
        if first is not None and scores[k, row, col] == -np.inf:
            break  # every action left was ruled out
        decision = Decision(primitive, k, row, col, float(q_maps[k, row, col]))
        if first is None:
            first = decision
        if (reason := check(decision)) is None:
            return decision, refusals
        refusals.append(reason)
        scores[(k, *_around(row, col))] = -np.inf  # its neighbours at this rotation would almost surely be refused too
    assert first is not None  # MAX_CHECKS >= 1
    return first, refusals


def select(
    push_q: np.ndarray | None, grasp_q: np.ndarray | None, heightmap: np.ndarray, entropy: float, rule: SelectionRule,
    excluded: Sequence[Decision] = (), feasible: np.ndarray | None = None,
) -> Decision:
    """The greedy decision. ``push_q=None`` means grasps only (phase 1 of training)."""
    primitive = choose_primitive(push_q, grasp_q, heightmap, entropy, rule, feasible)
    return best_pixel(primitive, push_q, grasp_q, heightmap, rule, excluded, feasible)
