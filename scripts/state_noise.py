"""How the state reads bare surface, a lone target and clutter under depth noise (docs/state.md).

    MUJOCO_GL=egl .venv/bin/python scripts/state_noise.py --objects suspension [--scenes 5]
        [--resolution 1280x720] [--json FILE]

For ``--scenes`` calibration scenes (seeds 900,000 + i, as ``calibrate-entropy``) it captures the
wrist camera's depth of the target alone, of the same surface with the target taken out, and of the
target in clutter, perfect and through each noise model (``world.depth_noise``), at the set's camera
resolution or at ``--resolution`` (a real frame's). Each depth image becomes a heightmap two ways: the
package's (mean of a cell's returns, 3x3 median over known cells) and the first versions' (the highest
return per cell, no filter; computed here for comparison). Printed and written per way and model: the
entropy range of each kind of scene, the bare surface's share of cells above the 2 mm occupancy cut,
the share of unknown cells, and the per-pixel depth noise at capture height.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def highest_return(points, grid, surface_z, surface):
    """The first versions' heightmap: the highest point per cell above the surface; empty cells 0."""
    import numpy as np

    n = grid.pixels
    row, col = grid.world_to_pixel(points[:, 0], points[:, 1])
    height = points[:, 2] - surface_z
    keep = (row >= 0) & (row < n) & (col >= 0) & (col < n) & (height > 0)
    if surface is not None:
        keep &= surface.contains(points[:, 0], points[:, 1])
    heightmap = np.zeros(n * n, np.float32)
    np.maximum.at(heightmap, row[keep] * n + col[keep], height[keep].astype(np.float32))
    return heightmap.reshape(n, n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="suspension")
    parser.add_argument("--scenes", type=int, default=5)
    parser.add_argument("--resolution", help="WIDTHxHEIGHT of the wrist camera (default: the set's)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    os.environ["STABLEGRASP_SCENE_CACHE"] = "off"

    import numpy as np

    from stablegrasp.cli.calibrate_entropy import CALIBRATION_SEED_BASE
    from stablegrasp.config import load_config
    from stablegrasp.geometry.entropy import heightmap_entropy
    from stablegrasp.geometry.heightmap import HeightmapGrid, depth_to_world
    from stablegrasp.policy.selection import OCCUPIED_M
    from stablegrasp.world.cell import wrist_intrinsics
    from stablegrasp.world.depth_noise import MODELS, apply_depth_noise
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects)
    if args.resolution:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
        cfg = cfg.replace(**{"camera.width": width, "camera.height": height})
    intrinsics = wrist_intrinsics(cfg)
    sim = SimCell(cfg)
    rng = np.random.default_rng(0)
    models = ("clean", *MODELS)
    ways = ("package", "highest_return")
    entropy = {(w, m, k): [] for w in ways for m in models for k in ("bare", "alone", "clutter")}
    bare_stats = {(w, m): [] for w in ways for m in models}
    for i in range(args.scenes):
        captures = {}
        for phase in ("alone", "clutter"):
            scene = make_scene(cfg, CALIBRATION_SEED_BASE + i, phase)
            sim.load_scene(scene)
            centre = sim.object_xy(scene.target_id)
            _, captures[phase], pose = sim.capture_heightmap(centre)
            captures[phase] = (captures[phase], pose, HeightmapGrid(cfg.heightmap, centre))
            if phase == "alone":
                sim.remove_object(scene.target_id)
                _, depth, pose = sim.capture_heightmap(centre)
                captures["bare"] = (depth, pose, HeightmapGrid(cfg.heightmap, centre))
        for kind, (depth, pose, grid) in captures.items():
            for model in models:
                noisy = depth if model == "clean" else apply_depth_noise(depth, rng, model)
                points = depth_to_world(noisy, intrinsics, pose)
                for way in ways:
                    if way == "package":
                        hm = grid.from_world_points(points, sim.surface_z, sim.surface_bounds)
                    else:
                        hm = highest_return(points, grid, sim.surface_z, sim.surface_bounds)
                    entropy[(way, model, kind)].append(heightmap_entropy(hm, cfg.entropy))
                    if kind == "bare":
                        known = np.isfinite(hm)
                        bare_stats[(way, model)].append(((hm[known] > OCCUPIED_M).mean(), 1 - known.mean()))
    capture_z = cfg.camera.capture_height_m
    results = []
    for way in ways:
        for model in models:
            m = MODELS.get(model)
            over, unknown = np.mean(bare_stats[(way, model)], axis=0)
            row = {"heightmap": way, "noise": model,
                   "pixel_noise_mm": None if m is None else round(1000 * (m.noise_a_m + m.noise_b * capture_z
                                                                         + m.noise_c_per_m * capture_z ** 2), 2),
                   "bare_over_2mm": round(float(over), 4), "bare_unknown": round(float(unknown), 4)}
            for kind in ("bare", "alone", "clutter"):
                values = entropy[(way, model, kind)]
                row[f"{kind}_nats"] = [round(float(min(values)), 3), round(float(max(values)), 3)]
            results.append(row)
            print(f"{way:15s} {model:6s} bare>2mm {row['bare_over_2mm']:6.1%} unknown {row['bare_unknown']:6.1%}  "
                  f"H bare {row['bare_nats']}  alone {row['alone_nats']}  clutter {row['clutter_nats']}", flush=True)
    if args.json:
        from stablegrasp import __version__
        from stablegrasp.storage import write_json

        write_json(args.json, {"objects": cfg.name, "camera": [cfg.camera.width, cfg.camera.height],
                               "scenes": args.scenes, "threshold": cfg.entropy.threshold,
                               "results": results, "version": __version__})


if __name__ == "__main__":
    main()
