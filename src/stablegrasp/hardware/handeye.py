"""Eye-in-hand calibration: the wrist camera's pose on the flange from views of a ChArUco board.

Each view pairs a measured base_T_flange (from the arm) with camera_T_board (ChArUco corners found by
``cv2.aruco.CharucoDetector`` and ``cv2.solvePnP``). ``cv2.calibrateHandEye`` solves AX = XB for
X = flange_T_camera with each of OpenCV's five methods; the one whose board poses agree best is kept.
The board does not move, so base_T_flange_i @ X @ camera_T_board_i must be the same pose for every
view i: its spread is the residual saved with the result (translation mm, rotation degrees).

Units: metres and radians inside, millimetres and degrees in reported residuals.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from stablegrasp.errors import UserError
from stablegrasp.hardware.cell_config import BoardSettings

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_CORNERS = 6  # fewer ChArUco corners give an unreliable board pose


def make_board(settings: BoardSettings) -> cv2.aruco.CharucoBoard:
    try:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, settings.dictionary))
    except AttributeError:
        raise UserError(f"calibration.board.dictionary: unknown ArUco dictionary {settings.dictionary!r}") from None
    return cv2.aruco.CharucoBoard(
        (settings.squares_x, settings.squares_y), settings.square_m, settings.marker_m, dictionary
    )


@dataclass(frozen=True)
class BoardView:
    camera_T_board: np.ndarray  # 4x4, metres
    corners: int
    reprojection_px: float  # RMS reprojection error of the corners


def detect_board(
    image: np.ndarray, board: cv2.aruco.CharucoBoard, camera_matrix: np.ndarray, distortion: np.ndarray
) -> BoardView | None:
    """The board's pose in a grey image, or None when too few ChArUco corners are seen."""
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    # (OpenCV's stub wants a sequence of corner arrays; a ChArUco board takes detectBoard's one array)
    object_points, image_points = board.matchImagePoints(corners, ids)  # type: ignore[call-overload]
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, camera_matrix, distortion, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, camera_matrix, distortion, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, camera_matrix, distortion)
    residual = projected.reshape(-1, 2) - image_points.reshape(-1, 2)
    error = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
    return BoardView(_matrix(cv2.Rodrigues(rvec)[0], tvec), len(ids), error)


@dataclass(frozen=True)
class HandEyeResult:
    flange_T_camera: np.ndarray  # 4x4
    method: str
    residual_mm: np.ndarray  # per view: board position's distance from the mean board position
    residual_deg: np.ndarray  # per view: board orientation's angle from the mean orientation

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.residual_mm**2)))

    @property
    def rms_deg(self) -> float:
        return float(np.sqrt(np.mean(self.residual_deg**2)))


