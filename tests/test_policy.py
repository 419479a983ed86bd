import stablegrasp.policy  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads)
import numpy as np
import pytest
import torch

from stablegrasp.config import load_config
from stablegrasp.errors import NothingFeasible, UserError
from stablegrasp.geometry.heightmap import HeightmapGrid, yaw_of_rotation
from stablegrasp.method import Method
from stablegrasp.policy.agent import Agent, resolve_policy
from stablegrasp.policy.network import QNetwork, RotatedQ, canvas_size
from stablegrasp.policy.selection import MAX_CHECKS, Decision, SelectionRule, best_accepted, best_pixel, grasp_scores, select
from stablegrasp.primitive import Primitive

R, N = 16, 40


def rule(**kw):
    base = dict(entropy_gate=True, action_prior=True, threshold=1.0, max_height_m=0.1)
    base.update(kw)
    return SelectionRule(**base)


def maps(seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 0.5, (R, N, N)).astype(np.float32), rng.uniform(0, 0.5, (R, N, N)).astype(np.float32)


def test_prior_is_q_times_occupancy_plus_height_in_its_unit():
    q = np.full((R, N, N), 0.3, np.float32)
    hm = np.full((N, N), 1e-8, np.float32)  # the bare table as the simulated wrist camera sees it
    hm[5, 6] = 0.05
    hm[7, 8] = 0.25  # above max_height_m: the height term saturates there
    scores = grasp_scores(q, hm, rule())  # metres, the paper's literal eq. 5
    assert scores[0, 0, 0] == pytest.approx(1e-8)  # empty cell: Q * 0 + s
    assert scores[3, 5, 6] == pytest.approx(0.3 + 0.05)
    assert scores[3, 7, 8] == pytest.approx(0.3 + 0.1)
    normalised = grasp_scores(q, hm, rule(prior_height_unit_m=0.1))  # the first weights' scale
    assert normalised[3, 5, 6] == pytest.approx(0.3 + 0.5) and normalised[3, 7, 8] == pytest.approx(0.3 + 1.0)
    assert np.array_equal(grasp_scores(q, hm, rule(action_prior=False)), q)


def test_prior_prefers_the_top_of_a_stack_when_q_is_flat():
    q = np.full((R, N, N), 0.2, np.float32)
    q[2, 30, 30] = 0.6  # higher Q, but over empty table
    hm = np.zeros((N, N), np.float32)
    hm[10:14, 10:14] = 0.02
    hm[12, 11] = 0.06
    d = select(None, q, hm, 0.0, rule())
    assert (d.primitive, d.row, d.col) == (Primitive.GRASP, 12, 11)
    d = select(None, q, hm, 0.0, rule(action_prior=False))
    assert (d.rotation, d.row, d.col) == (2, 30, 30) and d.q_value == pytest.approx(0.6)


def test_entropy_gate_decides_the_primitive():
    push_q, grasp_q = maps()
    grasp_q[:] += 5.0  # grasps look far better, yet the gate pushes above the threshold
    hm = np.full((N, N), 0.01, np.float32)
    assert select(push_q, grasp_q, hm, 1.5, rule()).primitive == Primitive.PUSH
    assert select(push_q, grasp_q, hm, 0.5, rule()).primitive == Primitive.GRASP
    d = select(push_q, grasp_q, hm, 1.5, rule())
    assert (d.rotation, d.row, d.col) == np.unravel_index(np.argmax(push_q), push_q.shape)


def test_the_gate_pushes_when_the_mask_leaves_nothing_to_grasp():
    push_q, grasp_q = maps()
    hm = np.zeros((N, N), np.float32)
    hm[18:22, 18:22] = 0.01  # the target, against a wall the mask keeps every grasp off
    feasible = np.ones((2, R, N, N), bool)
    feasible[Primitive.GRASP, :, 10:30, 10:30] = False
    assert select(push_q, grasp_q, hm, 0.5, rule(), feasible=feasible).primitive == Primitive.PUSH
    feasible[Primitive.GRASP, 3, 20, 20] = True  # one grasp on the target is left: take it
    d = select(push_q, grasp_q, hm, 0.5, rule(), feasible=feasible)
    assert (d.primitive, d.rotation, d.row, d.col) == (Primitive.GRASP, 3, 20, 20)


