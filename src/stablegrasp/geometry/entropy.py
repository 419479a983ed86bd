"""Image complexity of a heightmap: Shannon entropy of its height histogram (paper eq. 1).

H = -sum_i p_i ln p_i over ``bins`` equal bins spanning [0, max_height_m], over the heightmap's
*known* cells; heights above the range fall in the last bin. Bare surface (height 0) is counted in the
first bin, so an empty box scores 0 and every object added around the target raises H (the paper's
Fig. 3). Unknown cells (NaN, :mod:`stablegrasp.geometry.heightmap`) are left out: a shadow is neither
table nor object, and reading it as table made a tall object's shadow lower the entropy of its pile.
"""

from __future__ import annotations

import numpy as np

from stablegrasp.config import EntropyConfig


def heightmap_entropy(heightmap: np.ndarray, config: EntropyConfig) -> float:
    """Shannon entropy (nats) of the histogram of the heightmap's known values; 0 when none is known."""
    values = np.asarray(heightmap, dtype=np.float64).ravel()
    values = np.clip(values[np.isfinite(values)], 0.0, config.max_height_m)
    if not values.size:
        return 0.0
    counts, _ = np.histogram(values, bins=config.bins, range=(0.0, config.max_height_m))
    p = counts[counts > 0] / values.size
    return float(-(p * np.log(p)).sum())
