"""`stablegrasp record`: the simulated wrist camera's captures of seeded scenes, as a recording.

    stablegrasp record --objects SET --seeds 0-9 --out DIR [--phase {clutter,alone}]
                       [--policy pretrained|RUN_DIR|FILE [--method ours|vpg]] [--overview]

Per seed: the scene (from the scene cache, as the env loads it), the wrist camera above the target as
the env captures it, and one frame of :mod:`stablegrasp.recording` with the depth, the camera pose,
the target's (x, y) and the seed. With ``--policy`` each frame also holds the greedy decision on the
simulator's own heightmap, which ``stablegrasp real run --replay DIR`` then checks it reproduces from
the depth alone: the real cell's path against the simulator's.

With ``--overview`` each frame is the wrist camera's overview instead (colour and depth at the colour
image's size, :class:`~stablegrasp.task.sim_workcell.WristOverview`), and ``DIR/appearance/`` holds
the cell taught as ``stablegrasp real teach`` teaches a real one: ``real run --replay DIR --target
CLASS`` then finds the class in each frame as the real cell would.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stablegrasp.cli.checks import check_seed
from stablegrasp.errors import UserError

MAX_SCENES = 10_000


def register(sub: argparse._SubParsersAction) -> None:
    from stablegrasp.world.scenes import PHASES

    p = sub.add_parser("record", help="record the simulated wrist camera's captures of seeded scenes")
    p.add_argument("--objects", required=True, help="object set name")
    p.add_argument("--seeds", required=True, help="scene seeds: 0-9, 3 or 0,4,7-9")
    p.add_argument("--phase", choices=PHASES, default="clutter", help="clutter (default) or the target alone")
    p.add_argument("--policy", help="also record the greedy decision of pretrained, a run directory or a weights file")
    p.add_argument("--method", choices=("ours", "vpg"), default="ours", help="whose pretrained weights (default ours)")
    p.add_argument("--overview", action="store_true",
                   help="record the wrist camera's taught overview, colour and depth, for `real run --replay --target CLASS`")
    p.add_argument("--out", required=True, type=Path, help="new folder for the recording")
    p.set_defaults(func=run)


def parse_seeds(text: str) -> list[int]:
    """``0-9``, ``3`` or ``0,4,7-9`` -> the seeds in that order; a UserError for anything else."""
    seeds: list[int] = []
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            first, last = int(low), int(high if dash else low)
        except ValueError:
            raise UserError(f"--seeds {text!r}: expected seeds such as 0-9, 3 or 0,4,7-9") from None
        if first > last:
            raise UserError(f"--seeds {text!r}: the range {part.strip()} runs backwards")
        for seed in (first, last):
            check_seed(seed)
        if len(seeds) + last - first + 1 > MAX_SCENES:
            raise UserError(f"--seeds {text!r}: at most {MAX_SCENES} scenes")
        seeds += range(first, last + 1)
    return seeds


def seeds_type(text: str) -> list[int]:
    """:func:`parse_seeds` as argparse's ``type=`` (the scripts' parsers): a bad value is argparse's
    one-line error and exit 2."""
    try:
        return parse_seeds(text)
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from stablegrasp.cli.decision import decide, recorded
    from stablegrasp.config import OBJECT_SETS, load_config
    from stablegrasp.geometry.heightmap import HeightmapGrid
    from stablegrasp.perception.teaching import write_appearance
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.recording import Header, RecordingWriter
    from stablegrasp.storage import check_output
    from stablegrasp.task.sim_workcell import WristOverview
    from stablegrasp.world.scene_cache import SceneCache
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config(args.objects, args.set)
    if args.objects not in OBJECT_SETS:  # a recording names its set; a settings file's changes would be lost
        raise UserError(f"--objects {args.objects}: give a set name ({', '.join(OBJECT_SETS)}) and changes with --set")
    seeds = parse_seeds(args.seeds)
    check_output(args.out, "--out", folder=True)
    RecordingWriter.check_new(args.out)
    if args.overview and args.policy is not None:
        raise UserError("--overview records what perception sees, not a decision: leave out --policy")
    agent = None if args.policy is None else Agent.load(resolve_policy(args.policy, cfg.name, args.method), cfg)
    sim = SimCell(cfg, render_side=args.overview)
    overview = None
    intrinsics = sim.camera.intrinsics
    if args.overview:
        overview = WristOverview(sim)  # taught on the empty cell, before any recorded scene
        intrinsics = overview.intrinsics
    cache = SceneCache.from_environment()
    source = {"kind": "simulation", "phase": args.phase, "view": "overview" if args.overview else "target"}
    writer = RecordingWriter(args.out, Header(cfg.name, intrinsics, sim.surface_z, sim.surface_bounds, source,
                                              tuple(args.set)))
    if overview is not None:
        write_appearance(args.out / "appearance", overview.appearance)
    for seed in seeds:
        if cache is not None:
            scene = cache.load_scene(sim, seed, args.phase)
        else:
            scene = make_scene(cfg, seed, args.phase)
            sim.load_scene(scene)
        centre = sim.object_xy(scene.target_id)
        decision, rgb = None, None
        if overview is not None:
            depth, rgb, world_T_camera = overview.capture_rgbd(sim)
        else:
            heightmap, depth, world_T_camera = sim.capture_heightmap(centre)
        if agent is not None:
            grid = HeightmapGrid(cfg.heightmap, centre)
            decision = recorded(*decide(agent, heightmap, grid, sim.surface_z, sim.surface_bounds))
        frame = writer.add(depth, world_T_camera, target_xy=centre, rgb=rgb, scene_seed=seed, decision=decision)
        chose = "" if decision is None else f", {decision.primitive} at ({decision.row}, {decision.col}) k={decision.rotation}"
        print(f"seed {seed}: target {scene.target_id} at ({centre[0]:.3f}, {centre[1]:.3f}) m{chose} -> {args.out / frame.depth}")
    print(f"recorded {len(seeds)} scene(s) -> {args.out / 'recording.json'}")
    return 0
