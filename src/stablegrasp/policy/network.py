"""Fully-convolutional Q-networks over R rotations of the target-centred heightmap (VPG, sized for a CPU).

One network per primitive (push, grasp). For rotation index k (yaw θ_k = 2πk/R, the convention of
:mod:`stablegrasp.geometry.heightmap`) the heightmap is rotated by -θ_k so that the world direction
(cos θ_k, sin θ_k) -- the axis along which grasp fingers close, or the push direction -- becomes the
image's +column axis; the network scores every pixel for that canonical gripper orientation; the Q map
is rotated back by +θ_k. All R rotations go through the network as ONE batch.

Input channels, per rotated pixel:
  0. height above the work surface divided by ``entropy.max_height_m`` (so about 0..1 for every set);
     0 on unknown cells,
  1. unknown: 1 where the camera saw nothing (the heightmap's NaN: a shadow, a dropout), else 0. A
     network that read shadows as bare table (0 height, the first shipped weights) could not tell
     "nothing there" from "nothing seen", and grasped or pushed into the shadow of a tall neighbour,
  2. where the centre is. The state is centred on the target by construction; this fixed channel tells
     the otherwise translation-invariant network where that is. It is the same for every state, so it
     is no target mask (the paper uses none). ``centre_channel="proximity"`` (the default):
     exp(-r^2 / 2 sigma^2), r the distance from the centre and sigma = ``PROXIMITY_SIGMA`` of half the
     heightmap side; it fades to 0 far from the centre, where the input then looks like the canvas
     padding. ``"radius"`` (the first shipped weights): r divided by half the side, which grows without
     bound towards the corners; a ReLU network extrapolates it, and VPG's Q maps peaked in the
     heightmap's corners (grasp Q rising from -0.02 at the centre to 0.09 at the corners on ycb, push
     Q to 0.3), so its greedy grasps and pushes all went to an empty corner.

The rotated canvas is padded to the heightmap's diagonal (rounded up to a multiple of 8) so that no
part of the heightmap is cut off in any rotation. Three stride-2 convolutions bring it to 1/8
resolution early (measured on two cores: with a single stride-2 layer a forward pass of 16 rotations
was 14 times slower); the 1/8 Q map is rotated back and upsampled bilinearly to full resolution in
the same ``grid_sample`` call.
Downsampling layers use 4x4 kernels, stride 2, padding 1, so that the centres of low-resolution cells
stay aligned with the pixel centres they summarise (``align_corners=False``).

Convolutions pad by replicating the border (``padding="replicate"``, the default), not with zeros. The
canvas padding is bare known surface, so with replication a cell at the canvas edge sees what an
interior cell of bare table sees. With zero padding (the 0.4.0 weights, ``padding="zeros"``) the
outermost low-resolution cells, where the heightmap's corners land in the diagonal rotations, had
features of their own: in an untrained network they held the grasp Q maximum about half the time,
and VPG, which explores at its greedy pixel, grasped the empty corners for a whole run. Training
there did not generalise to the rest of the table, the bootstrapped label (0.5 x the next state's
largest Q) kept the corners above it, and no grasp ever reached an object (docs/diagnosis.md).

Sizes (``parameter_count``; input ``N x N`` is ``heightmap.pixels``, canvas ``P x P``):
suspension, ycb and blocks 80x80 (canvas 120), teeth 60x60 (canvas 88);
each network has 117,809 parameters (width 32), both together 235,618.
"""

from __future__ import annotations

import math
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

CHANNELS = 3  # normalised height, unknown, where the centre is
DOWNSAMPLE = 8  # three stride-2 layers
CENTRE_CHANNELS = ("proximity", "radius")
Padding = Literal["replicate", "zeros"]
PADDINGS: tuple[Padding, ...] = ("replicate", "zeros")  # of the convolutions; "zeros": weights of 0.4.0
PROXIMITY_SIGMA = 0.35  # of half the heightmap side: about 1 at the target, 0.02 at the box's edge


def canvas_size(pixels: int) -> int:
    """Side (pixels) of the rotation canvas: the heightmap's diagonal, rounded up to a multiple of 8."""
    return int(math.ceil(pixels * math.sqrt(2.0) / DOWNSAMPLE)) * DOWNSAMPLE


def _conv(cin: int, cout: int, *, down: bool, padding: Padding) -> nn.Sequential:
    if down:
        conv = nn.Conv2d(cin, cout, kernel_size=4, stride=2, padding=1, padding_mode=padding)
    else:
        conv = nn.Conv2d(cin, cout, kernel_size=3, padding=1, padding_mode=padding)
    return nn.Sequential(conv, nn.ReLU(inplace=True))


