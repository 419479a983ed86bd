import pytest

from stablegrasp.evaluation.metrics import EpisodeRecord, sample_efficiency, summarise, wilson_interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo < 0.8


def test_summary_names_and_values():
    eps = [
        EpisodeRecord(seed=0, success=True, actions=3, pushes=1, grasps=2, grasps_held_target=1,
                      drift_mm=[1.0], rotation_deg=[2.0]),
        EpisodeRecord(seed=1, success=False, actions=10, pushes=4, grasps=6),
    ]
    s = summarise(eps)
    assert s["episodes"] == 2
    assert s["target_success_rate"]["value"] == 0.5
    assert s["grasp_success_rate"]["value"] == pytest.approx(1 / 8)
    assert s["mean_actions"] == 3.0
    assert s["push_ratio"] == pytest.approx(5 / 13)
    assert s["in_hand_drift_mm"] == 1.0


def test_sample_efficiency_needs_a_full_window():
    success = [False] * 100 + [True] * 300
    ends = list(range(2, 802, 2))
    assert sample_efficiency(success[:150], ends[:150]) is None
    # the rolling window of 200 first holds 160 successes at episode index 100 + 160 - 1
    assert sample_efficiency(success, ends) == ends[259]


def test_the_ladder_counts_a_level_from_the_first_window_as_no_learning():
    from stablegrasp.evaluation.metrics import ladder_ratio, level_ladder

    ends = list(range(1, 601))
    slow = level_ladder([False] * 200 + [True] * 400, ends)  # first window 0%, then climbs
    fast = level_ladder([True, False] * 100 + [True] * 400, ends)  # first window 50%
    assert slow["first_window"] == 0.0 and fast["first_window"] == 0.5
    assert slow["actions"]["0.5"] == 300 and fast["actions"]["0.5"] == 200
    # 50% is fast's first window: the ratio climbs to 90%, which both reach by learning
    r = ladder_ratio(fast, slow)
    assert r["level"] == 0.9 and r["ours_actions"] == fast["actions"]["0.9"] and r["other_actions"] == 380
    assert r["ratio"] == fast["actions"]["0.9"] / 380
    flat = level_ladder([True] * 600, ends)  # at 100% from its first window: nothing to compare
    assert ladder_ratio(flat, slow) is None
    assert ladder_ratio(level_ladder([True] * 50, ends[:50]), slow) is None  # too short for one window
