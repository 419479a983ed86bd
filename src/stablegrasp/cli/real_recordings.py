"""`stablegrasp real record` (frames of the wrist camera into a recording) and `real run --replay`
(the heightmap and the policy's decision on every recorded frame, with no device)."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from stablegrasp.cli.checks import check_range
from stablegrasp.cli.real_cell import (
    NoGripper,
    _axis_on_surface,
    _camera_line,
    _check_target_xy,
    _hardware_errors_are_user_errors,
)
from stablegrasp.errors import UserError
from stablegrasp.storage import write_json

if TYPE_CHECKING:  # imported where used: `stablegrasp real check` should not wait for torch
    from stablegrasp.config import ObjectSetConfig
    from stablegrasp.geometry.heightmap import HeightmapGrid, Intrinsics
    from stablegrasp.recording import Frame, Recording
    from stablegrasp.task.views import TaughtView

MAX_FRAMES = 10_000


@_hardware_errors_are_user_errors
def run_record(args: argparse.Namespace) -> int:
    """`real record`: frames of the wrist camera, with its pose when the cell is calibrated. Opens
    the camera, and the arm only for the pose (the flange through the hand-eye transform); never the
    gripper. Without a hand-eye file the frames have no pose: a replay refuses them."""
    from stablegrasp.hardware.cell_config import load_cell_config
    from stablegrasp.hardware.handeye import load_hand_eye
    from stablegrasp.hardware.realsense import RealSenseCamera
    from stablegrasp.hardware.ur_arm import URArm
    from stablegrasp.recording import INDEX, Header, RecordingWriter
    from stablegrasp.storage import check_output

    cfg = load_cell_config(args.config)
    check_range("--frames", args.frames, 1, MAX_FRAMES)
    _check_target_xy(args.target_xy)
    check_output(args.out, "--out", folder=True)
    RecordingWriter.check_new(args.out)
    hand_eye = cfg.path(cfg.hand_eye_file)
    calibrated = hand_eye.is_file()
    with contextlib.ExitStack() as stack:
        if calibrated:
            flange_T_camera = load_hand_eye(hand_eye)
            arm = URArm.connect(cfg.robot, NoGripper("real record"))
            stack.callback(arm.disconnect)
            camera = RealSenseCamera(cfg.camera, arm.flange_pose, flange_T_camera)
        else:
            camera = RealSenseCamera(cfg.camera, lambda: np.eye(4), np.eye(4))
            print(f"no hand-eye file {hand_eye} yet: the frames get no camera pose, which a replay needs "
                  "(run `stablegrasp real calibrate`)")
        stack.callback(camera.stop)
        print(_camera_line(camera))
        c = camera.info
        source = {"kind": "realsense", "name": c.name, "serial": c.serial, "firmware": c.firmware,
                  "sdk_version": c.sdk_version, "depth_unit_m": c.depth_scale_m, "align_to": cfg.camera.align_to,
                  "hand_eye": str(hand_eye) if calibrated else None}
        writer = RecordingWriter(args.out, Header(cfg.objects, camera.intrinsics, cfg.surface_z_m,
                                                  cfg.surface_bounds, source))
        for i in range(args.frames):
            depth, rgb = camera.capture_rgbd()
            pose = camera.pose() if calibrated else None  # the arm holds still while recording
            frame = writer.add(depth, pose, target_xy=args.target_xy, rgb=rgb)
            where = "" if pose is None else f", camera at {np.round(pose[:3, 3], 3).tolist()} m"
            print(f"frame {i}: {(depth > 0).mean() * 100:.1f}% valid depth{where} -> {args.out / frame.depth}")
    print(f"recorded {args.frames} frame(s) -> {args.out / INDEX}")
    return 0


def _check_in_view(xy: tuple[float, float], surface_z_m: float, intrinsics: Intrinsics, world_T_camera: np.ndarray,
                   where: str) -> None:
    """UserError unless world (x, y) on the work surface lies in the camera's image: a heightmap
    centred off the image would hold nothing the camera saw."""
    from stablegrasp.geometry.heightmap import project_to_image

    (u,), (v,), (z,) = project_to_image(np.array([xy[0], xy[1], surface_z_m]), intrinsics, world_T_camera)
    at = f"({xy[0]:.3f}, {xy[1]:.3f}) m"
    if z <= 0:
        raise UserError(f"{where}: the heightmap's centre {at} lies behind the camera")
    if not (-0.5 <= u < intrinsics.width - 0.5 and -0.5 <= v < intrinsics.height - 0.5):
        raise UserError(f"{where}: the heightmap's centre {at} is outside the camera's view (pixel "
                        f"({u:.0f}, {v:.0f}) of {intrinsics.width}x{intrinsics.height}): nothing around it was seen")


def frame_heightmap(recording: Recording, frame: Frame, objects: ObjectSetConfig,
                    target_xy: Sequence[float] | None = None) -> tuple[np.ndarray, HeightmapGrid, str]:
    """(heightmap, grid, what it is centred on) of a recorded frame, built as `real run` builds one
    from the camera: centred on ``target_xy`` if given, else on the frame's target, else where the
    optical axis meets the work surface. A UserError naming the frame for a frame without a pose,
    a centre off the image, or depth that holds nothing or is not in metres."""
    from stablegrasp.geometry.heightmap import HeightmapGrid
    from stablegrasp.hardware.wrist_view import wrist_heightmap

    h, where = recording.header, str(recording.folder / frame.depth)
    pose = frame.world_T_camera
    if pose is None:
        raise UserError(f"{where}: the frame has no camera pose (recorded without a hand-eye calibration)")
    if target_xy is not None:
        centre, centred_on = (float(target_xy[0]), float(target_xy[1])), "--target-xy"
    elif frame.target_xy is not None:
        centre, centred_on = frame.target_xy, "target"
    else:
        centre, centred_on = _axis_on_surface(pose, h.surface_z_m), "optical axis"
    _check_in_view(centre, h.surface_z_m, h.intrinsics, pose, where)
    grid = HeightmapGrid(objects.heightmap, centre)
    depth = recording.depth_m(frame)
    try:
        hm = wrist_heightmap(depth, h.intrinsics, pose, grid, h.surface_z_m, h.surface_bounds,
                             objects.camera.min_range_m)
    except UserError as exc:  # the depth checks' message names no file
        raise UserError(f"{where}: {exc}") from None
    return hm, grid, centred_on


def class_target(recording: Recording, frame: Frame, view: TaughtView, target: str) -> tuple[float, float] | None:
    """Where the taught overview ``view`` puts ``target`` in a recorded overview frame: the part of that
    class nearest the work surface's centre, as the task planner picks it; None when none is seen. A
    UserError naming the frame for one without colour or pose, or from another pose than the taught one."""
    from stablegrasp.task.planner import nearest_first

    where = str(recording.folder / frame.depth)
    rgb = recording.rgb(frame)
    if rgb is None or frame.world_T_camera is None:
        raise UserError(f"{where}: a class target needs each frame's colour image and camera pose")
    try:
        detections = view.look(rgb, recording.header.intrinsics, frame.world_T_camera, recording.header.surface_z_m)
    except UserError as exc:
        raise UserError(f"{where}: {exc}") from None
    seen = nearest_first([d for d in detections if d.class_name == target])
    return seen[0].center_xy if seen else None


def run_replay(args: argparse.Namespace) -> int:
    """`real run --replay DIR`: each frame of a recording through the heightmap, the entropy and the
    policy, as the cell's run would; with ``--target CLASS``, through perception first, the heightmap
    centred on the class's part nearest the centre. Writes the decision images and replay.json. No device."""
    from dataclasses import asdict

    from stablegrasp.cli.decision import decide, describe, recorded, save_decision_image
    from stablegrasp.config import load_config
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.recording import read_recording
    from stablegrasp.storage import check_output
    from stablegrasp.task.real_workcell import class_target_view

    for given, flag in ((args.config is not None, "--config"), (args.dry_run, "--dry-run")):
        if given:
            raise UserError(f"--replay decides on a recording and opens no device: leave out {flag} (the recording "
                            "holds the object set, the camera and the work surface)")
    _check_target_xy(args.target_xy)
    recording = read_recording(args.replay)
    h = recording.header
    objects = load_config(h.object_set, h.overrides)
    check_output(args.out, "--out", folder=True)
    weights = resolve_policy(args.policy, objects.name, args.method)
    centres: list[tuple[float, float] | None] = [args.target_xy] * len(recording.frames)
    view = None
    if args.target is not None:
        view = class_target_view(args.target, objects, args.appearance or args.replay / "appearance")
        centres = [class_target(recording, f, view, args.target) for f in recording.frames]
    # Every frame's heightmap first: a bad frame stops the replay before the policy loads.
    heightmaps = [None if args.target is not None and c is None else frame_heightmap(recording, f, objects, c)
                  for f, c in zip(recording.frames, centres)]
    agent = Agent.load(weights, objects)
    args.out.mkdir(parents=True, exist_ok=True)
    rows, compared = [], []  # compared: per frame with a recorded decision, whether the replay agrees
    for i, (frame, made) in enumerate(zip(recording.frames, heightmaps)):
        if made is None:
            print(f"frame {i}: no {args.target} seen")
            rows.append({"frame": i, "depth": frame.depth, "scene_seed": frame.scene_seed, "centre_xy": None,
                         "centred_on": f"no {args.target} seen", "recorded_target_xy": frame.target_xy,
                         "decision": None, "image": None, "recorded_decision": None, "agrees": None})
            continue
        hm, grid, centred_on = made
        if args.target is not None:
            centred_on = args.target
        action, pose = decide(agent, hm, grid, h.surface_z_m, h.surface_bounds)
        decision = recorded(action, pose)
        image = f"decision_{i:04d}.png"
        save_decision_image(args.out / image, agent, hm, action)
        then = frame.decision
        agrees = None if then is None else (then.primitive, then.rotation, then.row, then.col) == (
            decision.primitive, decision.rotation, decision.row, decision.col)
        note = ""
        if agrees is not None:
            compared.append(agrees)
            note = f" ({'as' if agrees else 'NOT as'} recorded)"
        print(f"frame {i}: {describe(decision, agent.rule.threshold)}{note}")
        rows.append({"frame": i, "depth": frame.depth, "scene_seed": frame.scene_seed, "centre_xy": grid.center,
                     "centred_on": centred_on, "recorded_target_xy": frame.target_xy, "decision": asdict(decision),
                     "image": image, "recorded_decision": None if then is None else asdict(then), "agrees": agrees})
    report = {"recording": str(args.replay), "object_set": objects.name, "source": h.source, "policy": str(weights),
              "method": agent.method.name, "entropy_threshold": agent.rule.threshold, "target_class": args.target,
              "classes_by": view.classes_by if view else None, "frames": rows,
              "agreed_with_recorded": sum(compared), "recorded_decisions": len(compared)}
    write_json(args.out / "replay.json", report)
    agreed = f", {sum(compared)} of {len(compared)} as recorded" if compared else ""
    print(f"replay: {len(rows)} frame(s){agreed} -> {args.out / 'replay.json'}")
    return 0
