"""`stablegrasp bench perception`: accuracy of perception on seeded scenes, from the side camera
or (``--view wrist``) from the wrist camera's overview, taught as a real cell is
(:class:`~stablegrasp.task.sim_workcell.WristOverview`).

Each scene is loaded and settled in the simulated cell, rendered by the side camera at the size
perception asks for the set (``side_image_size``: 640x480, or 1280x960 for small objects), and perceived with nothing but the image, the camera calibration, the empty cell's image and
the set's models (and its shipped classifier, unless ``--classes-by shape``). Detections are matched one-to-one to the true objects by centre distance (within
``MATCH_GATE_M``); the figures are the centre error of matched objects (median, 95th percentile), the
identification accuracy (true objects matched to a detection of the right class / all true objects),
the classification accuracy (matched objects whose detection names their class / matched objects),
missed objects (true objects without a detection), spurious detections and the confusions (matched
objects given another class, counted as "true -> detected"). How much of each object the others
hide is measured from the simulator (:meth:`~stablegrasp.world.sim.SimCell.visible_fractions`: its
pixels in the image over its pixels with every other object hidden), and the objects, the identified
and the missed are counted by that fraction (``by_visible_fraction``, bins ``VISIBLE_BINS``), so that
a miss says whether any camera there could have seen the object. Time per image is
perception's alone, on one thread of every library (``perceive_ms_median`` wall, ``perceive_cpu_ms_median`` CPU);
the simulator's rendering is reported beside it (``render_ms_median``), since a real camera
delivers the image instead.

Perception was developed on scene seeds 1000-1099; any other range, such as the default from 0, keeps the benchmark
on scenes it never saw (a range overlapping them prints a warning).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the simulator and perception load only when the command runs
    from stablegrasp.perception.detect import Detection
    from stablegrasp.interfaces import ObjectState


MATCH_GATE_M = 0.03
VISIBLE_BINS = (0.0, 0.25, 0.5, 1.0)  # edges of the visible fraction's bins, each [lo, hi), the last closed
DEVELOPMENT_SEEDS = range(1000, 1100)


def match_to_truth(truth: Sequence[ObjectState], detections: Sequence[Detection]) -> list[tuple[int, int]]:
    """One-to-one pairs (i, j) of the simulator's objects and detections, nearest centres within
    ``MATCH_GATE_M``: how the benchmark scores perception and how train-perception labels crops."""
    from stablegrasp.perception.tracking import match

    return match(np.array([t.pose[:2, 3] for t in truth]).reshape(-1, 2),
                 np.array([d.center_xy for d in detections]).reshape(-1, 2), MATCH_GATE_M)


def bench_perception(args: argparse.Namespace) -> dict[str, Any]:
    from stablegrasp.cli.bench import one_thread
    from stablegrasp.config import config_to_dict, load_config
    from stablegrasp.task.sim_workcell import SideView, WristOverview
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    scenes = args.scenes
    seeds = range(args.seed, args.seed + scenes)
    if set(seeds) & set(DEVELOPMENT_SEEDS):
        print(f"warning: seeds {seeds.start}-{seeds.stop - 1} overlap the development seeds 1000-1099")
    cfg = load_config(args.objects, args.set)
    cell = SimCell(cfg, render_side=True)
    learned = args.classes_by == "learned"
    if args.view == "wrist":
        view: SideView | WristOverview = WristOverview(cell, learned=learned)  # taught on the empty cell and one part of each class
    else:
        view = SideView(cell, learned=learned)  # the empty cell, arm at home

    errors_mm: list[float] = []
    times_ms: list[float] = []
    cpu_ms: list[float] = []  # what the wall time is when nothing else shares the core
    render_ms: list[float] = []  # the simulator's, not perception's: a real camera delivers the image
    objects = identified = missed = spurious = 0
    confusions: dict[str, int] = {}
    by_visible = np.zeros((len(VISIBLE_BINS) - 1, 3), int)  # per bin: objects, identified, missed
    with one_thread():  # the goal is per image on one core
        for seed in seeds:
            cell.load_scene(make_scene(cfg, seed))
            start = time.perf_counter()
            rgb = view.render(cell)
            render_ms.append(1e3 * (time.perf_counter() - start))
            start, cpu = time.perf_counter(), time.process_time()
            detections = view.detect(rgb, cell.surface_z)
            times_ms.append(1e3 * (time.perf_counter() - start))
            cpu_ms.append(1e3 * (time.process_time() - cpu))
            truth = cell.objects()
            pairs = match_to_truth(truth, detections)
            fractions = cell.visible_fractions(view.camera, *view.size)
            found = {i: truth[i].class_name == detections[j].class_name for i, j in pairs}
            for i, t in enumerate(truth):
                row = min(int(np.searchsorted(VISIBLE_BINS, fractions[t.id], side="right")) - 1, len(by_visible) - 1)
                by_visible[row] += (1, found.get(i, False), i not in found)
            objects += len(truth)
            missed += len(truth) - len(pairs)
            spurious += len(detections) - len(pairs)
            for i, j in pairs:
                errors_mm.append(1e3 * float(np.linalg.norm(truth[i].pose[:2, 3] - np.array(detections[j].center_xy))))
                identified += truth[i].class_name == detections[j].class_name
                if truth[i].class_name != detections[j].class_name:
                    pair = f"{truth[i].class_name} -> {detections[j].class_name}"
                    confusions[pair] = confusions.get(pair, 0) + 1
    return {
        "objects": cfg.name,
        "scenes": scenes,
        "seeds": [seeds.start, seeds.stop - 1],
        "development_seeds": [DEVELOPMENT_SEEDS.start, DEVELOPMENT_SEEDS.stop - 1],
        "true_objects": objects,
        "center_error_mm_median": float(np.median(errors_mm)) if errors_mm else None,
        "center_error_mm_p95": float(np.percentile(errors_mm, 95)) if errors_mm else None,
        "identification_accuracy": identified / objects if objects else None,
        "classification_accuracy": identified / (objects - missed) if objects > missed else None,
        "missed_objects": missed,
        "missed_fraction": missed / objects if objects else None,
        "spurious_detections": spurious,
        "by_visible_fraction": [{"visible": [lo, hi], "objects": int(n), "identified": int(k), "missed": int(m)}
                                for lo, hi, (n, k, m) in zip(VISIBLE_BINS, VISIBLE_BINS[1:], by_visible)],
        "confusions": dict(sorted(confusions.items(), key=lambda kv: -kv[1])),
        "perceive_ms_median": statistics.median(times_ms),
        "perceive_cpu_ms_median": statistics.median(cpu_ms),
        "render_ms_median": statistics.median(render_ms),
        "match_gate_m": MATCH_GATE_M,
        "view": args.view,
        "taught_colours": ({k: [round(float(x), 4) for x in v] for k, v in sorted(view.class_colours.items())}
                           if view.class_colours else None),
        "image_size": list(view.size),
        "resting": view.resting,
        "classes_by": view.classes_by,
        "object_areas_cm2": {k: round(1e4 * v, 3) for k, v in sorted((view.object_areas or {}).items())},
        "classifier": {k: v for k, v in view.classifier.info.items() if k != "history"} if view.classifier else None,
        "goals": {"center_error_mm_median": 5.0, "identification_accuracy": 0.95},
        "settings": config_to_dict(cfg),
    }
