"""An appearance signature for each tooth, learnt from the tracker's recordings, measured by its replay.

    .venv/bin/python scripts/track_replay.py record --objects teeth --seeds 1000-1099 --out REC
    .venv/bin/python scripts/teeth_signature.py train REC --seeds 1000-1079 --out sig.pt [--wide]
    .venv/bin/python scripts/teeth_signature.py measure REC --seeds 1080-1099 --weights sig.pt \\
        [--cost-m 0 0.01 0.02 0.04] [--json FILE]

Every tooth is its own random shape, so a signature of the instance, not of its class, could follow a
tooth that a push carries past its neighbours. A small CNN maps a detection's crop (the classifier's
input: 64x64 RGB and mask, resampled onto the surface plane) to a unit vector. It is trained
contrastively (InfoNCE, temperature 0.1): two crops of one simulated tooth from two looks of a
recorded run, against those of 63 other teeth, each crop turned by a random angle (a tooth turned on
the surface turns its crop), its brightness changed by up to 15% and shifted by up to 5%. A crop is
the tooth's when a simulated tooth lies within ``track_replay.SEEN_MM`` of the detection.

``measure`` gives (1) rank 1: for each tooth seen at two consecutive looks, whether the detection
nearest to it by signature, among those within the planner's gate at the second look, is that tooth,
against the nearest by position, for every tooth and for the teeth moved more than 20 mm; and (2) the
replay's outcomes (:func:`track_replay.replay`) with the tracker's pair cost plus
``cost_m`` x (1 - cosine similarity). Train and measure on seeds the demo does not use (its are 0-19).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from track_replay import SEEN_MM, looks_crops, replay

from stablegrasp.cli.record import seeds_type
from stablegrasp.perception.tracking import Tracker

BATCH = 64  # teeth per contrastive batch
MOVED_MM = 20.0


class Signature(nn.Module):
    """Crops (B, 4, 64, 64) uint8 -> unit vectors (B, 32)."""

    def __init__(self, wide: bool = False) -> None:
        super().__init__()
        widths = [4, 32, 64, 128, 128] if wide else [4, 16, 32, 64, 64]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Conv2d(a, b, 3, stride=2, padding=1), nn.BatchNorm2d(b), nn.ReLU()]
        self.body = nn.Sequential(*layers, nn.Conv2d(widths[-1], widths[-1], 3, padding=1), nn.ReLU())
        self.head = nn.Linear(widths[-1], 32)

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.head(self.body(crops.float() / 255.0).mean(dim=(2, 3))), dim=1)


def labelled_looks(folder: Path, seeds: set[int]) -> list[tuple[int, list[dict], list[np.ndarray | None]]]:
    """(seed, looks, crops per look) of the recordings of ``seeds``; each detection of a look gets
    ``tooth``: the simulated tooth within SEEN_MM of it, or None."""
    runs = []
    for path in sorted(folder.glob("looks_*.json"), key=lambda p: int(p.stem.split("_")[1])):
        run = json.loads(path.read_text())
        if run["seed"] not in seeds:
            continue
        for look in run["looks"]:
            truth = [(t["id"], np.asarray(t["xy"])) for t in look["truth"]]
            for d in look["detections"]:
                mm = [1e3 * np.hypot(*(np.asarray(d["xy"]) - xy)) for _, xy in truth]
                d["tooth"] = truth[int(np.argmin(mm))][0] if mm and min(mm) < SEEN_MM else None
        runs.append((run["seed"], run["looks"], looks_crops(path, run["looks"])))
    return runs


def augment(crops: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Turned by a random angle, shifted by up to 5% and brightened or darkened by up to 15%."""
    n = crops.shape[0]
    angle = torch.rand(n, generator=gen) * 2 * math.pi
    shift = (torch.rand(n, 2, generator=gen) - 0.5) * 0.1
    cos, sin = torch.cos(angle), torch.sin(angle)
    theta = torch.stack([torch.stack([cos, -sin, shift[:, 0]], 1), torch.stack([sin, cos, shift[:, 1]], 1)], 1)
    x = crops.float()
    turned = F.grid_sample(x, F.affine_grid(theta, list(x.shape), align_corners=False), align_corners=False,
                           padding_mode="border")
    gain = 1 + (torch.rand(n, 1, 1, 1, generator=gen) - 0.5) * 0.3
    return torch.cat([(turned[:, :3] * gain).clamp(0, 255), turned[:, 3:]], 1)


