"""The scene cache (world.scene_cache): a cached reset is the fresh one bit for bit; what the key
follows; corrupt entries are never used; writes are atomic; eviction; the environment switches.

A small suspension scene (3 parts) keeps the one fresh build each test needs to about a second.
"""

from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest

import stablegrasp
from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.learning.rewards import make_reward
from stablegrasp.method import Method
from stablegrasp.primitive import Primitive
from stablegrasp.world import scene_cache, scenes
from stablegrasp.world.env import GraspEnv
from stablegrasp.world.objects.model import Scene
from stablegrasp.world.scene_cache import CACHE_ENV, MAX_GB_ENV, CorruptEntry, SceneCache, entry_key, key_fields
from stablegrasp.world.sim import SimCell
from test_cell import box_scene  # tests/ is on sys.path under pytest
from test_env import make_env

CFG = load_config("suspension").replace(**{"scene.min_objects": 3, "scene.max_objects": 3})
SEED = 4


def cached_env(monkeypatch, folder: Path) -> GraspEnv:
    monkeypatch.setenv(CACHE_ENV, str(folder))
    return GraspEnv(CFG, reward=make_reward(Method("ours"), CFG.reward))


def count_builds(monkeypatch) -> list[int]:
    """Seeds that make_scene is asked for from now on (a cache hit asks for none)."""
    seeds: list[int] = []
    make = scenes.make_scene

    def counted(cfg, seed, phase="clutter", mesh_dir=None):
        seeds.append(seed)
        return make(cfg, seed, phase, mesh_dir)

    monkeypatch.setattr(scenes, "make_scene", counted)
    return seeds


# The sparse constraint Jacobian's structure: a dense-Jacobian model (mj_isSparse false) never writes
# it, so it holds whatever the arena held before (in a fresh build, a scratch MjData's bytes).
SPARSE_ONLY = {"efc_J_colind", "efc_J_rowadr", "efc_J_rownnz", "efc_J_rowsuper"}


def data_arrays(sim: SimCell) -> dict[str, np.ndarray]:
    """Every array of the cell's MjData, copied: the state and everything mj_forward derives."""
    assert not mujoco.mj_isSparse(sim.model)
    arrays = {}
    for name in sorted(set(dir(sim.data)) - SPARSE_ONLY):
        value = getattr(sim.data, name) if not name.startswith("_") else None
        if isinstance(value, np.ndarray):
            arrays[name] = value.copy()
    return arrays


def assert_same_scene(a: Scene, b: Scene) -> None:
    assert (a.object_set, a.target_id, a.seed, a.settle, a.meta) == (b.object_set, b.target_id, b.seed, b.settle, b.meta)
    assert len(a.objects) == len(b.objects)
    for p, q in zip(a.objects, b.objects):
        assert (p.id, p.model.class_name, p.model.rgba, p.model.mass_kg) == (q.id, q.model.class_name, q.model.rgba, q.model.mass_kg)
        assert np.array_equal(p.position, q.position) and np.array_equal(p.quaternion, q.quaternion)
        for m, n in zip((*p.model.collision, p.model.visual), (*q.model.collision, q.model.visual), strict=True):
            assert np.array_equal(m.vertices, n.vertices) and np.array_equal(m.faces, n.faces)


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> tuple[SceneCache, str]:
    """One entry, stored by a miss: (cache, key)."""
    cache = SceneCache(tmp_path_factory.mktemp("scenes"), max_bytes=10**12)
    cache.load_scene(SimCell(CFG), SEED, "clutter")
    return cache, entry_key(key_fields(CFG, SEED, "clutter"))


def copy_of(stored: tuple[SceneCache, str], folder: Path) -> SceneCache:
    cache, key = stored
    for kind in ("mjb", "npz"):
        shutil.copy(cache.path(key, kind), folder)
    return SceneCache(folder, cache.max_bytes)