def board_residuals(
    flange_T_camera: np.ndarray, base_T_flange: list[np.ndarray], camera_T_board: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Per-view spread (mm, degrees) of the board pose in the base frame implied by ``flange_T_camera``."""
    boards = np.stack([f @ flange_T_camera @ c for f, c in zip(base_T_flange, camera_T_board)])
    positions = boards[:, :3, 3]
    rotations = Rotation.from_matrix(boards[:, :3, :3])
    mean = rotations.mean()
    residual_mm = 1000.0 * np.linalg.norm(positions - positions.mean(axis=0), axis=1)
    residual_deg = np.degrees((mean.inv() * rotations).magnitude())
    return residual_mm, residual_deg


def check_method(method: str) -> None:
    """``auto`` or one of :data:`METHODS`; a UserError otherwise (``real calibrate`` asks before any device opens)."""
    if method != "auto" and method not in METHODS:
        raise UserError(f"unknown hand-eye method {method!r}; choose auto or one of {', '.join(METHODS)}")


def solve_hand_eye(
    base_T_flange: list[np.ndarray], camera_T_board: list[np.ndarray], method: str = "auto"
) -> HandEyeResult:
    """flange_T_camera from paired views; ``method`` one of :data:`METHODS` or ``auto`` (best residual)."""
    if len(base_T_flange) != len(camera_T_board) or len(base_T_flange) < 3:
        raise UserError(f"hand-eye calibration needs at least 3 paired views, got {len(camera_T_board)}")
    check_method(method)
    args = (
        [f[:3, :3] for f in base_T_flange],
        [f[:3, 3] for f in base_T_flange],
        [c[:3, :3] for c in camera_T_board],
        [c[:3, 3] for c in camera_T_board],
    )
    best: HandEyeResult | None = None
    for name in METHODS if method == "auto" else (method,):
        rotation, translation = cv2.calibrateHandEye(*args, method=METHODS[name])
        x = _matrix(rotation, translation)
        if not np.all(np.isfinite(x)):
            continue
        mm, deg = board_residuals(x, base_T_flange, camera_T_board)
        result = HandEyeResult(x, name, mm, deg)
        # Rank by a combined score: 1 mm of board spread counts as much as 0.1 degree.
        if best is None or result.rms_mm + 10 * result.rms_deg < best.rms_mm + 10 * best.rms_deg:
            best = result
    if best is None:
        raise UserError("hand-eye calibration failed: the views do not rotate the flange enough")
    return best


def save_hand_eye(path: Path, result: HandEyeResult, views: int) -> None:
    x = result.flange_T_camera
    data = {
        "flange_T_camera": x.round(9).tolist(),
        "xyz_m": x[:3, 3].round(6).tolist(),
        "rpy_rad": Rotation.from_matrix(x[:3, :3]).as_euler("xyz").round(6).tolist(),
        "method": result.method,
        "views": views,
        "residual_rms_mm": round(result.rms_mm, 3),
        "residual_rms_deg": round(result.rms_deg, 4),
        "residual_max_mm": round(float(result.residual_mm.max()), 3),
        "residual_max_deg": round(float(result.residual_deg.max()), 4),
        "created": datetime.datetime.now().isoformat(timespec="seconds"),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def load_hand_eye(path: Path) -> np.ndarray:
    """flange_T_camera (4x4) from a file written by :func:`save_hand_eye`."""
    if not path.is_file():
        raise UserError(f"hand-eye file not found: {path} (run `stablegrasp real calibrate` first)")
    try:
        x = np.asarray(yaml.safe_load(path.read_text())["flange_T_camera"], dtype=float)
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        raise UserError(f"{path}: not a hand-eye file (needs a 4x4 flange_T_camera)") from None
    if x.shape != (4, 4) or not np.allclose(x[:3, :3] @ x[:3, :3].T, np.eye(3), atol=1e-5) or not np.allclose(
        x[3], [0, 0, 0, 1]
    ):
        raise UserError(f"{path}: flange_T_camera is not a rigid 4x4 transform")
    return x


def _matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    x = np.eye(4)
    x[:3, :3] = rotation
    x[:3, 3] = np.ravel(translation)
    return x


VIEWS_FILE = "views.yaml"


def save_views(folder: Path, camera_matrix: np.ndarray, distortion: np.ndarray,
               images: list[np.ndarray], flange_poses: list[np.ndarray]) -> Path:
    """Write the raw views of a calibration run (PNG images + flange poses) so it can be re-solved."""
    folder.mkdir(parents=True, exist_ok=True)
    views = []
    for i, (image, pose) in enumerate(zip(images, flange_poses)):
        name = f"view_{i:02d}.png"
        cv2.imwrite(str(folder / name), image)
        views.append({"image": name, "world_T_flange": np.asarray(pose).round(9).tolist()})
    data = {"camera_matrix": camera_matrix.tolist(), "distortion": np.ravel(distortion).tolist(), "views": views}
    path = folder / VIEWS_FILE
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_views(path: Path) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """(camera matrix, distortion, grey images, world_T_flange poses) from a file of :func:`save_views`."""
    if not path.is_file():
        raise UserError(f"recorded views not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
        camera_matrix = np.asarray(data["camera_matrix"], dtype=float).reshape(3, 3)
        distortion = np.asarray(data["distortion"], dtype=float)
        poses = [np.asarray(v["world_T_flange"], dtype=float).reshape(4, 4) for v in data["views"]]
        names = [path.parent / v["image"] for v in data["views"]]
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        raise UserError(f"{path}: not a views file (camera_matrix, distortion, views: image + world_T_flange)") from None
    images = []
    for name in names:
        image = cv2.imread(str(name), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise UserError(f"{path}: cannot read image {name}")
        images.append(image)
    return camera_matrix, distortion, images, poses


def calibrate_views(board_settings: BoardSettings, camera_matrix: np.ndarray, distortion: np.ndarray,
                    images: list[np.ndarray], flange_poses: list[np.ndarray], min_views: int,
                    method: str = "auto") -> tuple[HandEyeResult, list[int]]:
    """Detect the board in every image and solve; returns the result and the indices of used views."""
    board = make_board(board_settings)
    used, boards = [], []
    for i, image in enumerate(images):
        view = detect_board(image, board, camera_matrix, distortion)
        if view is not None:
            used.append(i)
            boards.append(view.camera_T_board)
    if len(used) < min_views:
        raise UserError(f"the ChArUco board was found in {len(used)} of {len(images)} views; "
                        f"calibration.min_views is {min_views} (check the board settings and lighting)")
    return solve_hand_eye([flange_poses[i] for i in used], boards, method), used
