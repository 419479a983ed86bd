"""`stablegrasp train-perception`: the learned classifier of a camera view's perception, from simulator renders.

Each scene (seeds from ``PERCEPTION_SEED_BASE``, used by nothing else: evaluation and
``bench perception`` use 0, 1, ..., perception's development 1000-1099, RL training 1,000,000 and up)
is loaded, settled and rendered by the side camera (``--view side``) or by the wrist camera from the
overview of a cell taught as ``real teach`` teaches one (``--view wrist``,
:class:`~stablegrasp.task.sim_workcell.WristOverview`); colour and silhouette find the instances
(:func:`stablegrasp.perception.detect.perceive`), each is matched to the simulated object under it as
``bench perception`` matches, and its crop is labelled with that object's class. Unmatched instances
are left out.

``--out DIR`` receives the weights (``perception.pt`` for the side view, ``perception_wrist.pt`` for
the wrist's: copy it to ``weights/SET/`` in the package to ship it), ``training.json`` (the data and
each epoch's held-out accuracy) and ``crops.npz`` (the labelled crops: where it exists, training
starts from it without rendering again).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stablegrasp.cli.checks import check_range, check_seed
from stablegrasp.errors import UserError
from stablegrasp.interfaces import CAMERA_VIEWS
from stablegrasp.storage import atomic_write, check_output, write_json

PERCEPTION_SEED_BASE = 100_000
MAX_SCENES = 100_000
MAX_EPOCHS = 1000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-perception", help="train perception's classifier of a camera view on simulator renders")
    p.add_argument("--objects", required=True, help="object set name or settings YAML")
    p.add_argument("--out", type=Path, required=True, help="folder for the weights, the training record and the crops")
    p.add_argument("--scenes", type=int, default=500, help="rendered scenes (default 500)")
    p.add_argument("--epochs", type=int, default=30, help="passes over the crops (default 30)")
    p.add_argument("--seed", type=int, default=0, help="training seed (held-out scenes, initial weights)")
    p.add_argument("--view", choices=CAMERA_VIEWS, default="side",
                   help="the side camera's image, or the wrist camera's overview of a taught cell (default side)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stablegrasp.config import load_config
    from stablegrasp.perception.classifier import SHIPPED_NAMES, fit

    check_range("--scenes", args.scenes, 10, MAX_SCENES)
    check_range("--epochs", args.epochs, 1, MAX_EPOCHS)
    check_seed(args.seed)
    check_output(args.out, "--out", folder=True)
    cfg = load_config(args.objects, args.set)
    crops = args.out / "crops.npz"
    if crops.exists():
        data = _read_crops(crops, cfg.name, args.view)
    else:
        data = render_crops(cfg, args.scenes, args.view)
        atomic_write(crops, lambda f: np.savez_compressed(f, **data))  # type: ignore[arg-type]
    classes = [str(c) for c in data["classes"]]
    counts = np.bincount(data["labels"], minlength=len(classes))
    print(f"{len(data['labels'])} crops from {len(np.unique(data['scenes']))} scenes: "
          + ", ".join(f"{c} {n}" for c, n in zip(classes, counts)))

    def progress(epoch: int, loss: float, accuracy: float) -> None:
        print(f"epoch {epoch:3d}/{args.epochs}  loss {loss:.3f}  held-out accuracy {accuracy:.3f}", flush=True)

    classifier = fit(data["crops"], data["labels"], data["scenes"], classes, object_set=cfg.name,
                     side_m=float(data["side_m"]), epochs=args.epochs, seed=args.seed, view=args.view,
                     progress=progress)
    classifier.info["scene_seeds"] = [int(data["scenes"].min()), int(data["scenes"].max())]
    classifier.info["class_counts"] = dict(zip(classes, counts.tolist()))
    weights = args.out / SHIPPED_NAMES[args.view]
    classifier.save(weights)
    write_json(args.out / "training.json", {"objects": cfg.name, "view": args.view, **classifier.info})
    print(f"weights: {weights}")
    return 0


def render_crops(cfg, scenes: int, view_name: str = "side") -> dict[str, np.ndarray]:
    """Labelled crops of ``scenes`` scenes rendered by the camera view ``view_name``: crops (N, 4, S, S)
    uint8, labels (N,) class indices into ``classes``, scenes (N,) each crop's scene seed, and the crop
    side ``side_m``."""
    from tqdm import tqdm

    from stablegrasp.cli.bench_perception import match_to_truth
    from stablegrasp.perception.detect import crop_side_m
    from stablegrasp.task.sim_workcell import SideView, WristOverview
    from stablegrasp.world.scenes import class_names, make_scene
    from stablegrasp.world.sim import SimCell

    cell = SimCell(cfg, render_side=True)
    # Built on the empty cell; colour and silhouette only, as the classifier will be given their instances.
    view = SideView(cell, learned=False) if view_name == "side" else WristOverview(cell, learned=False)
    classes = class_names(cfg)
    crops, labels, seeds = [], [], []
    for seed in tqdm(range(PERCEPTION_SEED_BASE, PERCEPTION_SEED_BASE + scenes), unit="scene"):
        cell.load_scene(make_scene(cfg, seed))
        detections = view.detect(view.render(cell), cell.surface_z)
        truth = cell.objects()
        for i, j in match_to_truth(truth, detections):
            crops.append(detections[j].crop)
            labels.append(classes.index(truth[i].class_name))
            seeds.append(seed)
    return {"crops": np.array(crops, np.uint8), "labels": np.array(labels, np.int64),
            "scenes": np.array(seeds, np.int64), "classes": np.array(classes),
            "side_m": np.array(crop_side_m(view.models, view.world_T_camera, cell.surface_z, view.resting)),
            "objects": np.array(cfg.name), "view": np.array(view_name)}


def _read_crops(path: Path, objects: str, view: str) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in ("crops", "labels", "scenes", "classes", "side_m", "objects")}
            crops_view = str(f["view"]) if "view" in f else "side"  # crops before the wrist view's were the side camera's
    except Exception as exc:  # numpy raises many kinds for a damaged or foreign file
        raise UserError(f"{path}: not a crops file of train-perception ({type(exc).__name__})") from None
    if str(data["objects"]) != objects:
        raise UserError(f"{path}: crops of {data['objects']}, not {objects}")
    if crops_view != view:
        raise UserError(f"{path}: crops of the {crops_view} camera's view, not the {view} camera's")
    return data