def test_the_finger_check_pushes_where_the_target_is_boxed_in():
    from stablegrasp.policy.selection import FingerCheck

    push_q, grasp_q = maps()
    checked = rule(fingers=FingerCheck(resolution_m=0.003, rotations=R, grasp_depth_m=0.02))
    hm = np.zeros((N, N), np.float32)
    hm[12:29, 12:29] = 0.05  # a lone 50 mm cube at the centre: the open fingers (46 mm out) reach the floor
    assert select(push_q, grasp_q, hm, 0.5, checked).primitive == Primitive.GRASP
    hm[12:29, 12:] = 0.05  # the end of a row: across it the fingers still reach the floor
    assert select(push_q, grasp_q, hm, 0.5, checked).primitive == Primitive.GRASP
    hm[:, :] = 0.05  # packed all round at one height: every grasp's pads land on the neighbours' tops
    hm[:, 21] = 0.049  # with a seam
    assert select(push_q, grasp_q, hm, 0.5, checked).primitive == Primitive.PUSH
    assert select(push_q, grasp_q, hm, 0.5, rule()).primitive == Primitive.GRASP  # the paper's gate grasps
    hm[:, 4:7] = hm[:, 34:37] = 0.0  # gaps where the pads come down, 46 mm either side: they get in
    assert select(push_q, grasp_q, hm, 0.5, checked).primitive == Primitive.GRASP
    hm[:, :] = 0.0015  # bare table a little above 0, as a camera reads it
    hm[15:25, 18:23] = 0.015  # a part shorter than the grasp depth: the fingers close at the surface
    assert select(push_q, grasp_q, hm, 0.5, checked).primitive == Primitive.GRASP


def test_without_gate_the_larger_maximum_chooses():
    push_q, grasp_q = maps()
    push_q[4, 1, 2] = 3.0
    hm = np.zeros((N, N), np.float32)
    vpg = SelectionRule.for_method(Method("vpg"), 1.0, 0.1)
    assert not vpg.entropy_gate and not vpg.action_prior
    d = select(push_q, grasp_q, hm, 0.0, vpg)
    assert (d.primitive, d.rotation, d.row, d.col) == (Primitive.PUSH, 4, 1, 2)
    grasp_q[9, 3, 3] = 4.0
    hm[3, 3] = 0.01
    d = select(push_q, grasp_q, hm, 99.0, rule(entropy_gate=False))
    assert (d.primitive, d.rotation, d.row, d.col) == (Primitive.GRASP, 9, 3, 3)


def test_canonical_frame_puts_the_yaw_direction_along_plus_columns():
    """A bump at world offset d (cos θ_k, sin θ_k) from the centre lands right of centre at rotation k."""
    cfg = load_config("suspension").heightmap
    net = RotatedQ(N, R, 0.1)
    grid = HeightmapGrid(cfg.__class__(size_m=N * 0.004, resolution_m=0.004), (0.3, -0.2))
    p = canvas_size(N)
    for k in (0, 3, 5, 12):
        yaw = yaw_of_rotation(k, R)
        hm = np.zeros((N, N), np.float32)
        d = 12 * 0.004
        row, col = grid.world_to_pixel(0.3 + d * np.cos(yaw), -0.2 + d * np.sin(yaw))
        hm[row - 1 : row + 2, col - 1 : col + 2] = 0.05
        x = net.canonical(torch.from_numpy(hm), torch.tensor([k]))[0, 0].numpy()
        peak_row, peak_col = np.unravel_index(np.argmax(x), x.shape)
        assert abs(peak_row - (p / 2 - 0.5)) <= 1.0 and abs(peak_col - (p / 2 - 0.5 + 12)) <= 1.0


