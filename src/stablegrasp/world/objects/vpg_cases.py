"""VPG's test-case files and goal lists (format in benchmarks/vpg/README.md).

A case file has one object a line, ``MESH R G B X Y Z RX RY RZ``: mesh file name, colour (0..1),
position of the mesh's frame in VPG's world (metres; table top z = 0; workspace centre (-0.5, 0)) and
CoppeliaSim Euler angles (radians) composing as ``R = Rx(RX) Ry(RY) Rz(RZ)``. Lines with Z < -1 are
objects parked outside the scene. ``goals.json`` maps a case's file name to the 0-based line index of
its goal object.

Placement in our world: the arrangements are kept exactly (relative poses, heights, orientations), but
each case is translated in x and y so that the bounding box of its scene objects is centred on our
work surface. VPG's cases do not sit on its nominal workspace centre: their objects span x = -0.97 ..
-0.37 in VPG's frame (about half of them beyond the workspace limit x > -0.724, and case 09's goal
among them), so a plain shift by the workspace centre would put blocks inside our arm's base at
(-0.5, 0) and beyond its reach.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from stablegrasp.errors import UserError

PARKED_Z = -1.0
MAX_CASE_COORDINATE_M = 10.0  # VPG's cases lie within 1 m of its origin; farther is a typo, not a scene
MAX_CASE_ANGLE_RAD = 100.0  # radians: sixteen turns, well past any angle a simulator writes


@dataclass(frozen=True)
class CaseObject:
    line: int  # 0-based line index in the file (what goals.json counts)
    mesh: str  # file name in the mesh folder, e.g. "1.obj"
    rgb: tuple[float, float, float]
    position: np.ndarray  # (3,) our world frame, metres
    quaternion: np.ndarray  # (4,) w, x, y, z

    @property
    def parked(self) -> bool:
        return bool(self.position[2] < PARKED_Z)


def read_case(path: Path) -> list[CaseObject]:
    """Every line of a case file, parked ones included, with poses moved into our world frame."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"case file not found: {path}")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (a VPG case file is lines of MESH R G B X Y Z RX RY RZ)") from None
    objects = []
    for index, text in enumerate(lines):
        fields = text.split()
        where = f"{path}: line {index + 1}"
        if len(fields) != 10:
            raise UserError(f"{where}: expected MESH R G B X Y Z RX RY RZ (10 fields), found {len(fields)}")
        try:
            numbers = np.array([float(v) for v in fields[1:]])
        except ValueError:
            raise UserError(f"{where}: fields after the mesh name must be numbers") from None
        if not np.all(np.isfinite(numbers)):
            raise UserError(f"{where}: numbers must be finite")
        rgb, xyz, euler = numbers[:3], numbers[3:6], numbers[6:]
        if np.any(rgb < 0) or np.any(rgb > 1):
            raise UserError(f"{where}: colour values must be in 0..1")
        if xyz[2] >= PARKED_Z and np.any(np.abs(xyz) > MAX_CASE_COORDINATE_M):
            raise UserError(f"{where}: position must lie within {MAX_CASE_COORDINATE_M:g} m of VPG's origin "
                            f"(a line with Z below {PARKED_Z:g} is a parked object), not {xyz.tolist()}")
        if np.any(np.abs(euler) > MAX_CASE_ANGLE_RAD):
            raise UserError(f"{where}: Euler angles must lie within {MAX_CASE_ANGLE_RAD:g} rad")
        quat = Rotation.from_euler("XYZ", euler).as_quat(scalar_first=True)  # intrinsic XYZ = Rx Ry Rz
        objects.append(CaseObject(index, fields[0], tuple(rgb), xyz, quat))
    in_scene = np.array([o.position for o in objects if not o.parked])
    if len(in_scene) == 0:
        raise UserError(f"{path}: no object in the scene")
    shift = np.zeros(3)
    shift[:2] = (in_scene[:, :2].min(axis=0) + in_scene[:, :2].max(axis=0)) / 2.0
    return [dataclasses.replace(o, position=o.position - shift) for o in objects]


def read_goals(path: Path) -> dict[str, int]:
    """Case file name -> goal line index, from a ``goals.json`` file."""
    return _case_map(path, "goals", "LINE", "with LINE a line number from 0")


def read_xu_cases(path: Path) -> list[str]:
    """The case file names of Xu et al.'s ten challenging cases, in their order (case 0 first), from
    the ``xu2021_case`` map (file name -> Xu's case number) of a ``goals.json`` file."""
    numbers = _case_map(path, "xu2021_case", "NUMBER", "numbering the cases 0, 1, ...")
    order = sorted(numbers, key=numbers.__getitem__)
    if [numbers[name] for name in order] != list(range(len(order))) or not order:
        raise UserError(_expected(path, "xu2021_case", "NUMBER", "numbering the cases 0, 1, ..."))
    return order


def _case_map(path: Path, key: str, value: str, rule: str) -> dict[str, int]:
    """The {case file name: integer >= 0} map under ``key`` of a goals.json file; a UserError saying
    what was expected otherwise."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"goals file not found: {path}")
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))[key]
        mapping = {str(name): number for name, number in entries.items()}
    except (ValueError, KeyError, TypeError, AttributeError):  # UnicodeDecodeError is a ValueError
        raise UserError(_expected(path, key, value, rule)) from None
    if not all(type(number) is int and number >= 0 for number in mapping.values()):
        raise UserError(_expected(path, key, value, rule))
    return mapping


def _expected(path: Path, key: str, value: str, rule: str) -> str:
    return f"{path}: expected {{\"{key}\": {{\"CASE.txt\": {value}, ...}}}} {rule}"
