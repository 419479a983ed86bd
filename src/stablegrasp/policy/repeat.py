"""Greedy execution that does not repeat itself.

A greedy policy is a function of the state. When an action is refused (out of reach, into a wall)
or executed without changing the heightmap detectably (VPG's change detector,
:func:`~stablegrasp.geometry.heightmap.heightmap_changed`), the next state is the same one and the
policy chooses the same action again, until the budget is spent. :class:`RepeatGuard` remembers the
actions tried since the state last changed, and the agent skips them (``Agent.act(excluded=...)``,
see :mod:`stablegrasp.policy.selection`).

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

Box = tuple[float, float] | None  # the heightmap box's centre (world x, y); None when it follows the state


@dataclass
class RepeatGuard:
    change: RewardConfig  # the change detector's settings
    excluded: list[Decision] = field(default_factory=list)
    _last: tuple[Box, np.ndarray, Decision, bool] | None = None

    def skip(self, box: Box, heightmap: np.ndarray) -> list[Decision]:
        """The actions to skip in this state: those tried in it since it last changed."""
        if self._last is not None:
            last_box, last_heightmap, decision, refused = self._last
            same = box == last_box and (refused or not heightmap_changed(last_heightmap, heightmap, self.change))
            self.excluded = [*self.excluded, decision] if same else []
            self._last = None
        return self.excluded

    def tried(self, box: Box, heightmap: np.ndarray, decision: Decision, *, refused: bool) -> None:
        """Record the action just chosen in this state (``refused``: not executed)."""
        self._last = (box, heightmap, decision, refused)