class QNetwork(nn.Module):
    """Per-pixel Q values of one primitive in its canonical orientation, at 1/8 resolution.

    Input (B, CHANNELS, P, P) with P divisible by 8; output (B, 1, P/8, P/8).
    """

    def __init__(self, width: int = 32, padding: str = "replicate") -> None:
        super().__init__()
        if padding not in PADDINGS:
            raise ValueError(f"padding must be one of {PADDINGS}, not {padding!r}")
        w = width
        self.trunk = nn.Sequential(
            _conv(CHANNELS, w // 2, down=True, padding=padding),
            _conv(w // 2, w, down=True, padding=padding),
            _conv(w, 2 * w, down=True, padding=padding),
            _conv(2 * w, 2 * w, down=False, padding=padding),
            _conv(2 * w, 2 * w, down=False, padding=padding),
        )
        self.head = nn.Sequential(nn.Conv2d(2 * w, w, kernel_size=1), nn.ReLU(inplace=True), nn.Conv2d(w, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(x))


def _rotation_thetas(yaws: torch.Tensor, scale: float) -> torch.Tensor:
    """(B, 2, 3) affine matrices ``scale * Rot(yaw)`` for ``affine_grid`` (normalised x=column, y=row)."""
    c, s = torch.cos(yaws), torch.sin(yaws)
    zero = torch.zeros_like(c)
    return scale * torch.stack([torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1)], -2)


class RotatedQ(nn.Module):
    """Wraps a :class:`QNetwork`: heightmap (N, N) + rotation indices -> Q maps (len(ks), N, N)."""

    centre: torch.Tensor  # a buffer (register_buffer), which nn.Module's typing cannot see

    def __init__(self, pixels: int, rotations: int, max_height_m: float, width: int = 32,
                 centre_channel: str = "proximity", padding: str = "replicate") -> None:
        super().__init__()
        if centre_channel not in CENTRE_CHANNELS:
            raise ValueError(f"centre_channel must be one of {CENTRE_CHANNELS}, not {centre_channel!r}")
        self.centre_channel, self.padding = centre_channel, padding
        self.pixels = pixels
        self.rotations = rotations
        self.max_height_m = max_height_m
        self.canvas = canvas_size(pixels)
        # channels_last runs these convolutions about 20% faster on the CPU (oneDNN). (torch's stub of
        # Module.to lists no memory_format, which Module.to takes: hence the ignore.)
        self.net = QNetwork(width, padding).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        # Distance from the centre on the canvas, in units of half the heightmap side.
        coords = (torch.arange(self.canvas, dtype=torch.float32) + 0.5 - self.canvas / 2.0) / (pixels / 2.0)
        radius = torch.sqrt(coords[None, :] ** 2 + coords[:, None] ** 2)
        centre = torch.exp(-(radius**2) / (2 * PROXIMITY_SIGMA**2)) if centre_channel == "proximity" else radius
        self.register_buffer("centre", centre[None, None], persistent=False)

    def _yaws(self, ks: torch.Tensor) -> torch.Tensor:
        return ks.to(torch.float32) * (2.0 * math.pi / self.rotations)

    def canonical(self, heightmap: torch.Tensor, ks: torch.Tensor) -> torch.Tensor:
        """Network input (B, CHANNELS, P, P): the heightmap (N, N) metres, NaN where unknown -- or one
        heightmap per rotation, (B, N, N) -- rotated by -θ_k, padded (padding is known bare surface)."""
        n, p = self.pixels, self.canvas
        unknown = torch.isnan(heightmap)
        height = torch.where(unknown, 0.0, heightmap) / self.max_height_m
        image = torch.stack([height, unknown.to(height.dtype)], dim=-3).reshape(-1, 2, n, n).expand(len(ks), 2, n, n)
        # Canvas cell p' samples the heightmap at (P/N) Rot(θ) p' (normalised coordinates).
        grid = F.affine_grid(_rotation_thetas(self._yaws(ks).to(heightmap.device), p / n), [len(ks), 2, p, p],
                             align_corners=False)
        rotated = F.grid_sample(image, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        x = torch.cat([rotated, self.centre.expand(len(ks), 1, p, p)], dim=1)
        return x.contiguous(memory_format=torch.channels_last)

    def uncanonical(self, q_low: torch.Tensor, ks: torch.Tensor) -> torch.Tensor:
        """Q maps (B, N, N) from canonical maps (B, 1, P/8, P/8): rotate back by +θ_k, crop, upsample."""
        n, p = self.pixels, self.canvas
        # Heightmap pixel q reads the canvas map at (N/P) Rot(-θ) q.
        grid = F.affine_grid(_rotation_thetas(-self._yaws(ks).to(q_low.device), n / p), [len(ks), 1, n, n],
                             align_corners=False)
        return F.grid_sample(q_low, grid, mode="bilinear", padding_mode="border", align_corners=False)[:, 0]

    def forward(self, heightmap: torch.Tensor, ks: torch.Tensor) -> torch.Tensor:
        """Q maps (B, N, N) of rotation indices ``ks`` (B,) for one heightmap (N, N) in metres, or for
        one heightmap per index (B, N, N) (a replayed batch, each at its own rotation)."""
        return self.uncanonical(self.net(self.canonical(heightmap, ks)), ks)


class QNetworks(nn.Module):
    """The push and the grasp network of one policy."""

    def __init__(self, pixels: int, rotations: int, max_height_m: float, width: int = 32,
                 centre_channel: str = "proximity", padding: str = "replicate") -> None:
        super().__init__()
        self.push = RotatedQ(pixels, rotations, max_height_m, width, centre_channel, padding)
        self.grasp = RotatedQ(pixels, rotations, max_height_m, width, centre_channel, padding)

    @property
    def rotations(self) -> int:
        return self.push.rotations

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())

    @torch.no_grad()
    def q_maps(self, heightmap: torch.Tensor, *, push: bool = True, grasp: bool = True
               ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(push Q, grasp Q), each (R, N, N) for every rotation or None when not asked for; no gradients."""
        ks = torch.arange(self.rotations)
        return (self.push(heightmap, ks) if push else None), (self.grasp(heightmap, ks) if grasp else None)
