"""The work surface fitted to depth points: RANSAC, then least squares."""

import numpy as np
import pytest

from stablegrasp.errors import UserError
from stablegrasp.geometry.plane import fit_plane


def test_a_tilted_noisy_table_with_objects_on_it_is_found():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.3, 0.3, (60_000, 2))
    z = 0.45 + xy[:, 0] * np.tan(np.radians(5)) + rng.normal(0, 0.0013, len(xy))  # 1.3 mm: a real table
    points = np.c_[xy, z]
    points[:15_000, 2] -= rng.uniform(0.01, 0.1, 15_000)  # objects, nearer the camera at the origin
    surface = fit_plane(points)
    assert surface.tilt_deg([0, 0, 1]) == pytest.approx(5.0, abs=0.1)
    assert surface.normal[2] < 0  # towards the camera at the origin, above the table
    assert surface.rms_m == pytest.approx(0.0013, rel=0.15)
    assert surface.inlier_share == pytest.approx(0.75, abs=0.03)
    assert abs(surface.distance(np.array([[0.0, 0.0, 0.45]]))[0]) < 0.001


def test_too_few_points_is_a_user_error():
    with pytest.raises(UserError, match="too few"):
        fit_plane(np.zeros((10, 3)))
