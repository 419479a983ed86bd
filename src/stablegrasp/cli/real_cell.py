"""`stablegrasp real check|calibrate|run` on the devices of a real cell, and what the recordings share
with them (:mod:`stablegrasp.cli.real_recordings`).

Only wiring and reports here: `real run` is the task planner (:mod:`stablegrasp.task.planner`) on a
:class:`~stablegrasp.task.real_workcell.RealWorkcell`, the views and heightmaps of the wrist camera are
:mod:`stablegrasp.hardware.wrist_view`'s."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import cv2
import numpy as np

from stablegrasp.errors import UserError
from stablegrasp.hardware.cell_config import CellConfig
from stablegrasp.storage import check_output, write_json

if TYPE_CHECKING:  # imported where used: `stablegrasp real check` should not wait for torch
    from stablegrasp.task.planner import TargetReport


def _hardware_errors_are_user_errors(func):
    """Devices failing is not a bug: one line, exit 2 (HardwareError -> UserError)."""

    def wrapped(args: argparse.Namespace) -> int:
        from stablegrasp.hardware.errors import HardwareError

        try:
            return func(args)
        except HardwareError as exc:
            raise UserError(f"{type(exc).__name__}: {exc}") from None

    return wrapped


class NoGripper:
    """For commands that move the arm or read its pose and open no gripper (`real record`, `real
    teach`): nothing there may ask for one."""

    def __init__(self, command: str) -> None:
        self.command = command

    def _none(self) -> NoReturn:
        from stablegrasp.hardware.errors import HardwareError

        raise HardwareError(f"{self.command} opened no gripper")

    def open_gripper(self) -> None:
        self._none()

    def close_gripper(self) -> bool:
        self._none()

    def opening_m(self) -> float:
        self._none()

    def object_detected(self) -> bool:
        self._none()


def _needs_colour(cfg: CellConfig, what: str) -> None:
    """A UserError, before any device opens, when the camera is set to give no colour image."""
    if cfg.camera.align_to != "color":
        raise UserError(f"{what} needs the wrist camera's colour image: set camera.align_to: color "
                        f"(now {cfg.camera.align_to}) in the cell's settings")


def _heightmap_png(path: Path, heightmap: np.ndarray, max_height_m: float) -> None:
    """The heightmap, 4 pixels a cell; unknown cells grey."""
    from stablegrasp.evaluation.media import colour_map, save_png

    image = cv2.resize(colour_map(heightmap, 0.0, max_height_m, cv2.COLORMAP_VIRIDIS), None, fx=4, fy=4,
                       interpolation=cv2.INTER_NEAREST)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_png(path, image)


def _depth_png(path: Path, depth: np.ndarray) -> None:
    """A depth image (metres) as a 16-bit PNG in millimetres, as the RealSense tools write it."""
    cv2.imwrite(str(path), np.clip(depth * 1000, 0, 65535).astype(np.uint16))


def _axis_on_surface(world_T_camera: np.ndarray, surface_z_m: float) -> tuple[float, float]:
    """World (x, y) where the camera's optical axis meets the work surface (below the camera when
    the axis runs parallel to it)."""
    pose = world_T_camera
    t = (surface_z_m - pose[2, 3]) / pose[2, 2] if abs(pose[2, 2]) > 1e-6 else 0.0
    return float(pose[0, 3] + t * pose[0, 2]), float(pose[1, 3] + t * pose[1, 2])


SURFACE_TOLERANCE_M = 0.005  # a fitted work surface further than this from surface_z_m: check the hand-eye
SURFACE_TILT_DEG = 2.0  # or tilted more than this


def _surface(depth: np.ndarray, intrinsics, world_T_camera: np.ndarray):
    """The work surface fitted to a depth image's points in the frame ``world_T_camera`` maps to."""
    from stablegrasp.geometry.heightmap import depth_to_world
    from stablegrasp.geometry.plane import fit_plane

    return fit_plane(depth_to_world(depth, intrinsics, world_T_camera), towards=world_T_camera[:3, 3])


