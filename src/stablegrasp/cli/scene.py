"""`stablegrasp scene`: show a scene as the system sees it, side view beside the target's heightmap.

    stablegrasp scene --objects SET [--seed S] [--phase {clutter,alone}]
                      [--case FILE [--mesh-dir DIR] [--goals FILE]] --save PNG [--json FILE]

The scene is generated from the seed (or read from a VPG case file), loaded into the simulated cell
and settled; the PNG shows the side camera's image and the wrist camera's heightmap around the target
(world x to the right, world y up, heights in mm). ``--json`` writes every object's id, class and
settled world pose (position in metres, quaternion w x y z) with the target id.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from stablegrasp import __version__
from stablegrasp.cli.checks import check_seed
from stablegrasp.config import config_to_dict, load_config
from stablegrasp.errors import UserError
from stablegrasp.storage import write_json


def register(sub: argparse._SubParsersAction) -> None:
    from stablegrasp.world.scenes import PHASES

    p = sub.add_parser("scene", help="render a scene's side view and its target heightmap")
    p.add_argument("--objects", required=True, help="object set name or settings YAML")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--phase", choices=PHASES, default="clutter", help="clutter (default) or the target alone")
    p.add_argument("--case", type=Path, help="a VPG test-case file instead of a generated scene (--objects blocks)")
    p.add_argument("--mesh-dir", type=Path, help="folder of the block meshes (default: the shipped VPG blocks)")
    p.add_argument("--goals", type=Path, help="goals.json naming each case's target (default: line 0)")
    p.add_argument("--save", required=True, type=Path, help="PNG to write")
    p.add_argument("--json", type=Path, help="also write the objects' ids, classes and poses here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stablegrasp.geometry.entropy import heightmap_entropy
    from stablegrasp.world.objects.blocks import DEFAULT_MESH_DIR
    from stablegrasp.world.scenes import load_vpg_case, make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects, args.set)
    from stablegrasp.storage import check_output

    if args.save.suffix.lower() != ".png":
        raise UserError(f"--save {args.save}: give a .png file name")
    check_output(args.save, "--save")
    check_output(args.json, "--json")
    check_seed(args.seed)
    if args.mesh_dir is not None and cfg.name != "blocks":
        raise UserError(f"--mesh-dir holds VPG block meshes: use --objects blocks, not {args.objects}")
    if args.case is not None:
        if cfg.name != "blocks":
            raise UserError(f"--case holds VPG blocks: use --objects blocks, not {args.objects}")
        scene = load_vpg_case(args.case, args.mesh_dir or DEFAULT_MESH_DIR, args.goals)
    else:
        if args.goals is not None:
            raise UserError("--goals applies to --case only")
        scene = make_scene(cfg, args.seed, args.phase, mesh_dir=args.mesh_dir)

    sim = SimCell(cfg, render_side=True)
    sim.load_scene(scene)
    side = sim.render_side()  # before the capture moves the arm over the scene
    centre = sim.object_xy(scene.target_id)
    heightmap, _, _ = sim.capture_heightmap(centre)
    entropy = heightmap_entropy(heightmap, cfg.entropy)
    objects = sim.objects()
    target_class = next(o.class_name for o in objects if o.id == scene.target_id)
    _figure(args.save, side, heightmap, centre, cfg.heightmap.size_m, f"{cfg.name}: target {scene.target_id} ({target_class})", entropy)
    print(f"wrote {args.save}")

    if args.json is not None:
        report = {
            "version": __version__,
            "objects_set": cfg.name,
            "seed": None if args.case else args.seed,
            "case": str(args.case) if args.case else None,
            "target_id": scene.target_id,
            "entropy": entropy,
            "objects": [
                {
                    "id": o.id,
                    "class": o.class_name,
                    "position": o.pose[:3, 3].round(5).tolist(),
                    "quaternion": Rotation.from_matrix(o.pose[:3, :3]).as_quat(scalar_first=True).round(5).tolist(),
                }
                for o in objects
            ],
            "settings": config_to_dict(cfg),
        }
        write_json(args.json, report)
        print(f"wrote {args.json}")
    return 0


def _figure(path: Path, side: np.ndarray, heightmap: np.ndarray, centre, size_m: float, title: str, entropy: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [4, 3]})
    left.imshow(side)
    left.set_title("side camera")
    left.axis("off")
    half = size_m / 2
    # Row index grows with world y (geometry.heightmap): origin="lower" puts +y up.
    image = right.imshow(
        heightmap * 1000, origin="lower", cmap="viridis",  # unknown cells (NaN) stay blank
        extent=(centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half),
    )
    right.plot(*centre, "r+", markersize=12)
    right.set_title(f"heightmap around the target (entropy {entropy:.2f})")
    right.set_xlabel("world x (m)")
    right.set_ylabel("world y (m)")
    fig.colorbar(image, ax=right, label="height (mm)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
