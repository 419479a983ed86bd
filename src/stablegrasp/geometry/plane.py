"""The work surface as a plane fitted to depth points: RANSAC, then least squares on its inliers.

A real cell uses it twice (``stablegrasp real check``):
- **camera only**, in the camera frame: how far the surface is and how the camera is tilted against it;
- **with the hand-eye calibration**, in the world frame: the fitted surface must lie at the cell's
  ``surface_z_m`` and be level; a calibration that is off by millimetres or degrees shows here before
  it sends a grasp into the table.

The plane is ``normal · p + offset = 0`` with a unit normal pointing towards the camera (for camera
frame points, towards the origin). Pure numpy: candidate planes are scored all at once against a
subsample of the points (about 0.3 s for the 0.9 million points of a 1280x720 frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stablegrasp.errors import UserError

SCORED_POINTS = 20_000  # RANSAC scores candidates on at most this many points


@dataclass(frozen=True)
class PlaneFit:
    normal: np.ndarray  # (3,) unit normal, pointing to the side of ``towards``
    offset: float  # metres: normal · p + offset = 0 on the plane
    inlier_share: float  # of the points, within ``inlier_m`` of the plane
    rms_m: float  # root mean square distance of the inliers from the plane (the surface's noise)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (metres) of points (M, 3) from the plane, positive on the normal's side."""
        return np.asarray(points) @ self.normal + self.offset

    def tilt_deg(self, axis: np.ndarray) -> float:
        """Angle (degrees) between the plane's normal and ``axis`` (3,)."""
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        return float(np.degrees(np.arccos(np.clip(abs(self.normal @ axis), -1.0, 1.0))))


def fit_plane(points: np.ndarray, *, inlier_m: float = 0.004, iterations: int = 256, seed: int = 0,
              towards: np.ndarray | None = None) -> PlaneFit:
    """The dominant plane of points (M, 3) metres; the normal points towards ``towards`` (default the
    origin: the camera, for camera-frame points). A UserError when there are too few points."""
    points = np.asarray(points, dtype=np.float64)
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) < 100:
        raise UserError(f"only {len(points)} valid depth points: too few to find the work surface")
    rng = np.random.default_rng(seed)
    scored = points[rng.choice(len(points), min(len(points), SCORED_POINTS), replace=False)]
    a, b, c = (points[rng.integers(len(points), size=iterations)] for _ in range(3))
    normals = np.cross(b - a, c - a)
    lengths = np.linalg.norm(normals, axis=1)
    keep = lengths > 1e-9
    normals, a = normals[keep] / lengths[keep, None], a[keep]
    offsets = -np.einsum("ij,ij->i", normals, a)
    counts = (np.abs(scored @ normals.T + offsets) < inlier_m).sum(axis=0)
    best = int(np.argmax(counts))
    inliers = points[np.abs(points @ normals[best] + offsets[best]) < inlier_m]
    centroid = inliers.mean(axis=0)
    normal = np.linalg.svd(inliers - centroid, full_matrices=False)[2][-1]  # least squares on the inliers
    to = np.zeros(3) if towards is None else np.asarray(towards, dtype=float)
    if (to - centroid) @ normal < 0:
        normal = -normal
    offset = float(-normal @ centroid)
    distances = points @ normal + offset
    near = np.abs(distances) < inlier_m
    return PlaneFit(normal, offset, float(near.mean()), float(np.sqrt(np.mean(distances[near] ** 2))))