def _camera_line(camera) -> str:
    c, intr = camera.info, camera.intrinsics
    return (f"camera: {c.name} serial {c.serial}, firmware {c.firmware}, pyrealsense2 {c.sdk_version}, "
            f"depth scale {c.depth_scale_m} m, {intr.width}x{intr.height} fx {intr.fx:.1f} fy {intr.fy:.1f}")


def _check_camera(cfg: CellConfig, expected_m: float, out: Path) -> None:
    """``real check --camera-only``: the camera alone, held about ``expected_m`` above the surface."""
    from stablegrasp.geometry.heightmap import check_depth_units
    from stablegrasp.hardware.realsense import RealSenseCamera

    camera = RealSenseCamera(cfg.camera, lambda: np.eye(4), np.eye(4))
    try:
        print(_camera_line(camera))
        depth = camera.capture()
        check_depth_units(depth, expected_m)
        surface = _surface(depth, camera.intrinsics, np.eye(4))
        print(f"camera: {(depth > 0).mean() * 100:.1f}% valid depth; work surface {surface.offset * 1000:.1f} mm "
              f"from the camera, optical axis {surface.tilt_deg([0, 0, 1]):.1f} deg off its normal, "
              f"{surface.inlier_share * 100:.0f}% of the points on it, noise {surface.rms_m * 1000:.2f} mm rms")
        out.mkdir(parents=True, exist_ok=True)
        _depth_png(out / "depth.png", depth)
        print(f"saved {out / 'depth.png'} (mm)")
    finally:
        camera.stop()


@_hardware_errors_are_user_errors
def run_check(args: argparse.Namespace) -> int:
    from stablegrasp.config import load_config
    from stablegrasp.geometry.heightmap import HeightmapGrid
    from stablegrasp.hardware.cell_config import load_cell_config
    from stablegrasp.hardware.real_cell import open_cell
    from stablegrasp.hardware.wrist_view import wrist_heightmap

    check_output(args.out, "--out", folder=True)
    cfg = load_cell_config(args.config)
    objects = load_config(cfg.objects)
    if args.camera_only:
        _check_camera(cfg, objects.camera.capture_height_m, args.out)
        return 0
    with open_cell(cfg, require_hand_eye=False) as cell:
        info = cell.arm.info()
        state = cell.arm.state()
        print(f"arm: UR {cfg.robot.model} at {cfg.robot.ip}, controller {info.controller_version}, "
              f"ur-rtde {info.ur_rtde_version}, mode {info.robot_mode}, safety {info.safety_mode}")
        print(f"arm: joints {np.round(state.joints, 3).tolist()} rad, TCP {np.round(state.tcp_pose[:3, 3], 3).tolist()} m (world)")
        g = cell.gripper.status()
        print(f"gripper: Robotiq 2F-85 at {cfg.gripper_host}:{cfg.gripper.port}, activated {g.activated}, "
              f"opening {g.opening_m * 1000:.1f} mm, object {g.object_detected}, fault {g.fault}")
        print(_camera_line(cell.camera))
        args.out.mkdir(parents=True, exist_ok=True)
        depth = cell.camera.capture()
        valid = depth > 0
        print(f"camera: {valid.mean() * 100:.1f}% valid depth, median {np.median(depth[valid]) if valid.any() else 0:.3f} m")
        if not cell.calibrated:
            _depth_png(args.out / "depth.png", depth)
            print(f"no hand-eye file {cfg.path(cfg.hand_eye_file)} yet: saved {args.out / 'depth.png'} (mm), "
                  "run `stablegrasp real calibrate` for heightmaps")
            return 0
        pose = cell.camera.pose()
        centre = _axis_on_surface(pose, cfg.surface_z_m)
        grid = HeightmapGrid(objects.heightmap, centre)
        hm = wrist_heightmap(depth, cell.camera.intrinsics, pose, grid, cfg.surface_z_m, cfg.surface_bounds)
        _heightmap_png(args.out / "heightmap.png", hm, objects.entropy.max_height_m)
        print(f"heightmap: centred at {np.round(centre, 3).tolist()} m, max {np.nanmax(hm, initial=0.0) * 1000:.1f} mm, "
              f"{(np.nan_to_num(hm) > 0).mean() * 100:.1f}% occupied, {np.isnan(hm).mean() * 100:.1f}% unknown "
              f"-> {args.out / 'heightmap.png'}")
        # The surface as the hand-eye calibration places it: where the cell's settings say, and level.
        surface = _surface(depth, cell.camera.intrinsics, pose)
        height = -surface.offset / surface.normal[2] if abs(surface.normal[2]) > 1e-6 else float("inf")
        tilt = surface.tilt_deg([0, 0, 1])
        verdict = ("agrees with the hand-eye calibration"
                   if abs(height - cfg.surface_z_m) <= SURFACE_TOLERANCE_M and tilt <= SURFACE_TILT_DEG
                   else "DOES NOT agree: check the hand-eye calibration and surface_z_m")
        print(f"work surface: fitted at z = {height * 1000:.1f} mm (surface_z_m {cfg.surface_z_m * 1000:.1f} mm), "
              f"tilted {tilt:.1f} deg, noise {surface.rms_m * 1000:.2f} mm rms: {verdict}")
    return 0


