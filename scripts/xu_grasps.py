"""Where greedy grasps land on Xu et al.'s cases, and whether the open fingers can get down there
(docs/diagnosis.md, 0.6.1).

    MUJOCO_GL=egl .venv/bin/python scripts/xu_grasps.py --policy WEIGHTS [--cases 1 3 7] [--trials 10]
        [--json FILE] [--png FILE]

Runs ``stablegrasp evaluate --xu-cases``' episodes (the same perturbed trials, the same greedy loop)
for the cases given by their index in Xu's order and classifies every grasp by the heightmap it was
chosen on: ``fingers_on_tops`` when the heightmap under either open finger pad stands above the
height the grasp closes at (:func:`stablegrasp.geometry.fingers.pads_clear`), so the fingers land on
the neighbours' tops before they get there; else ``fingers_clear``. For each class it counts the grasp outcomes. ``--finger-mask`` leaves the
``fingers_on_tops`` grasps out of the action space (where any grasp is left), the alternative to the
push after a miss that was tried and not kept. ``--grasp-on-target`` runs them with
``primitive.grasp_on_target`` (grasps only where the goal is the top surface). ``--png`` draws the first decision of the first trial
of each case: the heightmap, and the grasp Q maps (their maximum over rotations) with the chosen pixel.
``goal_at_close`` gives, per case and grasp outcome, how far the goal turned while the
fingers closed (degrees, median) and how far the grasp's closing line lay from square to the goal's
nearest face (the goal's body x axis; degrees, median): a block that tips as the pads meet it slips
out. ``--set KEY=VALUE`` changes a setting of the blocks set, as ``stablegrasp evaluate --set`` does.
For every grasp that held a neighbour, ``held_neighbours`` names the neighbour and where it lay from
the goal when the grasp was chosen (a block lying on the goal shows as a height above it), where the
grasp closed from each of them (``grasp_from_goal_mm``, ``grasp_from_neighbour_mm``, in the plane),
its Q, and the best grasp Q within ``NEAR_GOAL_M`` of the heightmap's centre, the goal's (medians).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

NEAR_GOAL_M = 0.010

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, type=Path, help="a blocks weights file")
    parser.add_argument("--cases", type=int, nargs="+", default=[1, 3, 7], help="indices in Xu's order (0-9)")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--png", type=Path)
    parser.add_argument("--finger-mask", action="store_true", help="no grasp whose finger pads land on tops")
    parser.add_argument("--grasp-on-target", action="store_true",
                        help="grasps only where the goal is the top surface (primitive.grasp_on_target)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a setting of the blocks set")
    args = parser.parse_args()

    import torch

    from stablegrasp.config import load_config
    from stablegrasp.evaluation.evaluate import CASE_TRIAL_SEEDS, case_jobs, load_agent, make_eval_env, run_episode, xu_case_files
    from stablegrasp.geometry.fingers import pads_clear
    from stablegrasp.policy.selection import OCCUPIED_M
    from stablegrasp.primitive import Primitive
    from stablegrasp.storage import write_json

    torch.set_num_threads(1)
    cfg = load_config("blocks", (["primitive.grasp_on_target=true"] if args.grasp_on_target else []) + args.set)
    agent = load_agent(args.policy, cfg)
    env = make_eval_env(cfg, agent)
    if args.finger_mask:
        fixtures, last = env.action_mask, {}

        def remember(call):  # the env's last observation, which its mask is of
            def wrapped(*a, **kw):
                out = call(*a, **kw)
                last["heightmap"] = out[0]["heightmap"]
                return out
            return wrapped

        env.reset, env.step = remember(env.reset), remember(env.step)

        def masked() -> np.ndarray:
            rotations, n = cfg.learning.rotations, cfg.heightmap.pixels
            mask = fixtures()
            mask = np.ones((2, rotations, n, n), bool) if mask is None else mask.copy()
            clear = pads_clear(last["heightmap"], cfg.heightmap.resolution_m, rotations, cfg.primitive.grasp_depth_m, OCCUPIED_M)
            if (mask[Primitive.GRASP] & clear).any():
                mask[Primitive.GRASP] &= clear
            return mask

        env.action_mask = masked
    files = xu_case_files()
    jobs = case_jobs(files, trials=args.trials)
    first_decisions: list[tuple[str, np.ndarray, np.ndarray, object]] = []

    class GraspPlaces:
        def __init__(self) -> None:
            self.outcomes: dict[str, Counter] = {"fingers_on_tops": Counter(), "fingers_clear": Counter()}
            self.kind: str | None = None
            self.draw: str | None = None
            self.case: str | None = None
            self.offsets: dict[int, np.ndarray] = {}  # each object's centre from the target's, mm, at the grasp
            self.grasp_xy = np.zeros(2)  # where the grasp closes, from the target's centre, mm
            self.q = self.near_goal_q = 0.0
            # case -> held neighbour -> per grasp: its offset (3), the grasp from goal and from it (mm), Q, best Q near the goal
            self.neighbours: dict[str, dict[int, list[np.ndarray]]] = {}
            # case -> outcome -> per grasp: (the goal's turn while the fingers closed, the closing line from square to its face), degrees
            self.at_close: dict[str, dict[str, list[tuple[float, float]]]] = {}
            self.closing: dict = {}

        def before(self, env, heightmap, feasible, action) -> None:
            d = action.decision
            grasp_q = None
            if self.draw is not None:
                _, grasp_q = agent.q_maps(heightmap, push=False)
                first_decisions.append((self.draw, heightmap, grasp_q.max(axis=0), d))
                self.draw = None
            self.kind, self.closing = None, {}
            env.sim.arm.__dict__.pop("close_gripper", None)  # a watch left by a grasp that never closed
            if d.primitive != Primitive.GRASP:
                return
            clear = pads_clear(heightmap, cfg.heightmap.resolution_m, agent.rotations, cfg.primitive.grasp_depth_m,
                               OCCUPIED_M)[d.rotation, d.row, d.col]
            self.kind = "fingers_clear" if clear else "fingers_on_tops"
            at = {o.id: o.pose[:3, 3] for o in env.sim.objects()}
            self.offsets = {i: (p - at[env.target_id]) * 1000 for i, p in at.items()} if env.target_id in at else {}
            if self.offsets:
                x, y, _, yaw = env.pose_of(*action.as_env_action())
                self._watch_close(env, yaw)
                self.grasp_xy = (np.array([x, y]) - at[env.target_id][:2]) * 1000
                if grasp_q is None:
                    _, grasp_q = agent.q_maps(heightmap, push=False)
                n, r = heightmap.shape[0], int(NEAR_GOAL_M / cfg.heightmap.resolution_m)
                self.q, self.near_goal_q = d.q_value, float(grasp_q[:, n // 2 - r:n // 2 + r + 1, n // 2 - r:n // 2 + r + 1].max())

        def _watch_close(self, env, yaw: float) -> None:
            """Keep the goal's orientation before the grasp and when the fingers have closed."""
            arm, goal = env.sim.arm, env.target_id
            pose = lambda: next(o.pose[:3, :3] for o in env.sim.objects() if o.id == goal)  # noqa: E731
            before, close = pose(), arm.close_gripper
            face = np.arctan2(before[1, 0], before[0, 0])
            off = np.degrees(yaw - face) % 90.0
            self.closing["yaw_from_face_deg"] = float(min(off, 90.0 - off))

            def watched() -> bool:
                detected = close()
                turn = before.T @ pose()
                self.closing["turn_deg"] = float(np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))))
                arm.close_gripper = close
                return detected

            arm.close_gripper = watched

        def after(self, info) -> None:
            if self.kind:
                self.outcomes[self.kind][info["grasp_outcome"]] += 1
            if "turn_deg" in self.closing:
                self.at_close.setdefault(self.case, {}).setdefault(info["grasp_outcome"], []).append(
                    (self.closing["turn_deg"], self.closing["yaw_from_face_deg"]))
            held = info.get("held_id")
            if info["grasp_outcome"] == "held_neighbour" and held in self.offsets:
                offset = self.offsets[held]
                self.neighbours.setdefault(self.case, {}).setdefault(int(held), []).append(np.r_[
                    offset, np.hypot(*self.grasp_xy), np.hypot(*(self.grasp_xy - offset[:2])), self.q, self.near_goal_q])

    places = GraspPlaces()
    completed: Counter = Counter()
    grasps = held = 0
    for seed, scene in jobs:
        # case_jobs numbers a perturbed trial CASE_TRIAL_SEEDS * case + trial, an unperturbed case by its index
        case, trial = divmod(seed, CASE_TRIAL_SEEDS) if args.trials > 1 else (seed, 0)
        if case not in args.cases:
            continue
        places.draw = files[case].name if trial == 0 else None
        places.case = files[case].name
        record = run_episode(env, agent, seed=seed, scene=scene, observer=places)
        completed[files[case].name] += record.success
        grasps, held = grasps + record.grasps, held + record.grasps_held_target
    result = {"policy": str(args.policy), "trials": args.trials, "cases": [files[c].name for c in args.cases],
              "finger_mask": args.finger_mask, "grasp_on_target": args.grasp_on_target, "completed": dict(completed),
              "goal_grasp_success": held / max(1, grasps), "grasps": {k: dict(v) for k, v in places.outcomes.items()},
              # which neighbour a grasp held, how often, and where it lay from the goal (median, mm)
              "goal_at_close": {case: {outcome: {"grasps": len(v), "turn_deg_median": round(float(np.median([t for t, _ in v])), 1),
                                                 "yaw_from_face_deg_median": round(float(np.median([y for _, y in v])), 1)}
                                       for outcome, v in sorted(by_outcome.items())}
                                for case, by_outcome in places.at_close.items()},
              "settings": args.set,
              "held_neighbours": {case: {str(i): _neighbour_summary(np.array(v)) for i, v in sorted(by_id.items())}
                                     for case, by_id in places.neighbours.items()}}
    print(json.dumps(result, indent=2))
    if args.json:
        write_json(args.json, result)
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, len(first_decisions), figsize=(3.2 * len(first_decisions), 6.4), squeeze=False)
        for i, (name, heightmap, q_max, d) in enumerate(first_decisions):
            axes[0, i].imshow(heightmap * 1000, cmap="viridis")
            axes[0, i].set_title(f"{name}\nheightmap (mm)", fontsize=8)
            axes[1, i].imshow(q_max, cmap="magma")
            axes[1, i].set_title(f"grasp Q, max over rotations\nchosen: {Primitive(d.primitive).name.lower()}", fontsize=8)
            for ax in axes[:, i]:
                ax.plot(d.col, d.row, "c+", ms=14, mew=2)
                ax.set_xticks([]), ax.set_yticks([])
        fig.tight_layout()
        args.png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.png, dpi=90)


def _neighbour_summary(rows) -> dict:
    """Medians of one held neighbour's grasps (rows of :class:`GraspPlaces`' ``neighbours``)."""
    median = np.median(rows, axis=0)
    return {"grasps": len(rows), "offset_from_goal_mm": median[:3].round(1).tolist(),
            "grasp_from_goal_mm": round(float(median[3]), 1), "grasp_from_neighbour_mm": round(float(median[4]), 1),
            "q": round(float(median[5]), 3), "best_q_near_goal": round(float(median[6]), 3)}


if __name__ == "__main__":
    main()
