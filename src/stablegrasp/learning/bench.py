"""`stablegrasp bench train [--workers 0,1,2] [--steps N]`: training throughput and where a step's time goes.

For each worker count it trains ``ours`` in phase 2 (clutter, both primitives, both networks: the
dearer phase) for ``--steps`` actions (default 60) in a temporary run directory and reports:

- ``actions_per_wall_s``: actions the learner consumed per wall second, from its first action to its
  last (Ray's start-up, the actors' first scene builds and the first forward pass are left out;
  ``total_wall_s`` has them);
- ``actions_per_cpu_s``: the same actions per CPU second of the learner process plus the actors'
  (Ray's own daemons are not counted);
- the median seconds per action of each part: ``sim_s`` (the primitive and the re-capture, of which
  ``primitive_s`` and ``capture_s``), ``forward_s`` (both networks on the next heightmap),
  ``learn_s`` (the update on the executed action and the replay updates), ``reset_s`` (per episode),
  and with workers ``transport_s`` (Ray's share per action, :mod:`stablegrasp.learning.actors`) and
  ``actor_max_rss_mb`` (an actor's peak memory).

``--workers 0`` is the in-process loop. Each worker count runs three times on the same training
seeds: with the scene cache off, with it cold (a new cache folder: every reset a miss that also
stores its entry, what a first training run meets) and warm (the same seeds again: every reset a
hit, what a second variant or method on the same seed meets). The JSON holds one entry per worker
count under ``entries``: ``workers``, the cold run's figures, and all three under ``scene_cache``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    from stablegrasp.learning.actors import ActorPool

GOALS = {"actions_per_wall_s": 10.0, "reset_s": 0.05, "transport_share": 0.10, "actor_max_rss_mb": 1536.0}


def bench_train(args: argparse.Namespace) -> dict[str, Any]:
    import torch

    from stablegrasp.config import load_config
    from stablegrasp.world.scene_cache import CACHE_ENV

    cfg = load_config(args.objects, args.set)
    entries = []
    saved = os.environ.get(CACHE_ENV)
    try:
        for workers in args.workers:
            torch.set_num_threads(1 if workers else 2)
            runs = {}
            with tempfile.TemporaryDirectory() as cache:
                # Ray's workers inherit this process's environment when each run starts its Ray.
                for mode, where in (("off", "off"), ("cold", cache), ("warm", cache)):
                    os.environ[CACHE_ENV] = where
                    runs[mode] = _bench_one(cfg, workers, args.steps, args.seed)
                    _print(workers, mode, runs[mode])
            entries.append({"workers": workers, **runs["cold"], "scene_cache": runs})
    finally:
        if saved is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = saved
    return {"objects": cfg.name, "steps": args.steps, "entries": entries, "goals": GOALS}


def _bench_one(cfg, workers: int, steps: int, seed: int) -> dict[str, Any]:
    from stablegrasp.learning.settings import TrainSettings
    from stablegrasp.learning.trainer import Trainer
    from stablegrasp.method import Method

    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, TrainSettings(method=Method("ours"), steps=steps, seed=seed, workers=workers), Path(tmp),
                          start_phase=2)
        wall, cpu = time.perf_counter(), time.process_time()
        trainer.run(progress=False)
        total_wall, learner_cpu = time.perf_counter() - wall, time.process_time() - cpu
    arrived = trainer.arrivals
    steady_s = arrived[-1] - arrived[0]
    batches = getattr(trainer.source, "batches", [])
    actor_cpu = sum(b["cpu_s"] for b in batches)
    median = lambda values: statistics.median(values) if values else None  # noqa: E731
    entry: dict[str, Any] = {
        "actions": trainer.progress.step,
        "actions_per_wall_s": (len(arrived) - 1) / steady_s if steady_s > 0 else None,
        "actions_per_cpu_s": trainer.progress.step / (learner_cpu + actor_cpu),
        "total_wall_s": total_wall,
        "learner_cpu_s": learner_cpu,
        "actors_cpu_s": actor_cpu,
        "sim_s": median([t.sim for t in trainer.progress.times]),
        "primitive_s": median([t.sim - t.capture for t in trainer.progress.times]),
        "capture_s": median([t.capture for t in trainer.progress.times]),
        "forward_s": median([t.forward for t in trainer.progress.times]),
        "learn_s": median([t.backward + t.replay for t in trainer.progress.times]),
        "reset_s": median(trainer.reset_seconds),
        "episodes": trainer.progress.episode,
    }
    if workers:
        transport = cast("ActorPool", trainer.source).transport_s  # workers: the Ray actors
        entry.update(transport_s=transport, actor_max_rss_mb=max(b["max_rss_mb"] for b in batches),
                     transport_share=transport / max(entry["sim_s"] + entry["forward_s"], 1e-9))
    return entry


def _print(workers: int, mode: str, entry: dict[str, Any]) -> None:
    shown = ", ".join(f"{k} {v:.3g}" for k, v in entry.items() if isinstance(v, float))
    print(f"workers {workers}, scene cache {mode}: {shown}", flush=True)
