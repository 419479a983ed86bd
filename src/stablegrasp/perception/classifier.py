"""A learned class for each object perception finds: a small CNN on a top-down crop of a camera's image.

Colour and silhouette (:mod:`stablegrasp.perception.detect`) leave classes apart where they look
alike from above: VPG's blocks wear colours drawn per scene and several cast the same silhouette on
some faces; the teeth are one ivory colour. The shading of an object's faces in the side image tells
them apart, so a CNN looks at each instance the colour-and-shape stage found:

- **Input** (``crop``): the side image resampled onto the instance's colour group's mid-height plane,
  a square ``side_m`` metres wide (``CROP_MARGIN`` times the set's longest silhouette, so the network
  sees absolute size) centred on the instance, ``CROP_PX`` pixels a side; RGB and the instance's mask,
  uint8 (4, CROP_PX, CROP_PX).
- **Output**: one score per class of the set; only the classes of the instance's colour group
  compete (a red region of the suspension set is a spring or nothing).
- **Training** (:func:`fit`, run by ``stablegrasp train-perception``): crops of simulator renders,
  labelled by matching each instance to the simulated object under it, with photometric domain
  randomisation (brightness, per-channel gain, contrast, sensor noise) and shifts of a few pixels.
- **A second look in the mirror** (side view, sets in ``MIRRORED_SETS``): the side camera stands in
  the plane world y = 0 and lights the scene from there, so a crop mirrored across world y (its rows
  reversed) is the view of the mirrored object at the mirrored place; where a set's every class holds
  its own mirror image (a left and a right molar are both molars), the mirrored crop is another view
  of the same class. A crop whose likeliest class is less likely than ``MIRROR_BELOW`` is classified
  mirrored too, and its class is the likeliest of the two views' summed log-probabilities. On teeth's
  development scenes (seeds 1000-1099) this named 95.1% of the teeth right against 94.7%, mirroring 8%
  of the crops; at 0.9 it named as many, mirroring 13%.

One classifier serves one camera's view (``interfaces.CAMERA_VIEWS``): the side camera's oblique
image under the simulator's headlight, or the wrist camera's overview, straight down under the
room's light, which shade an object's faces differently. A weights file names its view, and :func:`load` refuses it for
the other.

Weights: ``weights/SET/perception.pt`` (side) and ``weights/SET/perception_wrist.pt`` (wrist) in the
package, read with :func:`load` or :func:`shipped`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.perception.projection import PlaneGrid
from stablegrasp.storage import atomic_torch_save, read_torch

CROP_PX = 64
CROP_MARGIN = 1.3  # crop side over the set's longest silhouette: the whole object and a rim around it
WIDTH = 16  # channels of the first block; each later block doubles them
FORMAT = "stablegrasp-perception-1"
SHIPPED_NAMES = {"side": "perception.pt", "wrist": "perception_wrist.pt"}
SHIFT_PX = 3  # training shifts crops by up to this many pixels (the instance centre's error)
MIRRORED_SETS = frozenset({"teeth"})  # sets whose every class holds its mirror image
MIRROR_BELOW = 0.8  # probability of the likeliest class below which a side crop is also classified mirrored


def instance_crop(rgb: np.ndarray, pixels: tuple[np.ndarray, np.ndarray], intrinsics: Intrinsics,
                  world_T_camera: np.ndarray, plane_z: float, center_xy: np.ndarray, side_m: float) -> np.ndarray:
    """The classifier's input for one instance: (4, CROP_PX, CROP_PX) uint8, RGB then mask.

    ``pixels``: the instance's (rows, cols) in the side image ``rgb``; ``center_xy`` (world metres)
    on the plane ``z = plane_z``, the centre of a ``side_m`` square.
    """
    grid = PlaneGrid((float(center_xy[0]), float(center_xy[1])), side_m, side_m / CROP_PX, plane_z)
    image_from_crop = grid.image_from_grid(intrinsics, world_T_camera)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    colour = cv2.warpPerspective(rgb, image_from_crop, (CROP_PX, CROP_PX), flags=flags)
    rows, cols = pixels
    instance = np.zeros(rgb.shape[:2], np.uint8)
    instance[rows, cols] = 255
    mask = cv2.warpPerspective(instance, image_from_crop, (CROP_PX, CROP_PX), flags=flags)
    return np.concatenate([colour, mask[..., None]], axis=-1).transpose(2, 0, 1).copy()


class CropNet(nn.Module):
    """Three blocks of two 3x3 convolutions (batch norm, ReLU) and a 2x2 max pool, a global average
    pool and one linear layer: about 70,000 parameters."""

    def __init__(self, classes: int, width: int = WIDTH) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        channels = 4
        for out in (width, 2 * width, 4 * width):
            for c in (channels, out):
                layers += [nn.Conv2d(c, out, 3, padding=1, bias=False), nn.BatchNorm2d(out), nn.ReLU()]
            layers.append(nn.MaxPool2d(2))
            channels = out
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(channels, classes)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        """Class scores (N, classes) of uint8 or 0..1 float crops (N, 4, CROP_PX, CROP_PX)."""
        x = crops.float() / 255.0 if crops.dtype == torch.uint8 else crops
        return self.head(self.features((x - 0.5) / 0.25).mean(dim=(2, 3)))


@dataclass
class Classifier:
    """A trained :class:`CropNet` with what it was trained for: the set, its classes in output order,
    the crop's side (metres) and the camera view of its crops (one of ``CAMERA_VIEWS``)."""

    object_set: str
    classes: tuple[str, ...]
    side_m: float
    net: CropNet
    info: dict[str, Any]
    view: str = "side"

    def predict(self, crops: np.ndarray, allowed: Sequence[set[str]]) -> list[str]:
        """The likeliest class of each crop (N, 4, CROP_PX, CROP_PX) among its ``allowed`` names."""
        if len(crops) == 0:
            return []
        # Channels-last runs the small convolutions about three times as fast on a CPU (documented
        # for Module.to; torch's type stubs lack the argument).
        self.net.eval().to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        keep = np.array([[name in a for name in self.classes] for a in allowed])
        log_p = self._log_probabilities(crops, keep)
        if self.view == "side" and self.object_set in MIRRORED_SETS:
            unsure = np.nonzero(np.exp(log_p.max(axis=1)) < MIRROR_BELOW)[0]
            if len(unsure):
                log_p[unsure] += self._log_probabilities(crops[unsure][:, :, ::-1, :], keep[unsure])
        return [str(n) for n in np.array(self.classes)[np.argmax(log_p, axis=1)]]

    def _log_probabilities(self, crops: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """(N, classes) log-probabilities of the classes ``keep`` (N, classes) allows, -inf elsewhere."""
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(crops)).contiguous(memory_format=torch.channels_last)
            scores = self.net(x).masked_fill(torch.from_numpy(~keep), -torch.inf)
            return torch.log_softmax(scores, dim=1).numpy()

    def save(self, path: Path) -> None:
        """Write the weights file atomically."""
        atomic_torch_save({"format": FORMAT, "object_set": self.object_set, "classes": list(self.classes),
                           "side_m": self.side_m, "view": self.view, "crop_px": CROP_PX, "width": WIDTH,
                           "info": self.info,
                           "state_dict": {k: v.cpu() for k, v in self.net.state_dict().items()}}, Path(path))


