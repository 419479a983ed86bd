"""Static conformance of the cell's implementations to their protocols, for mypy only.

`make test` runs mypy over this file (pyproject.toml, [tool.mypy]); pytest never collects it (not
test_*.py) and nothing imports it. Each function converts an implementation to the protocol it must
satisfy, so mypy fails when one drifts from ``interfaces.py`` (or ``world.primitives.PlanningArm``).
Nothing here runs: an instance would need a MuJoCo cell or a connected robot.
"""

from __future__ import annotations

from stablegrasp.hardware.dry_run import DryRunArm
from stablegrasp.hardware.realsense import RealSenseCamera
from stablegrasp.hardware.robotiq import RobotiqGripper
from stablegrasp.hardware.ur_arm import Gripper, URArm
from stablegrasp.interfaces import ArmWithGripper, DepthCamera, GroundTruth
from stablegrasp.task.planner import Workcell
from stablegrasp.task.real_workcell import CellArm, RealWorkcell
from stablegrasp.world.arm import SimArm
from stablegrasp.world.cameras import WristDepthCamera
from stablegrasp.world.primitives import PlanningArm
from stablegrasp.world.sim import SimCell

# The simulated cell (world/).


def sim_arm(arm: SimArm) -> PlanningArm:
    return arm


def sim_arm_with_gripper(arm: SimArm) -> ArmWithGripper:
    return arm


def sim_ground_truth(cell: SimCell) -> GroundTruth:
    return cell


def sim_wrist_camera(camera: WristDepthCamera) -> DepthCamera:
    return camera


# The real cell (hardware/).


def ur_arm(arm: URArm) -> PlanningArm:
    return arm


def ur_arm_with_gripper(arm: URArm) -> ArmWithGripper:
    return arm


def dry_run_arm(arm: DryRunArm) -> PlanningArm:
    return arm


def dry_run_arm_with_gripper(arm: DryRunArm) -> ArmWithGripper:
    return arm


def robotiq_gripper(gripper: RobotiqGripper) -> Gripper:
    return gripper


def realsense_camera(camera: RealSenseCamera) -> DepthCamera:
    return camera


# The real cell behind the task planner (task/).


def ur_arm_in_workcell(arm: URArm) -> CellArm:
    return arm


def dry_run_arm_in_workcell(arm: DryRunArm) -> CellArm:
    return arm


def real_workcell(cell: RealWorkcell) -> Workcell:
    return cell
