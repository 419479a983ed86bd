import dataclasses

import mujoco
import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.world import scenes
from stablegrasp.world.objects import ycb
from stablegrasp.world.objects.rest import table_model

@pytest.fixture
def small_ycb(tmp_path, monkeypatch):
    """Two YCB objects decomposed into a fresh cache: CI never builds the whole set."""
    models = ycb.ycb_models(["012_strawberry", "014_lemon"], cache_dir=tmp_path)
    monkeypatch.setattr(scenes, "ycb_models", lambda: models)

def object_contacts(scene) -> int:
    model = table_model(scene)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table = model.body("table").id
    return sum(
        1 for c in data.contact[: data.ncon]
        if table not in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
    )


@pytest.mark.parametrize("name", ["suspension", "teeth", "ycb", "blocks"])
def test_same_seed_same_scene_other_seed_other_scene(name, small_ycb):
    cfg = load_config(name)
    a, b, c = scenes.make_scene(cfg, 7), scenes.make_scene(cfg, 7), scenes.make_scene(cfg, 8)
    assert [p.model.class_name for p in a.objects] == [p.model.class_name for p in b.objects]
    assert np.array_equal(np.array([p.position for p in a.objects]), np.array([p.position for p in b.objects]))
    assert not np.array_equal(np.array([p.position for p in a.objects])[:1], np.array([p.position for p in c.objects])[:1])
    assert cfg.scene.min_objects <= len(a.objects) <= cfg.scene.max_objects
    assert a.target_id == 0 and a.settle and [p.id for p in a.objects] == list(range(len(a.objects)))
    assert object_contacts(a) == 0  # nothing starts inside anything


@pytest.mark.parametrize("name", ["suspension", "teeth", "blocks"])
def test_alone_is_the_target_near_the_centre(name):
    scene = scenes.make_scene(load_config(name), 3, phase="alone")
    assert len(scene.objects) == 1
    assert np.linalg.norm(scene.objects[0].position[:2]) <= scenes.TARGET_RADIUS_M


def test_packed_suspension_scene_is_tight_and_settles_in_place():
    from stablegrasp.world.objects.rest import rest_movement

    scene = scenes.make_scene(load_config("suspension"), 11)
    centres = np.array([p.position[:2] for p in scene.objects])
    assert np.linalg.norm(centres - centres[0], axis=1).max() < 0.15
    assert rest_movement(scene, seconds=1.0).max() < 0.03


def test_rows_stand_blocks_edge_to_edge_at_one_height():
    import shapely
    from scipy.spatial.transform import Rotation

    from stablegrasp.world.objects.rest import rest_movement

    cfg = load_config("blocks", ["scene.layout=rows"])
    scene = scenes.make_scene(cfg, 4)
    assert object_contacts(scene) == 0
    outlines = []
    for p in scene.objects:
        points = Rotation.from_quat(p.quaternion, scalar_first=True).apply(
            np.concatenate([c.vertices for c in p.model.collision])) + p.position
        assert abs(np.ptp(points[:, 2]) - scenes.ROW_HEIGHT_M) < 0.004  # each on its 50 mm face
        outlines.append(shapely.MultiPoint(points[:, :2]).convex_hull)
    gaps = np.array([[a.distance(b) for b in outlines] for a in outlines]) + np.eye(len(outlines))
    assert (gaps.min(axis=1) <= scenes.ROW_GAP_M[1] + 1e-4).all()  # every block beside another
    assert rest_movement(scene, seconds=1.0).max() < 0.01  # standing, they stay where they were set


def test_covered_lays_a_block_on_the_target_that_stays_there():
    from stablegrasp.world.sim import SimCell

    cfg = load_config("blocks", ["scene.layout=covered"])
    scene = scenes.make_scene(cfg, 3)
    target, cover = scene.objects[0], scene.objects[-1]
    assert np.hypot(*(cover.position[:2] - target.position[:2])) <= scenes.COVER_OFFSET_M + 1e-9
    cell = SimCell(cfg)
    cell.load_scene(scene)  # dropped and settled
    at = {o.id: o.pose[:3, 3] for o in cell.objects()}
    assert at[cover.id][2] > at[target.id][2] + 0.02  # still on the target's top, not slid off
    assert np.hypot(*(at[cover.id][:2] - at[target.id][:2])) < 0.03
    with pytest.raises(UserError, match="min_objects must be >= 2"):
        load_config("blocks", ["scene.layout=covered", "scene.min_objects=1", "scene.max_objects=1"])


def test_teeth_are_poured_onto_each_other():
    scene = scenes.make_scene(load_config("teeth"), 5)
    assert len(scene.objects) >= 20
    heights = np.array([p.position[2] for p in scene.objects])
    assert (heights > 0.04).sum() >= 3  # some start on top of others


def test_blocks_scene_uses_distinct_vpg_colours():
    scene = scenes.make_scene(load_config("blocks"), 2)
    assert len({p.model.rgba for p in scene.objects}) == len(scene.objects)


def test_unknown_set_and_phase_are_user_errors():
    cfg = load_config("blocks")
    with pytest.raises(UserError, match="unknown object set 'forks'"):
        scenes.make_scene(dataclasses.replace(cfg, name="forks"), 0)
    with pytest.raises(UserError, match="unknown scene phase"):
        scenes.make_scene(cfg, 0, phase="later")


def test_scene_command_writes_png_and_json(tmp_path):
    import json

    from stablegrasp.cli.main import main

    case = scenes.DEFAULT_MESH_DIR.parent.parent / "test-cases" / "test-10-obj-03.txt"
    png, report = tmp_path / "scene.png", tmp_path / "scene.json"
    assert main(["scene", "--objects", "blocks", "--case", str(case), "--save", str(png), "--json", str(report)]) == 0
    assert png.stat().st_size > 10_000
    data = json.loads(report.read_text())
    assert len(data["objects"]) == 10 and data["target_id"] == 0
    assert {"id", "class", "position", "quaternion"} <= set(data["objects"][0])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--objects", "spoons"], "unknown object set"),
        (["--objects", "suspension", "--case", "x.txt"], "use --objects blocks"),
        (["--objects", "blocks", "--case", "missing.txt"], "case file not found"),
    ],
)
def test_scene_command_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    from stablegrasp.cli.main import main

    assert main(["scene", *argv, "--save", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