def load(path: Path, object_set: str, view: str = "side") -> Classifier:
    """A classifier from its weights file; a damaged file, or one for another set or view, is a UserError."""
    data = read_torch(Path(path), "perception weights")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise UserError(f"{path}: not a stablegrasp perception weights file (expected format {FORMAT})")
    if data["object_set"] != object_set:
        raise UserError(f"{path}: perception weights were trained on {data['object_set']}, not {object_set}")
    trained_view = data.get("view", "side")  # files before the wrist view's classifier learnt the side view
    if trained_view != view:
        raise UserError(f"{path}: perception weights learnt the {trained_view} camera's view, not the {view} camera's")
    if data["crop_px"] != CROP_PX:
        raise UserError(f"{path}: perception weights take {data['crop_px']}-pixel crops, this version {CROP_PX}")
    net = CropNet(len(data["classes"]), data["width"])
    net.load_state_dict(data["state_dict"])
    return Classifier(object_set, tuple(data["classes"]), float(data["side_m"]), net, dict(data["info"]), trained_view)


def shipped(object_set: str, view: str = "side") -> Classifier | None:
    """The package's classifier for a set and camera view (``weights/SET/`` + ``SHIPPED_NAMES[view]``),
    or None where it has none."""
    path = Path(str(resources.files("stablegrasp").joinpath("weights", object_set, SHIPPED_NAMES[view])))
    return load(path, object_set, view) if path.is_file() else None


