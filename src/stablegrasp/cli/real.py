"""`stablegrasp real {check,calibrate,teach,record,run}`: the pipeline on a real UR + Robotiq 2F-85 + RealSense cell.

    stablegrasp real check     --config cell.yaml [--camera-only] [--out DIR]
    stablegrasp real calibrate --config cell.yaml [--recorded VIEWS_YAML] [--method M] [--out DIR]
    stablegrasp real teach     --config cell.yaml (--empty | --class NAME)
    stablegrasp real record    --config cell.yaml --out DIR [--frames N] [--target-xy X Y]
    stablegrasp real run       --config cell.yaml [--dry-run] [--target CLASS | --target-xy X Y]
                               [--policy pretrained|RUN_DIR|FILE] [--method ours|vpg] [--out DIR]
    stablegrasp real run       --replay DIR [--target CLASS [--appearance DIR] | --target-xy X Y]
                               [--policy ...] [--method ...] [--out DIR]

A device that cannot be reached, a safety stop or a refused motion ends the command with one line on
stderr and exit code 2. ``run`` is the task planner on the cell
(:class:`~stablegrasp.task.real_workcell.RealWorkcell`), on the target's place (``--target-xy``) or
on a class (``--target CLASS``) that perception finds in the wrist camera's overview once ``teach``
has recorded the empty cell and each class's colour (:mod:`stablegrasp.perception.teaching`).
``run --replay`` reads a recording (:mod:`stablegrasp.recording`) instead of the cell and opens no
device, so it takes no ``--config``: the recording carries the object set, the camera and the work
surface; with ``--target CLASS`` each frame, an overview's, is perceived against the taught cell
first. See docs/real-cell.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stablegrasp.cli.real_cell import run_calibrate, run_check, run_demo, run_teach
from stablegrasp.cli.real_recordings import MAX_FRAMES, run_record, run_replay
from stablegrasp.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    real = sub.add_parser("real", help="check, calibrate and run a real UR + Robotiq + RealSense cell")
    actions = real.add_subparsers(dest="action", required=True, parser_class=type(real))

    check = actions.add_parser("check", help="connect to each device, report it, save one heightmap PNG")
    check.add_argument("--camera-only", action="store_true",
                       help="open the wrist camera alone: depth units, the work surface's distance, tilt and noise")
    check.set_defaults(func=run_check)

    calibrate = actions.add_parser("calibrate", help="eye-in-hand calibration with a ChArUco board")
    calibrate.add_argument("--recorded", type=Path, help="solve from recorded views (views.yaml) instead of moving")
    calibrate.add_argument("--method", default="auto", help="auto (best residual) or tsai|park|horaud|andreff|daniilidis")
    calibrate.set_defaults(func=run_calibrate)

    teach = actions.add_parser("teach", help="teach perception the empty cell, then each class's colour")
    what = teach.add_mutually_exclusive_group(required=True)
    what.add_argument("--empty", action="store_true", help="the empty cell, from the overview (first, and after the "
                                                           "camera, its mode or the hand-eye calibration changed)")
    what.add_argument("--class", dest="class_name", metavar="NAME",
                      help="one part of this class alone on the work surface (again with it lying other ways: the "
                           "class keeps its most saturated colour)")
    teach.set_defaults(func=run_teach)

    record = actions.add_parser("record", help="record wrist camera frames (depth, colour, pose) for replay")
    record.add_argument("--frames", type=int, default=1, help=f"how many frames (1..{MAX_FRAMES}, default 1)")
    record.add_argument("--target-xy", nargs=2, type=float, metavar=("X", "Y"), help="target centre, world metres")
    record.set_defaults(func=run_record)

    demo = actions.add_parser("run", help="the grasping pipeline on the real cell, or on a recording")
    demo.add_argument("--dry-run", action="store_true", help="plan, check and print every motion, never move the arm")
    demo.add_argument("--replay", type=Path, metavar="DIR",
                      help="decide on each frame of a recording instead of the cell: no device, no --config")
    target = demo.add_mutually_exclusive_group()
    target.add_argument("--target", metavar="CLASS", help="target class, found by perception")
    target.add_argument("--target-xy", nargs=2, type=float, metavar=("X", "Y"),
                        help="target centre, world metres (with --replay: instead of each frame's own)")
    demo.add_argument("--appearance", type=Path, metavar="DIR",
                      help="with --replay and --target CLASS: the taught cell (default DIR/appearance of the recording)")
    demo.add_argument("--policy", default="pretrained", help="pretrained, a run directory or a weights file")
    demo.add_argument("--method", default="ours", choices=("ours", "vpg"))
    demo.set_defaults(func=_run)

    for p in (check, calibrate, teach, record, demo):
        # run takes --config or --replay (checked in run_demo: argparse cannot say "one of, unless")
        p.add_argument("--config", required=p is not demo, type=Path, help="the cell's settings (cell.yaml)")
    for p in (check, calibrate, demo):
        p.add_argument("--out", type=Path, default=Path("real_out"), help="folder for images and reports")
    record.add_argument("--out", type=Path, required=True, help="new folder for the recording")


def _run(args: argparse.Namespace) -> int:
    """`real run`: on the cell's devices, or on a recording with ``--replay``."""
    if args.appearance is not None and (args.replay is None or args.target is None):
        raise UserError("--appearance names the taught cell for a replay's class target: give --replay DIR and --target CLASS "
                        "(on the cell, real run reads the cell's appearance_dir)")
    return (run_replay if args.replay is not None else run_demo)(args)