def test_q_maps_turn_with_the_scene():
    """Turning the heightmap 90 degrees shifts the Q maps by R/4 rotations and turns them too."""
    torch.manual_seed(0)
    net = RotatedQ(N, R, 0.1)
    hm = np.zeros((N, N), np.float32)
    hm[8:20, 14:18] = 0.04
    hm[25:28, 5:30] = 0.02
    turned = hm.T[:, ::-1].copy()  # (row, col) -> (col, N-1-row): +90 degrees in the x-y plane
    with torch.no_grad():
        q = net(torch.from_numpy(hm), torch.arange(R)).numpy()
        q_turned = net(torch.from_numpy(turned), torch.arange(R)).numpy()
    for k in range(R):
        expected = q[k].T[:, ::-1]
        assert np.allclose(q_turned[(k + R // 4) % R], expected, atol=1e-4 * (1 + np.abs(expected).max()))


def test_decision_time_and_shapes_for_the_real_size():
    cfg = load_config("suspension")
    agent = Agent(cfg)
    hm = np.zeros((cfg.heightmap.pixels,) * 2, np.float32)
    push_q, grasp_q = agent.q_maps(hm)
    assert push_q.shape == grasp_q.shape == (cfg.learning.rotations, cfg.heightmap.pixels, cfg.heightmap.pixels)
    assert agent.nets.parameter_count() == 235_618


def test_exploration_with_the_prior_grasps_on_objects():
    cfg = load_config("suspension")
    agent = Agent(cfg, seed=3)
    n = cfg.heightmap.pixels
    hm = np.full((n, n), 0.001, np.float32)  # under OCCUPIED_M: table
    hm[30:35, 40:44] = 0.02
    for _ in range(6):
        a = agent.act(hm, epsilon=1.0, primitive=Primitive.GRASP)
        assert a.explored and a.decision.primitive == Primitive.GRASP and hm[a.decision.row, a.decision.col] == 0.02
    # freed from the prior, exploration draws over every cell (20 of 6400 occupied here); the prior still selects
    free = Agent(cfg, Method("ours", prior_exploration=False), seed=3)
    drawn = [free.act(hm, epsilon=1.0, primitive=Primitive.GRASP).decision for _ in range(6)]
    assert any(hm[d.row, d.col] < 0.002 for d in drawn) and free.rule.action_prior
    greedy = free.act(hm, primitive=Primitive.GRASP).decision
    assert hm[greedy.row, greedy.col] == 0.02
    vpg = Agent(cfg, Method("vpg"), seed=3)
    primitives = {vpg.act(hm, epsilon=1.0).decision.primitive for _ in range(12)}
    assert primitives == {Primitive.GRASP, Primitive.PUSH}
    # A primitive the caller decided overrides the gate (below the threshold here: it would grasp)
    # and VPG's draw, greedy or exploring.
    assert agent.act(hm).decision.primitive == Primitive.GRASP
    for policy in (agent, vpg):
        assert {policy.act(hm, epsilon=e, primitive=Primitive.PUSH).decision.primitive for e in (0.0, 1.0, 1.0)} == {Primitive.PUSH}


def test_weights_round_trip_and_bad_files(tmp_path):
    cfg = load_config("suspension")
    agent = Agent(cfg, Method("ours", entropy_gate=False), threshold=0.8)
    agent.save(tmp_path / "weights.pt")
    loaded = Agent.load(resolve_policy(str(tmp_path), "suspension", "ours"), cfg)
    assert not loaded.rule.entropy_gate and loaded.rule.threshold == 0.8 and loaded.method == agent.method
    hm = np.random.default_rng(0).uniform(0, 0.05, (cfg.heightmap.pixels,) * 2).astype(np.float32)
    assert np.allclose(agent.q_maps(hm)[1], loaded.q_maps(hm)[1])
    with pytest.raises(UserError, match="trained on suspension, not ycb"):
        Agent.load(tmp_path / "weights.pt", load_config("ycb"))
    with pytest.raises(UserError, match="pixels"):
        Agent.load(tmp_path / "weights.pt", cfg.replace(**{"heightmap.size_m": 0.3}))
    (tmp_path / "bad.pt").write_bytes(b"not a weights file")
    with pytest.raises(UserError, match="not a readable weights file"):
        Agent.load(tmp_path / "bad.pt", cfg)
    with pytest.raises(UserError, match="no pretrained weights"):
        resolve_policy("pretrained", "my-own-set", "ours")
    old_format = {**torch.load(tmp_path / "weights.pt", weights_only=True), "format": "stablegrasp-weights-1"}
    torch.save(old_format, tmp_path / "old.pt")
    with pytest.raises(UserError, match="before 0.4.0.*train again"):
        Agent.load(tmp_path / "old.pt", cfg)
    # A file without the padding key is 0.4.0's, whose networks padded with zeros.
    zeros = Agent(cfg, padding="zeros")
    zeros.save(tmp_path / "zeros.pt")
    untagged = torch.load(tmp_path / "zeros.pt", weights_only=True)
    del untagged["padding"]
    torch.save(untagged, tmp_path / "untagged.pt")
    assert np.allclose(zeros.q_maps(hm)[1], Agent.load(tmp_path / "untagged.pt", cfg).q_maps(hm)[1])


def test_evaluation_can_switch_the_prior_and_the_threshold_of_trained_weights(tmp_path):
    from stablegrasp.evaluation.evaluate import load_agent

    cfg = load_config("suspension")
    Agent(cfg, Method("ours"), threshold=0.8).save(tmp_path / "ours.pt")
    Agent(cfg, Method("vpg")).save(tmp_path / "vpg.pt")
    as_trained = load_agent(tmp_path / "ours.pt", cfg)
    assert as_trained.rule.action_prior and as_trained.rule.threshold == 0.8
    switched = load_agent(tmp_path / "ours.pt", cfg, 0.5, action_prior=False)
    assert not switched.rule.action_prior and switched.rule.threshold == 0.5 and switched.rule.entropy_gate
    assert not switched.metadata()["action_prior"]  # what an evaluation's JSON records as its policy
    hm = np.random.default_rng(0).uniform(0, 0.05, (cfg.heightmap.pixels,) * 2).astype(np.float32)
    assert np.array_equal(switched.q_maps(hm)[1], as_trained.q_maps(hm)[1])  # the networks as trained
    with pytest.raises(UserError, match="vpg's, whose rule has no action prior"):
        load_agent(tmp_path / "vpg.pt", cfg, action_prior=True)


def test_the_finger_check_rides_in_the_weights_and_pushes_instead_of_a_grasp_onto_tops(tmp_path):
    from stablegrasp.evaluation.evaluate import load_agent

    cfg = load_config("blocks")  # the set that gates with the check
    assert cfg.entropy.finger_check and not load_config("teeth").entropy.finger_check
    Agent(cfg, Method("ours")).save(tmp_path / "checked.pt")
    Agent(cfg, Method("ours", entropy_gate=False)).save(tmp_path / "no-gate.pt")
    plain = load_config("blocks", ["entropy.finger_check=false"])
    agent = load_agent(tmp_path / "checked.pt", plain)  # trained with it: acts with it
    assert agent.rule.fingers is not None and load_agent(tmp_path / "checked.pt", plain, finger_check=False).rule.fingers is None
    assert Agent(plain).rule.fingers is None and Agent(cfg, Method("vpg")).rule.fingers is None
    with pytest.raises(ValueError, match="part of the entropy gate"):
        Agent(cfg, Method("vpg")).set_rule(finger_check=True)  # the agent itself keeps the check with its gate
    assert load_agent(resolve_policy("pretrained", "blocks", "ours"), plain).rule.fingers is not None  # trained with it
    asked = load_config("teeth", ["entropy.finger_check=true"])
    older = load_agent(resolve_policy("pretrained", "teeth", "ours"), asked)  # trained before the check existed
    assert older.rule.entropy_gate and older.rule.fingers is None
    with pytest.raises(UserError, match="without the entropy gate"):
        load_agent(tmp_path / "no-gate.pt", plain, finger_check=True)

    n = cfg.heightmap.pixels
    hm = np.zeros((n, n), np.float32)
    hm[34:47, 34:47] = 0.05  # the target, a 39 mm cube at the centre
    hm[34:47, 55:62] = 0.05  # a block beside it along x: a grasp closing along x lands a pad on it
    grasp_q = np.zeros((cfg.learning.rotations, n, n), np.float32)
    push_q = np.zeros_like(grasp_q)
    agent.q_maps = lambda heightmap, push=True, grasp=True: (push_q if push else None, grasp_q if grasp else None)
    quarter = cfg.learning.rotations // 4  # closing along y: both pads on the floor
    grasp_q[quarter, 40, 40] = 1.0
    assert agent.act(hm).decision.primitive == Primitive.GRASP
    grasp_q[0, 40, 41] = 2.0  # the network prefers closing along x, onto the neighbour's top
    assert agent.act(hm).decision.primitive == Primitive.PUSH
    assert agent.act(hm, primitive=Primitive.GRASP).decision.primitive == Primitive.GRASP  # a caller's choice stands
    agent.set_rule(finger_check=False)
    assert agent.act(hm).decision.primitive == Primitive.GRASP


def test_replicate_padding_gives_the_canvas_edge_no_features_of_its_own():
    # Bare table (a constant input) must score the same at the canvas edge as inside: with zero
    # padding the edge cells had their own values, which held an untrained network's maximum.
    x = torch.zeros(1, 3, 64, 64)
    with torch.no_grad():
        torch.manual_seed(0)
        replicated = QNetwork(padding="replicate")(x)
        torch.manual_seed(0)
        zeros = QNetwork(padding="zeros")(x)
    assert float(replicated.std()) < 1e-6 < 1e-4 < float(zeros.std())


def test_unknown_cells_are_their_own_channel_and_never_occupied():
    net = RotatedQ(N, R, 0.1)
    hm = np.zeros((N, N), np.float32)
    hm[10:20, 10:20] = 0.05
    shadow = hm.copy()
    shadow[25:35, 5:15] = np.nan
    ks = torch.arange(R)
    x = net.canonical(torch.as_tensor(shadow), ks)
    assert torch.isfinite(x).all()
    # Rotation 0: channel 1 marks the shadow (inside the canvas's padding), and only it.
    pad = (canvas_size(N) - N) // 2
    assert x[0, 1, pad + 25:pad + 35, pad + 5:pad + 15].min() > 0.99 and x[0, 1].sum() == pytest.approx(100, abs=1)
    assert x[0, 0, pad + 25:pad + 35, pad + 5:pad + 15].abs().max() == 0
    q = net(torch.as_tensor(shadow), ks)
    assert torch.isfinite(q).all() and not torch.allclose(q, net(torch.as_tensor(hm), ks))
    from stablegrasp.policy.selection import occupied_cells

    scores = grasp_scores(np.ones((R, N, N), np.float32), shadow, rule())
    assert np.isfinite(scores).all() and not occupied_cells(shadow)[25:35, 5:15].any()


@pytest.mark.parametrize("name", ["suspension", "teeth", "ycb", "blocks"])
@pytest.mark.parametrize("method", ["ours", "vpg"])
def test_shipped_weights_load_for_their_set(name, method):
    cfg = load_config(name)
    agent = Agent.load(resolve_policy("pretrained", name, method), cfg)
    assert agent.method.name == method and agent.rule.entropy_gate == (method == "ours")
    if agent.rule.entropy_gate:  # the calibrated threshold travels with the weights that use it
        assert agent.rule.threshold == cfg.entropy.threshold


def test_repeat_guard_skips_what_changed_nothing_until_the_state_changes():
    from stablegrasp.policy.repeat import RepeatGuard

    guard = RepeatGuard(load_config("suspension").reward)
    hm = np.zeros((8, 8), np.float32)
    a, b = Decision(Primitive.PUSH, 0, 1, 1, 0.0), Decision(Primitive.PUSH, 3, 5, 5, 0.0)
    assert guard.skip(None, hm) == []
    guard.tried(None, hm, a, refused=False, missed=False)
    assert guard.skip(None, hm + 0.001) == [a]  # below the change detector: the same state
    guard.tried(None, hm, b, refused=True, missed=False)
    moved = hm.copy()
    moved[:5, :5] = 0.05  # 25 cells rose 5 cm: a new state
    assert guard.skip(None, hm) == [a, b]
    guard.tried(None, hm, a, refused=False, missed=False)
    assert guard.skip(None, moved) == []
    guard.tried((0.0, 0.0), moved, b, refused=True, missed=False)
    assert guard.skip((0.1, 0.0), moved) == []  # another box is another state


def test_repeat_guard_pushes_after_a_grasp_that_closed_on_nothing():
    from stablegrasp.policy.repeat import RepeatGuard

    guard = RepeatGuard(load_config("suspension").reward)
    hm = np.zeros((8, 8), np.float32)
    grasp = Decision(Primitive.GRASP, 0, 4, 4, 0.5)
    assert guard.primitive() is None
    guard.tried(None, hm, grasp, refused=False, missed=True)
    assert guard.primitive() == Primitive.PUSH
    guard.tried(None, hm, Decision(Primitive.PUSH, 0, 4, 4, 0.1), refused=False, missed=False)
    assert guard.primitive() is None  # one push, then the policy chooses again


def test_excluded_actions_and_their_neighbours_are_not_chosen():
    push_q = np.zeros((2, 6, 6), np.float32)
    push_q[1, 2, 2], push_q[1, 3, 3], push_q[0, 2, 2], push_q[0, 5, 0] = 1.0, 0.9, 0.8, 0.5
    grasp_q = np.zeros_like(push_q)
    hm = np.zeros((6, 6), np.float32)
    first = select(push_q, grasp_q, hm, 9.0, rule())
    assert (first.rotation, first.row, first.col) == (1, 2, 2)
    second = select(push_q, grasp_q, hm, 9.0, rule(), excluded=[first])
    # (1, 3, 3) is a neighbour of the first, (0, 2, 2) the same place at another rotation
    assert (second.rotation, second.row, second.col) == (0, 5, 0)


def test_an_action_the_cell_would_refuse_is_passed_over_for_the_next_best():
    push_q, grasp_q = maps(3)
    hm = np.zeros((N, N), np.float32)
    best = best_pixel(Primitive.PUSH, push_q, grasp_q, hm, rule())
    asked = []

    def check(d):  # refuses the best push and, at its rotation, the whole row it lies on
        asked.append(d)
        return "tool position outside the workspace box" if (d.rotation, d.row) == (best.rotation, best.row) else None

    chosen, reasons = best_accepted(Primitive.PUSH, push_q, grasp_q, hm, rule(), check)
    assert asked[0] == best and chosen == asked[-1] and len(reasons) == len(asked) - 1 >= 1
    masked = push_q.copy()
    masked[best.rotation, best.row] = -np.inf
    assert (chosen.rotation, chosen.row, chosen.col) == np.unravel_index(np.argmax(masked), masked.shape)
    # an accepting cell changes nothing; one that refuses all is asked MAX_CHECKS times, then the best goes ahead
    assert best_accepted(Primitive.PUSH, push_q, grasp_q, hm, rule(), lambda d: None) == (best, [])
    chosen, reasons = best_accepted(Primitive.PUSH, push_q, grasp_q, hm, rule(), lambda d: "no IK solution")
    assert chosen == best and reasons == ["no IK solution"] * MAX_CHECKS


def test_the_agent_acts_on_the_first_greedy_action_the_cell_accepts():
    cfg = load_config("suspension")
    agent = Agent(cfg, Method("ours"))
    hm = np.zeros((cfg.heightmap.pixels,) * 2, np.float32)
    hm[30:40, 30:40] = 0.02
    plain = agent.act(hm, primitive=Primitive.GRASP)
    refused = {(plain.decision.rotation, plain.decision.row, plain.decision.col)}
    action = agent.act(hm, primitive=Primitive.GRASP,
                       check=lambda d: "no IK solution" if (d.rotation, d.row, d.col) in refused else None)
    assert action.refused_ahead == ((Primitive.GRASP, "no IK solution"),) and action.decision != plain.decision
    assert action.greedy == action.decision and plain.refused_ahead == ()


def test_a_grasp_the_finger_check_turns_into_a_push_keeps_the_refusals_asked_for_it():
    import dataclasses

    cfg = load_config("suspension")
    agent = Agent(cfg, Method("ours"))
    assert agent.rule.fingers is not None
    agent.rule = dataclasses.replace(agent.rule, threshold=10.0)  # the entropy says grasp
    n, r, cube = cfg.heightmap.pixels, agent.rotations, round(0.05 / cfg.heightmap.resolution_m)
    c = n // 2
    hm = np.zeros((n, n), np.float32)
    hm[c - cube // 2:c + cube // 2 + 1, :] = 0.05  # a row of cubes along x: grasps across it clear
    grasp_q = np.zeros((r, n, n), np.float32)
    grasp_q[0, c, c], grasp_q[r // 2, c, c] = 1.0, 0.9  # the two best close along the row
    agent.q_maps = lambda heightmap, push=True, grasp=True: (np.zeros_like(grasp_q), grasp_q)
    asked = []

    def check(d):  # refuses the first action it is asked about
        asked.append(d.primitive)
        return "no IK solution" if len(asked) == 1 else None

    # The best grasp refused, the next would land its pads on the neighbours' tops: a push.
    action = agent.act(hm, check=check)
    assert asked[:2] == [Primitive.GRASP] * 2 and action.decision.primitive == Primitive.PUSH
    assert action.refused_ahead == ((Primitive.GRASP, "no IK solution"),)


def test_a_heightmap_with_no_feasible_action_is_refused_with_one_line():
    from stablegrasp.geometry.feasibility import action_mask

    cfg = load_config("suspension")
    agent = Agent(cfg, Method("ours"), seed=0)
    n = cfg.heightmap.pixels
    unseen = np.full((n, n), np.nan, np.float32)  # a camera that saw nothing of the box
    feasible = action_mask(unseen, HeightmapGrid(cfg.heightmap, (0.0, 0.0)), None, agent.rotations, cfg.primitive.push_length_m)
    with pytest.raises(NothingFeasible, match=f"no action is feasible on this heightmap \\({n * n} of {n * n} cells unknown.*work surface"):
        agent.act(unseen, feasible=feasible)