def test_a_cached_reset_is_the_fresh_reset_bit_for_bit(tmp_path, monkeypatch):
    env = cached_env(monkeypatch, tmp_path)
    builds = count_builds(monkeypatch)
    n = CFG.heightmap.pixels
    runs = []
    for _ in range(2):  # a miss (built from scratch, then stored), then a hit
        obs, _ = env.reset(seed=SEED)
        sim = env.sim
        run = {"obs": obs["heightmap"], "state": sim.settled_state(), "data": data_arrays(sim),
               "classes": dict(sim._classes), "bodies": dict(sim.index.object_bodies), "removed": set(sim._removed),
               "scene": env.scene, "side": sim.render_side(64, 48)}
        after, reward, terminated, truncated, info = env.step((Primitive.GRASP, 0, n // 2, n // 2))  # at the target
        info.pop("seconds", None)  # wall time
        run.update(after=after["heightmap"], step=(reward, terminated, truncated, info), qpos=sim.data.qpos.copy())
        mujoco.mj_step(sim.model, sim.data, nstep=300)
        run["stepped"] = sim.data.qpos.copy()
        runs.append(run)
    fresh, cached = runs
    assert builds == [SEED]
    assert fresh["step"][3]["executed"]  # the grasp ran, with contacts, and both cells saw the same
    for name in ("obs", "state", "side", "after", "qpos", "stepped"):
        assert np.array_equal(fresh[name], cached[name], equal_nan=True), name
    assert [n for n, a in fresh["data"].items() if not np.array_equal(a, cached["data"][n])] == []
    for name in ("classes", "bodies", "removed", "step"):
        assert fresh[name] == cached[name], name
    assert_same_scene(fresh["scene"], cached["scene"])


def test_the_key_follows_what_decides_the_scene(monkeypatch):
    key = entry_key(key_fields(CFG, SEED, "clutter"))
    assert entry_key(key_fields(CFG, SEED, "clutter")) == key
    others = [
        key_fields(CFG, SEED + 1, "clutter"),
        key_fields(CFG, SEED, "alone"),
        key_fields(CFG.replace(**{"scene.spread_m": 0.05}), SEED, "clutter"),
        key_fields(CFG.replace(**{"scene.settle_s": 0.5}), SEED, "clutter"),
        key_fields(CFG.replace(**{"camera.width": 160, "camera.height": 120}), SEED, "clutter"),
        key_fields(CFG.replace(surface="bin"), SEED, "clutter"),
    ]
    assert all(entry_key(f) != key for f in others)
    after_reset = CFG.replace(**{"learning.learning_rate": 1e-3, "primitive.hold_s": 1.0, "entropy.threshold": 0.5})
    assert entry_key(key_fields(after_reset, SEED, "clutter")) == key
    monkeypatch.setattr(stablegrasp, "__version__", "99.0")
    assert entry_key(key_fields(CFG, SEED, "clutter")) != key


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garble(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _other_model(path: Path) -> None:  # a sound model file, of another cell (the empty one)
    model = SimCell(CFG).model
    data = np.empty(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, data)
    path.write_bytes(data.tobytes())


@pytest.mark.parametrize("kind, corrupt", [
    ("mjb", _truncate), ("mjb", _garble), ("mjb", _other_model),
    ("npz", _truncate), ("npz", _garble), ("npz", lambda p: p.write_bytes(b"not a zip")),
])
def test_a_corrupt_entry_is_never_used(stored, tmp_path, kind, corrupt):
    cache = copy_of(stored, tmp_path)
    key = stored[1]
    corrupt(cache.path(key, kind))
    with pytest.raises(CorruptEntry):
        cache._read(key, key_fields(CFG, SEED, "clutter"))


def test_an_entry_made_for_other_settings_is_never_used(stored, tmp_path):
    cache = copy_of(stored, tmp_path)
    other = key_fields(CFG, SEED + 1, "clutter")
    for kind in ("mjb", "npz"):  # the files of one key, found under another's name
        cache.path(stored[1], kind).rename(cache.path(entry_key(other), kind))
    with pytest.raises(CorruptEntry, match="other settings"):
        cache._read(entry_key(other), other)


def test_a_corrupt_entry_is_rebuilt_and_stored_sound(stored, tmp_path, monkeypatch, capsys):
    cache = copy_of(stored, tmp_path)
    key, fields = stored[1], key_fields(CFG, SEED, "clutter")
    _garble(cache.path(key, "mjb"))
    builds = count_builds(monkeypatch)
    sim = SimCell(CFG)
    cache.load_scene(sim, SEED, "clutter")
    assert builds == [SEED]
    assert f"entry {key} not used" in capsys.readouterr().err
    scene, model, state = cache._read(key, fields)  # sound again, and it is what the rebuild left
    assert np.array_equal(state, sim.settled_state())


def test_two_writers_of_one_entry_leave_it_whole_and_a_failed_write_leaves_nothing(stored, tmp_path, monkeypatch):
    key, fields = stored[1], key_fields(CFG, SEED, "clutter")
    sim = SimCell(CFG)
    scene = stored[0].load_scene(sim, SEED, "clutter")  # a hit: the cell as the entry restores it
    cache = SceneCache(tmp_path / "both", 10**12)
    writers = [threading.Thread(target=cache._write, args=(key, fields, sim, scene)) for _ in range(2)]
    for w in writers:
        w.start()
    for w in writers:
        w.join()
    assert sorted(p.name for p in cache.folder.iterdir()) == [f"{key}.mjb", f"{key}.npz"]
    assert np.array_equal(cache._read(key, fields)[2], sim.settled_state())

    def fail_midway(f, **arrays):
        f.write(b"PK half an npz")
        raise OSError("disk full")

    monkeypatch.setattr(scene_cache.np, "savez", fail_midway)
    broken = SceneCache(tmp_path / "broken", 10**12)
    with pytest.raises(OSError):
        broken._write(key, fields, sim, scene)
    assert [p.name for p in broken.folder.iterdir()] == [f"{key}.mjb"]  # no npz, no temporary: a miss


def test_eviction_drops_the_least_recently_used_entries_first(tmp_path):
    keys = [f"{i:032x}" for i in range(4)]
    for age, key in zip((100, 200, 300, 50), keys):  # keys[3] is the oldest, and the one just written
        for name, size in ((f"{key}.mjb", 1000), (f"{key}.npz", 100), (f".{key}.mjb.x1y2.tmp", 0)):
            path = tmp_path / name
            path.write_bytes(b"x" * size)
            os.utime(path, (age, age))
    (tmp_path / "notes.txt").write_bytes(b"x" * 5000)  # not the cache's: never touched
    SceneCache(tmp_path, max_bytes=2300)._evict(keep=keys[3])
    left = {p.name.lstrip(".").split(".")[0] for p in tmp_path.iterdir()}
    assert left == {keys[2], keys[3], "notes"}


def test_eviction_survives_another_process_deleting_entries_meanwhile(tmp_path, monkeypatch):
    """Two actors write and evict one cache: a file listed by one may be gone before it is looked at."""
    keys = [f"{i:032x}" for i in range(3)]
    for key in keys:
        for name in (f"{key}.mjb", f"{key}.npz"):
            (tmp_path / name).write_bytes(b"x" * 1000)
    real_scandir = os.scandir

    class Vanishing:
        def __init__(self, folder):
            self.listing = real_scandir(folder)

        def __enter__(self):
            items = list(self.listing)
            for item in items:
                if item.name.startswith(keys[0]):  # the other process evicted this entry just now
                    os.unlink(item.path)
            return iter(items)

        def __exit__(self, *exc):
            self.listing.close()

    monkeypatch.setattr(os, "scandir", Vanishing)
    SceneCache(tmp_path, max_bytes=2500)._evict(keep=keys[2])
    assert {p.name.split(".")[0] for p in tmp_path.iterdir()} == {keys[2]}


def test_a_hit_counts_as_a_use(stored, tmp_path):
    cache = copy_of(stored, tmp_path)
    npz = cache.path(stored[1], "npz")
    os.utime(npz, (100, 100))
    cache._read(stored[1], key_fields(CFG, SEED, "clutter"))
    assert npz.stat().st_mtime > 100


def test_the_environment_turns_off_and_relocates_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, "off")
    assert SceneCache.from_environment() is None
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "elsewhere"))
    monkeypatch.setenv(MAX_GB_ENV, "2.5")
    cache = SceneCache.from_environment()
    assert (cache.folder, cache.max_bytes) == (tmp_path / "elsewhere", 2_500_000_000)
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.delenv(MAX_GB_ENV)
    monkeypatch.setenv("STABLEGRASP_CACHE", str(tmp_path))  # the mesh cache's folder
    cache = SceneCache.from_environment()
    assert (cache.folder, cache.max_bytes) == (tmp_path / "scenes", int(scene_cache.DEFAULT_MAX_GB * 1e9))
    monkeypatch.setenv(MAX_GB_ENV, "lots")
    with pytest.raises(UserError, match=MAX_GB_ENV):
        SceneCache.from_environment()


def test_only_seeded_scenes_of_the_default_cell_and_factory_are_cached(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert make_env(CFG).scene_cache is None  # a fake cell and scene factory: the key cannot describe them
    env = GraspEnv(CFG, reward=make_reward(Method("ours"), CFG.reward))
    assert env.scene_cache is not None
    case = box_scene([((0.04, 0.04, 0.04), 0.0, 0.0, 0.0)])  # given explicitly, as VPG's test cases are
    env.reset(seed=0, options={"scene": case})
    assert env.scene is case and not any(tmp_path.iterdir())
