"""Method: the one value of a method and its switches (stablegrasp/method.py)."""

import pytest

from stablegrasp.errors import UserError
from stablegrasp.method import VARIANTS, Method


def test_variant_names_round_trip_in_the_benchmarks_order():
    assert list(VARIANTS) == ["ours", "vpg", "vpg-two-phase", "ours-no-entropy-gate", "ours-no-action-prior",
                              "ours-no-stability-reward", "ours-no-prior-exploration"]
    for name in VARIANTS:
        assert Method.from_variant(name).variant == name
    assert Method.from_variant("ours-no-action-prior") == Method("ours", action_prior=False)
    assert Method.from_variant("vpg-two-phase") == Method("vpg", False, False, False, two_phase=True)
    assert Method.from_flags("vpg") == Method("vpg") and Method("vpg").variant == "vpg"


def test_vpg_has_none_of_ours_switches_whatever_it_is_built_with():
    """settings.json of `train --method vpg` and of the benchmark's vpg record the same (all off)."""
    from stablegrasp.learning.settings import TrainSettings, resolved_settings
    from stablegrasp.config import load_config

    built = Method("vpg", entropy_gate=True, action_prior=True, stability_reward=True)
    assert (built.entropy_gate, built.action_prior, built.stability_reward) == (False, False, False)
    cfg = load_config("suspension")
    flags = resolved_settings(cfg, TrainSettings(method=Method.from_flags("vpg")))
    variant = resolved_settings(cfg, TrainSettings(method=Method.from_variant("vpg")))
    assert flags == variant and flags["entropy_gate"] is False
    with pytest.raises(UserError, match="unknown variant 'ours-but-better'; choose from ours, vpg, vpg-two-phase"):
        Method.from_variant("ours-but-better")


def test_phase1_is_the_methods_own_unless_two_phase_says():
    assert Method().phase1 and not Method("vpg").phase1 and Method("vpg", two_phase=True).phase1


def test_the_flags_the_train_command_refuses():
    assert Method.from_flags("ours", no_entropy_gate=True, no_stability_reward=True) == \
        Method("ours", entropy_gate=False, stability_reward=False)
    assert Method.from_flags("vpg", two_phase=True) == Method("vpg", two_phase=True)
    for flag in ("no_entropy_gate", "no_action_prior", "no_stability_reward"):
        with pytest.raises(UserError, match=r"the --no-\* ablation switches apply to --method ours"):
            Method.from_flags("vpg", **{flag: True})
    with pytest.raises(UserError, match="--two-phase applies to --method vpg"):
        Method.from_flags("ours", two_phase=True)
    with pytest.raises(UserError, match="--two-phase applies to --method vpg"):
        Method("ours", two_phase=True)
    with pytest.raises(ValueError, match="unknown method 'grasp'; choose ours or vpg"):
        Method("grasp")