def _randomise(crops: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Domain randomisation of a batch of uint8 crops: float crops in 0..1 under other light and
    sensor noise, shifted by up to ``SHIFT_PX`` (the mask keeps its values)."""
    n = len(crops)
    x = crops.float() / 255.0

    def uniform(low: float, high: float, *shape: int) -> torch.Tensor:
        return low + (high - low) * torch.rand(n, *shape, generator=generator)

    rgb = x[:, :3]
    mean = rgb.mean(dim=(1, 2, 3), keepdim=True)
    rgb = (rgb - mean) * uniform(0.7, 1.3, 1, 1, 1) + mean  # contrast
    rgb = rgb * uniform(0.6, 1.4, 1, 1, 1) * uniform(0.9, 1.1, 3, 1, 1)  # brightness, white balance
    rgb = rgb + uniform(0.0, 0.03, 1, 1, 1) * torch.randn(rgb.shape, generator=generator)
    x = torch.cat([rgb.clamp(0.0, 1.0), x[:, 3:]], dim=1)
    dx, dy = torch.randint(-SHIFT_PX, SHIFT_PX + 1, (2,), generator=generator).tolist()
    return torch.roll(x, shifts=(dy, dx), dims=(2, 3))


def fit(crops: np.ndarray, labels: np.ndarray, groups: np.ndarray, classes: Sequence[str], *, object_set: str,
        side_m: float, epochs: int, seed: int, view: str = "side",
        progress: Callable[[int, float, float], None] | None = None, batch: int = 128, lr: float = 3e-3) -> Classifier:
    """Train a classifier on crops (N, 4, CROP_PX, CROP_PX) uint8 with class indices ``labels`` (N,).

    ``groups`` (N,): the scene of each crop; a tenth of the scenes is held out, and the accuracy on
    them after each epoch goes to ``progress(epoch, train_loss, held_out_accuracy)`` and ``info``.
    ``view``: the camera view the crops came from (one of ``CAMERA_VIEWS``).
    """
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    scenes = np.unique(groups)
    held = np.isin(groups, np.random.default_rng(seed).choice(scenes, max(1, len(scenes) // 10), replace=False))
    x_train, y_train = torch.from_numpy(crops[~held]), torch.from_numpy(labels[~held]).long()
    x_held, y_held = torch.from_numpy(crops[held]), torch.from_numpy(labels[held]).long()
    net = CropNet(len(classes))
    optimiser = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * max(1, -(-len(x_train) // batch))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=lr, total_steps=steps)
    history = []
    for epoch in range(epochs):
        net.train()
        order = torch.randperm(len(x_train), generator=generator)
        losses = []
        for start in range(0, len(order), batch):
            idx = order[start:start + batch]
            loss = nn.functional.cross_entropy(net(_randomise(x_train[idx], generator)), y_train[idx])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            losses.append(loss.item())
        net.eval()
        with torch.no_grad():
            accuracy = float((net(x_held).argmax(dim=1) == y_held).float().mean()) if len(x_held) else float("nan")
        history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "held_out_accuracy": accuracy})
        if progress is not None:
            progress(epoch + 1, history[-1]["train_loss"], accuracy)
    info = {"crops": int(len(crops)), "held_out_crops": int(held.sum()), "epochs": epochs, "seed": seed,
            "history": history}
    return Classifier(object_set, tuple(classes), side_m, net, info, view)
