"""The method a run trains and a policy acts by: ``ours`` or ``vpg``, with ours' ablation switches.

:class:`Method` is the one value the layers pass: ``stablegrasp train`` builds it from its flags
(:meth:`Method.from_flags`), ``stablegrasp benchmark`` from its variant names (:data:`VARIANTS`,
:meth:`Method.from_variant`), a weights file's metadata gives it back (``Agent.load``), and the
trainer's settings, the agent, the selection rule and the reward function take it.

The switches are ours' ablations: the entropy gate (else the larger Q maximum chooses the primitive),
the action prior (else the plain argmax of Q), the stability reward (else 1 for any held target) and
the prior's hold on exploration (else ε-exploration grasps are drawn over every cell, not only the
occupied ones, while the prior still selects the greedy grasp: it separates what the prior does to
the actions training explores from what it does to the actions it exploits).
VPG has none of the three: a ``vpg`` Method has them off whatever it was built with, so that
settings.json records what ran (0.5.0's ``stablegrasp train --method vpg`` recorded them on).

``two_phase``: whether the run starts with the paper's phase 1 (grasps on the target alone); None is
the method's own (ours yes, VPG no), True gives VPG our phases (the ``vpg-two-phase`` variant).
"""

from __future__ import annotations

from dataclasses import dataclass

from stablegrasp.errors import UserError

NAMES = ("ours", "vpg")
# (field, its --no-* flag and variant suffix)
SWITCHES = (("entropy_gate", "no-entropy-gate"), ("action_prior", "no-action-prior"),
            ("stability_reward", "no-stability-reward"), ("prior_exploration", "no-prior-exploration"))


@dataclass(frozen=True)
class Method:
    name: str = "ours"  # ours | vpg
    entropy_gate: bool = True
    action_prior: bool = True
    stability_reward: bool = True
    prior_exploration: bool = True  # with the prior: exploration grasps on occupied cells only
    two_phase: bool | None = None  # phase 1 first; None: the method's own (ours yes, VPG no)

    def __post_init__(self) -> None:
        if self.name not in NAMES:
            raise ValueError(f"unknown method {self.name!r}; choose ours or vpg")
        if self.name == "vpg":  # frozen: set through object's own setattr, once, here
            for field, _ in SWITCHES:
                object.__setattr__(self, field, False)
        if self.name == "ours" and self.two_phase is not None:
            raise UserError("--two-phase applies to --method vpg: ours always trains in the paper's two phases")

    @classmethod
    def from_flags(cls, name: str, *, no_entropy_gate: bool = False, no_action_prior: bool = False,
                   no_stability_reward: bool = False, no_prior_exploration: bool = False,
                   two_phase: bool = False) -> "Method":
        """The method of ``stablegrasp train``'s flags; a ``--no-*`` switch with vpg, or ``--two-phase``
        with ours, is a UserError."""
        if name == "vpg" and (no_entropy_gate or no_action_prior or no_stability_reward or no_prior_exploration):
            raise UserError("the --no-* ablation switches apply to --method ours "
                            "(VPG has neither gate, prior nor stability reward)")
        return cls(name, entropy_gate=not no_entropy_gate, action_prior=not no_action_prior,
                   stability_reward=not no_stability_reward, prior_exploration=not no_prior_exploration,
                   two_phase=True if two_phase else None)

    @classmethod
    def from_variant(cls, variant: str) -> "Method":
        """The method of a benchmark variant name (:data:`VARIANTS`); an unknown one is a UserError."""
        if variant not in VARIANTS:
            raise UserError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
        return VARIANTS[variant]

    @property
    def variant(self) -> str:
        """The benchmark's name of this method (its run directory): ``vpg``, ``vpg-two-phase``, ``ours``,
        ``ours-no-<switch>`` (each switch that is off, in the order of :data:`SWITCHES`)."""
        if self.name == "vpg":
            return "vpg-two-phase" if self.phase1 else "vpg"
        return "-".join(["ours", *(suffix for field, suffix in SWITCHES if not getattr(self, field))])

    @property
    def phase1(self) -> bool:
        """Whether a run starts with the paper's phase 1."""
        return self.name == "ours" if self.two_phase is None else self.two_phase


# The benchmark's variants, in the order of its tables.
VARIANTS: dict[str, Method] = {
    m.variant: m
    for m in (
        Method("ours"),
        Method("vpg"),
        Method("vpg", two_phase=True),
        Method("ours", entropy_gate=False),
        Method("ours", action_prior=False),
        Method("ours", stability_reward=False),
        Method("ours", prior_exploration=False),
    )
}