@_hardware_errors_are_user_errors
def run_calibrate(args: argparse.Namespace) -> int:
    import yaml

    from stablegrasp.hardware.cell_config import load_cell_config
    from stablegrasp.hardware.handeye import calibrate_views, check_method, load_views, save_hand_eye, save_views

    check_method(args.method)
    check_output(args.out, "--out", folder=True)
    cfg = load_cell_config(args.config)
    if args.recorded:
        camera_matrix, distortion, images, flanges = load_views(args.recorded)
    else:
        from stablegrasp.hardware.real_cell import open_cell

        poses_path = cfg.path(cfg.calibration.poses_file)
        if not poses_path.is_file():
            raise UserError(f"calibration poses file not found: {poses_path} (a YAML list of 6 joint angles per pose)")
        try:
            joints = np.asarray(yaml.safe_load(poses_path.read_text()), dtype=float)
        except (yaml.YAMLError, TypeError, ValueError):
            joints = np.empty(0)
        if joints.ndim != 2 or joints.shape[1] != 6:
            raise UserError(f"{poses_path}: expected a list of poses, 6 joint angles (radians) each")
        # Checked before any device opens: the arm is about to visit every one of them.
        for i, q in enumerate(joints):
            if not cfg.robot.within_joint_limits(q):  # NaN is never within
                raise UserError(f"{poses_path}: pose {i + 1} {q.tolist()} lies outside robot.joint_lower/joint_upper")
        images, flanges = [], []
        with open_cell(cfg, require_hand_eye=False) as cell:
            for i, q in enumerate(joints):
                cell.arm.move_joints(q[None])
                cell.arm.wait(0.5)  # let the arm settle before the exposure
                images.append(cell.camera.capture_image())
                flanges.append(cell.arm.flange_pose())
                print(f"view {i + 1}/{len(joints)} recorded")
            camera_matrix, distortion = cell.camera.intrinsics.matrix(), cell.camera.distortion
        print(f"views saved to {save_views(args.out, camera_matrix, distortion, images, flanges)}")
    result, used = calibrate_views(cfg.calibration.board, camera_matrix, distortion, images, flanges,
                                   cfg.calibration.min_views, args.method)
    path = cfg.path(cfg.hand_eye_file)
    save_hand_eye(path, result, len(used))
    print(f"hand-eye ({result.method}, {len(used)} of {len(images)} views): camera at "
          f"{np.round(result.flange_T_camera[:3, 3] * 1000, 1).tolist()} mm on the flange; board spread "
          f"{result.rms_mm:.2f} mm / {result.rms_deg:.3f} deg RMS -> {path}")
    return 0


