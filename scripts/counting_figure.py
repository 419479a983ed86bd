"""Touching parts counted by the model's silhouettes and by the area a lone part was seen to cover.

    MUJOCO_GL=egl .venv/bin/python scripts/counting_figure.py --objects teeth --view wrist --seed 1000 \
        --out docs/teeth_counting.png

One scene, one image, perceived twice: left, each region's objects counted by the model's silhouette
area (0.8.10); right, by the area a lone part was seen to cover (0.8.11, ``View.object_areas``).
Green circles: true objects perception found (within the benchmark's match gate); red: missed; blue
crosses: detections. The panels are cropped to the objects.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="teeth")
    parser.add_argument("--view", choices=("side", "wrist"), default="wrist")
    parser.add_argument("--seed", type=int, default=1000, help="scene seed (1000-1099: perception development)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    from stablegrasp.cli.bench_perception import match_to_truth
    from stablegrasp.config import load_config
    from stablegrasp.task.sim_workcell import SideView, WristOverview
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects)
    sim = SimCell(cfg, render_side=True)
    view = WristOverview(sim) if args.view == "wrist" else SideView(sim)
    sim.load_scene(make_scene(cfg, args.seed))
    rgb, truth = view.render(sim), sim.objects()
    camera_T_world = np.linalg.inv(view.world_T_camera)
    k = view.intrinsics

    def pixel(point: np.ndarray) -> tuple[int, int]:
        c = camera_T_world @ np.append(point, 1.0)
        return int(round(k.fx * c[0] / c[2] + k.cx)), int(round(k.fy * c[1] / c[2] + k.cy))

    seen_areas = view.object_areas
    panels = []
    for label, areas in (("model silhouettes", None), ("seen areas", seen_areas)):
        view.object_areas = areas
        detections = view.detect(rgb, sim.surface_z)
        found = {i for i, _ in match_to_truth(truth, detections)}
        image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        for i, t in enumerate(truth):
            cv2.circle(image, pixel(t.pose[:3, 3]), 7, (0, 200, 0) if i in found else (0, 0, 255), 2)
        for d in detections:
            cv2.drawMarker(image, pixel(np.array([*d.center_xy, sim.surface_z])), (255, 80, 0), cv2.MARKER_CROSS, 12, 2)
        panels.append((image, f"{label}: {len(found)} of {len(truth)} found, {len(detections) - len(found)} spurious"))
    view.object_areas = seen_areas
    points = np.array([pixel(t.pose[:3, 3]) for t in truth])
    (left, top), (right, bottom) = points.min(axis=0) - 60, points.max(axis=0) + 60
    left, top = max(int(left), 0), max(int(top), 0)
    crops = []
    for image, title in panels:
        crop = cv2.copyMakeBorder(image[top:int(bottom), left:int(right)], 28, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))
        cv2.putText(crop, title, (4, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        crops.append(crop)
    cv2.imwrite(args.out, cv2.hconcat(crops))
    print(f"-> {args.out}: " + "; ".join(title for _, title in panels))


if __name__ == "__main__":
    main()
