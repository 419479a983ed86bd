"""Grasp, push and place in the simulated cell: yaw convention, slip of a held part, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.geometry.heightmap import yaw_of_rotation
from stablegrasp.primitive import Primitive
from stablegrasp.world import cell as cell_layout
from stablegrasp.world import primitives
from stablegrasp.world.sim import SimCell
from test_cell import box_scene  # tests/ is on sys.path under pytest

ROTATIONS = 16
THIN_BOX = (0.14, 0.03, 0.03)  # long side along world x when its yaw is 0

@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell(load_config("suspension"))


def grasp_height(box_height: float) -> float:
    """TCP height for a grasp that closes 15 mm below the box top, as a policy would choose."""
    return box_height - 0.015


def test_grasp_closes_across_the_axis_the_heightmap_module_names(cell: SimCell) -> None:
    # Rotation k means yaw 2*pi*k/R and fingers closing along (cos yaw, sin yaw): for a box long
    # along x, k = R/4 (yaw pi/2) closes across its 3 cm width and holds it; k = 0 closes along its
    # 14 cm length, wider than the 85 mm opening, and must not.
    across = yaw_of_rotation(ROTATIONS // 4, ROTATIONS)
    along = yaw_of_rotation(0, ROTATIONS)
    cell.load_scene(box_scene([(THIN_BOX, 0.0, 0.0, 0.0)]))
    assert cell.grasp(0.0, 0.0, grasp_height(THIN_BOX[2]), along).held_id is None
    cell.load_scene(box_scene([(THIN_BOX, 0.0, 0.0, 0.0)]))
    outcome = cell.grasp(0.0, 0.0, grasp_height(THIN_BOX[2]), across)
    assert outcome.executed and outcome.held_id == 0 and outcome.lifted_ids == (0,)
    # The same box turned by a quarter turn is held at k = 0.
    cell.load_scene(box_scene([(THIN_BOX, 0.05, -0.05, np.pi / 2)]))
    assert cell.grasp(0.05, -0.05, grasp_height(THIN_BOX[2]), along).held_id == 0


def test_held_part_slips_less_than_a_millimetre(cell: SimCell) -> None:
    cfg = cell.cfg.primitive
    assert cfg.lift_height_m == pytest.approx(0.2) and cfg.hold_s == pytest.approx(0.5)
    cell.load_scene(box_scene([((0.03, 0.06, 0.05), 0.1, 0.1, 0.4)], settle=True))
    outcome = cell.grasp(0.1, 0.1, grasp_height(0.05), 0.4)
    assert outcome.held_id == 0
    assert np.linalg.norm(outcome.drift_xy_m) < 0.001
    assert outcome.rotation_rad < np.radians(2.0)
    assert 0 not in [o.id for o in cell.objects()]  # put in the drop zone


def test_push_moves_the_object_along_yaw(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.04, 0.04, 0.04), 0.0, 0.0, 0.0)]))
    yaw = yaw_of_rotation(ROTATIONS // 4, ROTATIONS)  # +y
    assert cell.check(Primitive.PUSH, 0.0, -0.06, 0.015, yaw) is None
    outcome = cell.push(0.0, -0.06, 0.015, yaw)
    assert outcome.executed and outcome.refused is None
    x, y = cell.object_xy(0)
    assert y > 0.02 and abs(x) < 0.02  # pushed 10 cm from 6 cm before it: about 2-4 cm along +y


@pytest.mark.parametrize(
    "pose, words",
    [
        ((0.9, 0.0, 0.02, 0.0), "workspace"),
        ((0.0, 0.0, -0.05, 0.0), "workspace"),
        ((0.05, 0.0, -0.004, 0.0), "table"),  # closed fingertips 4 mm into the table
        ((0.41, 0.7, 0.5, 0.0), "IK"),
    ],
)
def test_unreachable_or_colliding_poses_are_refused_with_a_reason(cell: SimCell, pose, words) -> None:
    cell.load_scene(box_scene([((0.04, 0.04, 0.04), 0.0, 0.0, 0.0)]))
    before = cell.objects()[0].pose.copy()
    joints = cell.arm.joints()
    # asked first, the cell gives the reason the primitive then gives, and moves nothing either way
    asked = cell.check(Primitive.GRASP, *pose), cell.check(Primitive.PUSH, *pose)
    outcome = cell.grasp(*pose)
    assert not outcome.executed and words in outcome.refused and asked[0] == outcome.refused
    pushed = cell.push(*pose)
    assert not pushed.executed and asked[1] == pushed.refused
    np.testing.assert_allclose(cell.arm.joints(), joints)  # nothing moved
    np.testing.assert_allclose(cell.objects()[0].pose, before)


def test_place_puts_a_held_object_into_the_drop_zone(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.03, 0.03, 0.04), 0.0, 0.1, 0.0)]))
    result = primitives.grasp(cell.arm, 0.0, 0.1, grasp_height(0.04), 0.0, cell.cfg.primitive)
    assert result.object_detected
    drop_x, drop_y = cell_layout.DROP_ZONE_XY
    placed = primitives.place(cell.arm, drop_x, drop_y, 0.05, cell.cfg.primitive)
    assert placed.executed
    cell.arm.wait(0.3)
    x, y = cell.object_xy(0)
    half = np.array(cell_layout.DROP_ZONE_SIZE_M) / 2
    assert abs(x - drop_x) < half[0] and abs(y - drop_y) < half[1]
    assert not cell.arm.state().object_detected


def test_fingertips_may_close_on_the_surface_itself(cell: SimCell) -> None:
    cell.load_scene(box_scene([((0.04, 0.04, 0.04), 0.0, 0.0, 0.0)]))
    assert cell.grasp(0.1, 0.1, cell.surface_z, 0.0).executed  # lowest TCP exactly on the table