@_hardware_errors_are_user_errors
def run_teach(args: argparse.Namespace) -> int:
    """`real teach`: one frame of the wrist camera's overview (:mod:`stablegrasp.perception.teaching`),
    of the empty cell (``--empty``) or of one part of a class alone (``--class NAME``), into the cell's
    ``appearance_dir``. Opens the arm, to move the camera there, and the camera; never the gripper.
    Everything is checked before a device opens: the class, the hand-eye file, the overview's view,
    and, for a class, the empty cell taught before."""
    from stablegrasp.config import load_config
    from stablegrasp.hardware.cell_config import load_cell_config
    from stablegrasp.hardware.handeye import load_hand_eye
    from stablegrasp.hardware.realsense import RealSenseCamera
    from stablegrasp.hardware.ur_arm import URArm
    from stablegrasp.hardware.wrist_view import view_joints
    from stablegrasp.perception.teaching import (
        INDEX,
        OVERVIEW_XY,
        PALETTE_SETS,
        Appearance,
        read_appearance,
        write_appearance,
    )
    from stablegrasp.task.real_workcell import check_view
    from stablegrasp.task.views import TaughtView
    from stablegrasp.world.scenes import class_names

    cfg = load_cell_config(args.config)
    _needs_colour(cfg, "real teach")
    objects = load_config(cfg.objects)
    folder = cfg.path(cfg.appearance_dir)
    check_output(folder, "appearance_dir", folder=True)
    classes = class_names(objects)
    taught = old = None
    if args.class_name is None and (folder / INDEX).is_file():
        old = read_appearance(folder, None)  # its colours are kept: a damaged one stops here
        if old.object_set != objects.name:
            print(f"{folder} was taught for {old.object_set}: starting afresh for {objects.name}")
            old = None
    if args.class_name is not None:
        if objects.name in PALETTE_SETS:
            raise UserError(f"--class: {objects.name} wear palette colours, not class colours: teach the empty cell only")
        if args.class_name not in classes:
            raise UserError(f"--class {args.class_name}: not a class of the object set {objects.name} ({', '.join(classes)})")
        taught = read_appearance(folder, objects.name)
    flange_T_camera = load_hand_eye(cfg.path(cfg.hand_eye_file))
    check_view(cfg, objects, flange_T_camera, OVERVIEW_XY)
    with contextlib.ExitStack() as stack:
        arm = URArm.connect(cfg.robot, NoGripper("real teach"))
        stack.callback(arm.disconnect)
        camera = RealSenseCamera(cfg.camera, arm.flange_pose, flange_T_camera)
        stack.callback(camera.stop)
        arm.move_joints(view_joints(arm, flange_T_camera, OVERVIEW_XY, cfg.surface_z_m,
                                    objects.camera.capture_height_m)[None])
        arm.wait(0.5)  # let the arm settle before the exposure
        _, rgb = camera.capture_rgbd()
        intrinsics, pose = camera.intrinsics, camera.pose()
    if rgb is None:
        raise UserError("the wrist camera gave no colour image")
    if taught is None:
        kept = {} if old is None else old.colours
        taught = Appearance(objects.name, intrinsics, pose, rgb, kept, {} if old is None else old.pixels,
                            {} if old is None else old.areas)
        classes_kept = ", ".join(sorted(kept))
        note = f"; kept the colours of {classes_kept} (teach them again if the lights changed)" if kept else ""
        print(f"empty cell: {intrinsics.width}x{intrinsics.height} from the overview, camera at "
              f"{np.round(pose[:3, 3], 3).tolist()} m{note}")
    else:
        taught.check_view(intrinsics, pose)
        taught = taught.taught(args.class_name, rgb)
        area = TaughtView(objects, taught, learned=False).seen_area(rgb, cfg.surface_z_m)
        taught = taught.measured(args.class_name, area)
        print(f"{args.class_name}: chromaticity {np.round(taught.colours[args.class_name], 3).tolist()} "
              f"over {taught.pixels[args.class_name]} pixels, {area * 1e4:.2f} cm^2 seen")
    write_appearance(folder, taught)
    missing = taught.missing(classes)
    print(f"-> {folder}: " + (f"still to teach: {', '.join(missing)}" if missing else "every class taught"))
    return 0


