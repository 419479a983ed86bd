"""Greedy execution that does not repeat itself.

A greedy policy is a function of the state. When an action is refused (out of reach, into a wall)
or executed without changing the heightmap detectably (VPG's change detector,
:func:`~stablegrasp.geometry.heightmap.heightmap_changed`), the next state is the same one and the
policy chooses the same action again, until the budget is spent. :class:`RepeatGuard` remembers the
actions tried since the state last changed, and the agent skips them (``Agent.act(excluded=...)``,
see :mod:`stablegrasp.policy.selection`).

A grasp that closed on nothing is followed by a push (:meth:`RepeatGuard.primitive`), whatever the
entropy gate or the Q maps would choose. Found on Xu et al.'s cases (0.6.1, docs/diagnosis.md):
blocks packed side by side read as one flat plateau of low entropy, so the gate grasps; every grasp
inside it lands the fingers on the tops of two blocks, and each one nudges the blocks enough to count
as a new state, so skipping repeats did not help: ours spent the budget on 1021 of 1332 grasps that
closed on nothing. A push after each miss changes the scene instead.

Evaluation and the task planner use it for every method alike. Training does not: there, ε-greedy
exploration varies the action and the zero reward of an action that changed nothing teaches the
networks. Found in the first benchmark's failed episodes: nearly all were ten pushes, most of them
the same push again on an unchanged heightmap (README, "What these numbers say").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stablegrasp.config import RewardConfig
from stablegrasp.geometry.heightmap import heightmap_changed
from stablegrasp.policy.selection import Decision
from stablegrasp.primitive import Primitive

Box = tuple[float, float] | None  # the heightmap box's centre (world x, y); None when it follows the state


@dataclass
class RepeatGuard:
    change: RewardConfig  # the change detector's settings
    excluded: list[Decision] = field(default_factory=list)
    _last: tuple[Box, np.ndarray, Decision, bool] | None = None
    _missed: bool = False  # the last action was a grasp that closed on nothing

    def skip(self, box: Box, heightmap: np.ndarray) -> list[Decision]:
        """The actions to skip in this state: those tried in it since it last changed."""
        if self._last is not None:
            last_box, last_heightmap, decision, refused = self._last
            same = box == last_box and (refused or not heightmap_changed(last_heightmap, heightmap, self.change))
            self.excluded = [*self.excluded, decision] if same else []
            self._last = None
        return self.excluded

    def primitive(self) -> Primitive | None:
        """The primitive the next action must use (a push after a grasp that closed on nothing), or
        None: the policy's own choice."""
        return Primitive.PUSH if self._missed else None

    def tried(self, box: Box, heightmap: np.ndarray, decision: Decision, *, refused: bool, missed: bool) -> None:
        """Record the action just chosen in this state (``refused``: not executed; ``missed``: a grasp
        whose fingers closed on nothing)."""
        self._last = (box, heightmap, decision, refused)
        self._missed = missed
