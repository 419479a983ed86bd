"""Perception as a cell's camera gives it: one camera, one object set, the empty cell's image.

:class:`View` holds what :func:`~stablegrasp.perception.detect.perceive` needs besides the image: the
camera's calibration, the empty cell's reference image, the set's models, its palette (VPG's blocks
wear palette colours, not class colours), how its parts rest, how classes are named (the set's
classifier, or colours taught on the cell) and how much of the image one part of each class covers
(measured on lone parts, :meth:`View.seen_area`). The simulator's side camera
(:class:`~stablegrasp.task.sim_workcell.SideView`) and the wrist camera's overview of a taught cell
(:class:`TaughtView`, real or simulated) are two of them.
"""

from __future__ import annotations

import numpy as np

from stablegrasp.config import ObjectSetConfig
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.perception.classifier import Classifier
from stablegrasp.perception.classifier import shipped as shipped_classifier
from stablegrasp.perception.detect import Detection, perceive, seen_area
from stablegrasp.perception.teaching import Appearance
from stablegrasp.world.objects.blocks import VPG_COLOURS
from stablegrasp.world.scenes import ORIENTATION, object_models


class View:
    """One camera's perception for ``cfg``'s set; a subclass sets the camera and the reference image.
    ``camera``: which view it is (one of ``interfaces.CAMERA_VIEWS``); ``learned``: name classes with
    the package's classifier of that view for the set where it ships one, else (and with
    ``learned=False``) by colour and silhouette."""

    intrinsics: Intrinsics
    world_T_camera: np.ndarray  # 4x4, OpenCV axes
    background: np.ndarray  # (H, W, 3) uint8: the empty cell from this camera

    def __init__(self, cfg: ObjectSetConfig, camera: str, *, learned: bool) -> None:
        self.camera = camera
        self.models = object_models(cfg)
        self.colours = VPG_COLOURS if cfg.name == "blocks" else None  # blocks wear palette colours
        self.resting = "built" if ORIENTATION[cfg.name] == "built" else "stable"  # others land on any face
        self.classifier: Classifier | None = shipped_classifier(cfg.name, camera) if learned else None
        self.class_colours: dict[str, np.ndarray] | None = None
        self.object_areas: dict[str, float] | None = None  # class -> m^2 a lone part covers in this view

    @property
    def classes_by(self) -> str:
        """How classes are named, for reports: ``"classifier"`` or ``"colour and silhouette"``."""
        return "classifier" if self.classifier else "colour and silhouette"

    def detect(self, rgb: np.ndarray, surface_z: float) -> list[Detection]:
        """The objects in ``rgb`` (H, W, 3) uint8, an image of this camera; ``surface_z``: the work
        surface's world height, metres."""
        return perceive(rgb, self.intrinsics, self.world_T_camera, self.models, surface_z, self.background,
                        self.colours, resting=self.resting, classifier=self.classifier,
                        class_colours=self.class_colours, object_areas=self.object_areas)

    def seen_area(self, rgb: np.ndarray, surface_z: float) -> float:
        """The area (square metres) the one part in ``rgb``, an image of this camera with that part alone
        on the work surface, covers as perception sees it (:func:`~stablegrasp.perception.detect.seen_area`)."""
        return seen_area(rgb, self.intrinsics, self.world_T_camera, self.models, surface_z, self.background,
                         self.colours, resting=self.resting, class_colours=self.class_colours)


class TaughtView(View):
    """The wrist camera's overview of a cell taught as :mod:`stablegrasp.perception.teaching` says:
    its pose, calibration and empty image, and the classes' colours. Where the package ships a
    classifier of the wrist view for the set (``weights/SET/perception_wrist.pt``, learnt from
    simulator overviews), it names the class within each taught colour; ``learned=False``, or a set
    without one, leaves that to colour and silhouette."""

    def __init__(self, cfg: ObjectSetConfig, appearance: Appearance, *, learned: bool = True) -> None:
        super().__init__(cfg, "wrist", learned=learned)
        self.appearance = appearance
        self.intrinsics, self.world_T_camera = appearance.intrinsics, appearance.world_T_camera
        self.background = appearance.background
        self.class_colours = appearance.colours
        self.object_areas = appearance.object_areas

    def look(self, rgb: np.ndarray, intrinsics: Intrinsics, world_T_camera: np.ndarray,
             surface_z: float) -> list[Detection]:
        """:meth:`detect` on an image the camera took with ``intrinsics`` from ``world_T_camera``, after
        checking it lines up with the taught empty cell (a UserError when it does not)."""
        self.appearance.check_view(intrinsics, world_T_camera)
        return self.detect(rgb, surface_z)
