"""What a user looks at: decision images (heightmap, Q map, chosen pixel and rotation, entropy against
threshold) and an episode GIF from the side camera with the latest decision drawn beside it.

Image conventions follow :mod:`stablegrasp.geometry.heightmap`: heightmap row = world y, column =
world x; images are drawn with row 0 at the top, so world +y points down in them.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from stablegrasp.policy.agent import Action, Agent
from stablegrasp.policy.selection import grasp_scores
from stablegrasp.primitive import Primitive
from stablegrasp.storage import atomic_write

PANEL_PX = 240


def decision_maps(agent: Agent, heightmap: np.ndarray, action: Action) -> np.ndarray:
    """The map the choice was the argmax of, at the chosen rotation: Q·AP + s for grasps (with the
    prior), Q for pushes; (N, N)."""
    d = action.decision
    push_q, grasp_q = agent.q_maps(heightmap, push=d.primitive != Primitive.GRASP)
    if d.primitive == Primitive.GRASP:
        assert grasp_q is not None  # asked for (grasp=True)
        return grasp_scores(grasp_q, heightmap, agent.rule)[d.rotation]
    assert push_q is not None  # asked for (push=True)
    return push_q[d.rotation]


UNKNOWN_RGB = (128, 128, 128)  # heightmap cells the camera did not see (NaN)


def colour_map(values: np.ndarray, lo: float, hi: float, cmap: int) -> np.ndarray:
    """RGB (H, W, 3) of values between lo and hi through an OpenCV colour map; NaN (unknown) grey."""
    known = np.isfinite(values)
    scaled = np.clip((np.where(known, values, lo) - lo) / max(hi - lo, 1e-9), 0, 1)
    bgr = cv2.applyColorMap((255 * scaled).astype(np.uint8), cmap)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    rgb[~known] = UNKNOWN_RGB
    return rgb


def decision_panel(heightmap: np.ndarray, q_map: np.ndarray, action: Action, threshold: float, rotations: int) -> np.ndarray:
    """One RGB image (PANEL_PX high, two panels wide): heightmap | Q map, the chosen pixel and the
    gripper axis (grasp: the closing axis; push: the stroke) drawn on both."""
    d = action.decision
    n = heightmap.shape[0]
    scale = PANEL_PX / n
    panels = [
        colour_map(heightmap, 0.0, max(float(np.nanmax(heightmap, initial=0.0)), 1e-3), cv2.COLORMAP_VIRIDIS),
        colour_map(q_map, float(q_map.min()), float(q_map.max()), cv2.COLORMAP_JET),
    ]
    yaw = 2 * np.pi * d.rotation / rotations
    centre = np.array([(d.col + 0.5) * scale, (d.row + 0.5) * scale])
    axis = np.array([np.cos(yaw), np.sin(yaw)]) * 12
    out = []
    for panel in panels:
        panel = cv2.resize(panel, (PANEL_PX, PANEL_PX), interpolation=cv2.INTER_NEAREST)
        if d.primitive == Primitive.GRASP:
            a, b = centre - axis, centre + axis
        else:
            a, b = centre, centre + 2.5 * axis
        cv2.line(panel, tuple(int(v) for v in a), tuple(int(v) for v in b), (255, 255, 255), 2)
        cv2.circle(panel, tuple(int(v) for v in centre), 4, (255, 0, 0), -1)
        out.append(panel)
    image = np.concatenate(out, axis=1)
    gate = ">" if action.entropy > threshold else "<="
    text = f"{Primitive(d.primitive).name.lower()}  H={action.entropy:.2f} {gate} {threshold:.2f}  k={d.rotation}"
    cv2.putText(image, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def save_png(path: Path, image: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    atomic_write(path, lambda f: f.write(data.tobytes()))


class EpisodeRecorder:
    """Frames of the side camera beside the latest decision panel, written as one GIF."""

    def __init__(self, render_side, size: tuple[int, int] = (320, PANEL_PX)) -> None:
        self.render_side = render_side
        self.size = size
        self.panel = np.zeros((PANEL_PX, 2 * PANEL_PX, 3), np.uint8)
        self.frames: list[np.ndarray] = []

    def frame(self) -> None:
        side = self.render_side(*self.size)
        self.frames.append(np.concatenate([side, self.panel], axis=1))

    def decision(self, panel: np.ndarray, hold_frames: int = 4) -> None:
        self.panel = panel
        for _ in range(hold_frames):  # the GIF pauses on every decision
            self.frame()

    def save(self, path: Path, fps: float = 6.0) -> None:
        import imageio.v3 as iio

        data = iio.imwrite("<bytes>", np.stack(self.frames), extension=".gif", duration=1000 / fps, loop=0)
        atomic_write(path, lambda f: f.write(data))