def train(folder: Path, seeds: set[int], out: Path, epochs: int, wide: bool, seed: int) -> None:
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    crops, views = [], {}  # views: (seed, tooth) -> indices of its crops
    for run_seed, looks, per_look in labelled_looks(folder, seeds):
        for look, mine in zip(looks, per_look):
            for d, crop in zip(look["detections"], [] if mine is None else mine):
                if d["tooth"] is not None:
                    views.setdefault((run_seed, d["tooth"]), []).append(len(crops))
                    crops.append(crop)
    teeth = [v for v in views.values() if len(v) > 1]
    x = torch.as_tensor(np.asarray(crops))
    print(f"{len(crops)} crops of {len(teeth)} teeth seen at least twice", flush=True)
    net = Signature(wide)
    optimiser = torch.optim.Adam(net.parameters(), 1e-3, weight_decay=1e-5)
    for epoch in range(epochs):
        order, total = torch.randperm(len(teeth), generator=gen).tolist(), 0.0
        for b in range(0, len(order) - BATCH + 1, BATCH):
            pairs = [teeth[i] for i in order[b:b + BATCH]]
            picks = [torch.randperm(len(v), generator=gen)[:2].tolist() for v in pairs]
            a = net(augment(x[[v[p[0]] for v, p in zip(pairs, picks)]], gen))
            p = net(augment(x[[v[p[1]] for v, p in zip(pairs, picks)]], gen))
            logits, labels = a @ p.T / 0.1, torch.arange(len(pairs))
            loss = (F.cross_entropy(logits, labels) + F.cross_entropy(logits.T, labels)) / 2
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item()
        print(f"epoch {epoch}: loss {total:.2f}", flush=True)
    torch.save({"wide": wide, "state": net.state_dict(), "seeds": sorted(seeds), "epochs": epochs}, out)


def load(weights: Path) -> Signature:
    saved = torch.load(weights, weights_only=True)
    net = Signature(saved["wide"])
    net.load_state_dict(saved["state"])
    return net.eval()


def embed(net: Signature, crops: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return net(torch.as_tensor(np.asarray(crops))).numpy()


def rank_one(folder: Path, seeds: set[int], net: Signature, gate_m: float) -> dict:
    """Rank 1 by signature and by position among the detections within ``gate_m`` at the next look."""
    counts = {k: {"teeth": 0, "by_signature": 0, "by_position": 0} for k in ("all", f"moved_over_{MOVED_MM:.0f}_mm")}
    for _, looks, per_look in labelled_looks(folder, seeds):
        signatures = [None if c is None or not len(c) else embed(net, c) for c in per_look]  # each look once
        for (a, b), (ea, eb) in zip(zip(looks[:-1], looks[1:]), zip(signatures[:-1], signatures[1:])):
            if ea is None or eb is None:
                continue
            xy_b = np.array([d["xy"] for d in b["detections"]])
            for i, d in enumerate(a["detections"]):
                same = [j for j, e in enumerate(b["detections"]) if d["tooth"] is not None and e["tooth"] == d["tooth"]]
                distance = np.hypot(*(xy_b - np.asarray(d["xy"])).T)
                near = np.flatnonzero(distance < gate_m)
                if len(same) != 1 or same[0] not in near:
                    continue
                moved = 1e3 * distance[same[0]] > MOVED_MM
                for key in ("all", f"moved_over_{MOVED_MM:.0f}_mm") if moved else ("all",):
                    counts[key]["teeth"] += 1
                    counts[key]["by_signature"] += int(near[np.argmax(eb[near] @ ea[i])] == same[0])
                    counts[key]["by_position"] += int(near[np.argmin(distance[near])] == same[0])
    return counts


class SignatureTracker(Tracker):
    """The planner's tracker, whose pair cost also holds ``cost_m`` x (1 - cosine similarity) of the
    crops' signatures."""

    net: Signature
    cost_m: float = 0.0

    def pair_cost(self, old, new) -> np.ndarray:
        cost = super().pair_cost(old, new)
        if not (self.cost_m and len(old) and len(new)):
            return cost
        similarity = embed(self.net, np.stack([d.crop for d in old])) @ embed(self.net, np.stack([d.crop for d in new])).T
        return cost + self.cost_m * (1 - similarity)


def with_signature(net: Signature, cost_m: float):
    """A tracker factory for :func:`track_replay.replay`."""

    def make(stroke_m: float) -> SignatureTracker:
        tracker = SignatureTracker.for_push(stroke_m)
        tracker.net, tracker.cost_m = net, cost_m
        return tracker

    return make


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train")
    t.add_argument("folder", type=Path)
    t.add_argument("--seeds", type=seeds_type, required=True, help="the recordings to train on: 1000-1079, 3 or 0,4,7-9")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--wide", action="store_true", help="twice the channels")
    t.add_argument("--seed", type=int, default=0)
    m = sub.add_parser("measure")
    m.add_argument("folder", type=Path)
    m.add_argument("--seeds", type=seeds_type, required=True, help="the recordings to measure on")
    m.add_argument("--weights", type=Path, required=True)
    m.add_argument("--cost-m", type=float, nargs="+", default=[0.0, 0.01, 0.02, 0.04])
    m.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = set(args.seeds)
    if args.command == "train":
        train(args.folder, seeds, args.out, args.epochs, args.wide, args.seed)
        return
    from stablegrasp.config import load_config

    net = load(args.weights)
    stroke = load_config("teeth").primitive.push_length_m
    result = {"seeds": args.seeds, "weights": str(args.weights),
              "rank_one": rank_one(args.folder, seeds, net, Tracker.for_push(stroke).gate_m),
              "replay": {str(c): replay(args.folder, with_signature(net, c), seeds)["outcomes"] for c in args.cost_m}}
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