@_hardware_errors_are_user_errors
def run_demo(args: argparse.Namespace) -> int:
    """`real run` on the cell: the task planner on a :class:`~stablegrasp.task.real_workcell.RealWorkcell`
    (``--dry-run``: one decision, every motion checked and recorded, none sent). Writes a decision
    image per decision and run.json. Every value bound for the robot is checked before a device opens."""
    from stablegrasp.cli.decision import save_decision_image
    from stablegrasp.config import load_config
    from stablegrasp.hardware.cell_config import load_cell_config
    from stablegrasp.hardware.dry_run import DryRunArm
    from stablegrasp.hardware.handeye import load_hand_eye
    from stablegrasp.hardware.real_cell import open_cell
    from stablegrasp.perception.teaching import OVERVIEW_XY
    from stablegrasp.policy.agent import Agent, resolve_policy
    from stablegrasp.task.planner import TaskPlanner
    from stablegrasp.task.real_workcell import RealWorkcell, check_view, class_target_view, target_centre

    if args.config is None:
        raise UserError("give the cell's settings, --config cell.yaml (or decide on a recording: --replay DIR)")
    cfg = load_cell_config(args.config)
    objects = load_config(cfg.objects)
    view = None
    if args.target is not None:
        _needs_colour(cfg, f"--target {args.target}")
        view = class_target_view(args.target, objects, cfg.path(cfg.appearance_dir))
    centre = None if view is not None else target_centre(args.target_xy, cfg)
    check_output(args.out, "--out", folder=True)
    flange_T_camera = load_hand_eye(cfg.path(cfg.hand_eye_file))
    check_view(cfg, objects, flange_T_camera, OVERVIEW_XY if centre is None else centre)
    agent = Agent.load(resolve_policy(args.policy, objects.name, args.method), objects)
    args.out.mkdir(parents=True, exist_ok=True)
    plan = objects.replace(action_budget=1) if args.dry_run else objects  # a dry run changes nothing: one decision

    def on_decision(step, heightmap, grid, action, pose) -> None:
        save_decision_image(args.out / f"decision_{step:02d}.png", agent, heightmap, action)

    with open_cell(cfg) as cell:
        arm = DryRunArm(cell.arm) if args.dry_run else cell.arm
        workcell = RealWorkcell(arm, cell.camera, cfg, objects, flange_T_camera, centre, view)
        reports = TaskPlanner(workcell, agent, plan, on_decision=on_decision).run(args.target)
        motions = arm.motions if isinstance(arm, DryRunArm) else None
    report = _run_report(args.dry_run, centre, args.target, reports, motions)
    if view is not None:
        report["classes_by"] = view.classes_by
    write_json(args.out / "run.json", report)
    print(f"{'dry run' if args.dry_run else 'run'}: {report['actions']} action(s), target grasped and placed: "
          f"{report['success']} -> {args.out / 'run.json'}")
    return 0


def _run_report(dry_run: bool, centre: tuple[float, float] | None, target_class: str | None,
                reports: list[TargetReport], motions: list[dict[str, Any]] | None) -> dict[str, Any]:
    """run.json: the target's outcome and, per action, the planner's step record (``held``: the
    gripper held something after the lift); a dry run adds the motions it would have made. The
    target is ``--target-xy`` (``target_xy``), or a class (``target_class``, and where perception
    put the object pursued, ``center_xy``, and its ``id``; no steps when it saw none)."""
    from dataclasses import asdict

    if not reports:  # perception saw no object of the class
        return {"dry_run": dry_run, "target_class": target_class, "success": False, "actions": 0,
                "ended": f"no {target_class} seen", "steps": [], **({"motions": motions} if motions is not None else {})}
    (target,) = reports  # one target: --target-xy's, which the workcell always reports, or the class's nearest
    outcome = asdict(target)
    ids = {k: outcome.pop(k) for k in ("target_id", "class_name", "center_xy")}
    for step in outcome["steps"]:
        step["held"] = step.pop("holding")
    if centre is not None:
        report = {"dry_run": dry_run, "target_xy": centre, **outcome}
    else:
        report = {"dry_run": dry_run, "target_class": target_class, "id": ids["target_id"],
                  "center_xy": ids["center_xy"], **outcome}
    if motions is not None:
        report["motions"] = motions
    return report


def _check_target_xy(target_xy: Sequence[float] | None) -> None:
    if target_xy is not None and not all(np.isfinite(target_xy)):
        raise UserError(f"--target-xy {target_xy} must be finite (world metres)")
