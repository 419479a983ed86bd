"""Teaching perception a cell: a part's colour, the taught folder on disk, the overview's pose check,
and perception with taught colours on the simulated wrist camera's overview."""

import json

import cv2
import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.errors import UserError
from stablegrasp.geometry.heightmap import Intrinsics
from stablegrasp.perception.teaching import Appearance, class_colour, read_appearance, write_appearance

GREY = (120, 118, 110)
RED = np.array([200, 40, 30])
INTRINSICS = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)


def _scene(colour=RED, highlight=True):
    """A grey table with a disc of ``colour``, a white highlight on it and a rim blended into the table."""
    background = np.zeros((120, 160, 3), np.uint8) + np.array(GREY, np.uint8)
    image = background.copy()
    cv2.circle(image, (80, 60), 30, tuple(int(c) for c in (RED + np.array(GREY)) // 2), -1)  # the blended rim
    cv2.circle(image, (80, 60), 28, tuple(int(c) for c in colour), -1)
    if highlight:
        cv2.circle(image, (72, 52), 8, (235, 200, 195), -1)  # the light's reflection, towards white
    return image, background


def _appearance():
    pose = np.eye(4)
    pose[:3, 3] = (0.0, 0.0, 0.45)
    image, background = _scene()
    return Appearance("suspension", INTRINSICS, pose, background).taught("cap", image)


def test_a_part_s_colour_is_its_surface_s_not_its_highlight_s_or_rim_s():
    colour, pixels = class_colour(*_scene())
    np.testing.assert_allclose(colour, RED / RED.sum(), atol=0.005)
    assert pixels > 1500  # the disc less its rim


def test_a_class_taught_again_keeps_the_more_saturated_colour():
    appearance = _appearance()  # taught on a red disc
    pink = _scene(colour=(230, 150, 140))[0]  # the same part's face turned up to the light
    assert appearance.taught("cap", pink) is appearance
    pale = Appearance("suspension", INTRINSICS, appearance.world_T_camera, appearance.background).taught("cap", pink)
    again = pale.taught("cap", _scene()[0])
    np.testing.assert_allclose(again.colours["cap"], RED / RED.sum(), atol=0.005)
    assert pale.colours["cap"][0] < again.colours["cap"][0]


def test_nothing_under_the_camera_or_an_overexposed_part_is_refused_in_one_line():
    image, background = _scene()
    with pytest.raises(UserError, match="nothing differs from the empty cell"):
        class_colour(background, background)
    with pytest.raises(UserError, match="clipped"):
        class_colour(_scene(colour=(255, 255, 250), highlight=False)[0], background)


def test_a_taught_folder_reads_back_as_it_was_written(tmp_path):
    appearance = _appearance()
    write_appearance(tmp_path, appearance)
    back = read_appearance(tmp_path, "suspension")
    assert back.intrinsics == INTRINSICS and (back.background == appearance.background).all()
    np.testing.assert_allclose(back.colours["cap"], appearance.colours["cap"])
    assert back.pixels == appearance.pixels and back.missing(["cap", "shaft"]) == ["shaft"]
    assert back.object_areas == {}  # no look measured its area: perception falls back on the model's


def test_each_look_s_area_is_kept_and_the_median_is_one_part_s(tmp_path):
    appearance = _appearance().measured("cap", 0.0010).measured("cap", 0.0016).measured("cap", 0.0012)
    assert appearance.object_areas == {"cap": pytest.approx(0.0012)}
    write_appearance(tmp_path, appearance)
    assert read_appearance(tmp_path, "suspension").areas == {"cap": (0.0010, 0.0016, 0.0012)}
    with pytest.raises(UserError, match="perception finds no part"):
        appearance.measured("cap", 0.0)


@pytest.mark.parametrize("damage, message", [
    (lambda f: (f / "appearance.json").write_bytes(b"\x00\xff\x00"), "not a text file"),
    (lambda f: (f / "empty_rgb.png").unlink(), "missing or not a readable PNG"),
    (lambda f: _edit(f, classes={"cap": {"chromaticity": [0.5, 0.5, 0.5], "pixels": 900}}), "summing to 1"),
    (lambda f: _edit(f, classes={"cap": {"chromaticity": [0.5, "red", 0.5], "pixels": 900}}), "must be float"),
    (lambda f: _edit(f, object_set="ycb"), "taught for the object set 'ycb'"),
    (lambda f: _edit(f, classes={"cap": {"chromaticity": [0.5, 0.25, 0.25], "pixels": 900, "areas_m2": [-1e-3]}}),
     "areas_m2 must each be > 0"),
    (lambda f: _edit(f, world_T_camera=[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "rigid transform"),
])
def test_a_damaged_taught_folder_is_one_clear_error(tmp_path, damage, message):
    write_appearance(tmp_path, _appearance())
    damage(tmp_path)
    with pytest.raises(UserError, match=message):
        read_appearance(tmp_path, "suspension")


def _edit(folder, **changes):
    doc = json.loads((folder / "appearance.json").read_text())
    (folder / "appearance.json").write_text(json.dumps({**doc, **changes}))


def test_a_look_from_another_pose_or_camera_mode_than_the_taught_one_is_refused():
    appearance = _appearance()
    appearance.check_view(INTRINSICS, appearance.world_T_camera)  # the overview itself
    moved = appearance.world_T_camera.copy()
    moved[0, 3] += 0.005
    with pytest.raises(UserError, match="5.0 mm and 0.00 deg from the overview"):
        appearance.check_view(INTRINSICS, moved)
    with pytest.raises(UserError, match="teach it again"):
        appearance.check_view(Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5), appearance.world_T_camera)


def test_the_simulated_overview_taught_as_a_real_cell_finds_the_parts_and_its_colours_decide():
    from stablegrasp.cli.bench_perception import match_to_truth
    from stablegrasp.task.sim_workcell import WristOverview
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config("suspension")
    sim = SimCell(cfg, render_side=True)
    view = WristOverview(sim)
    assert sorted(view.class_colours) == ["cap", "shaft", "spring"]
    sim.load_scene(make_scene(cfg, 3))
    rgb, truth = view.render(sim), sim.objects()
    pairs = match_to_truth(truth, view.detect(rgb, sim.surface_z))
    named = [view.detect(rgb, sim.surface_z)[j].class_name for _, j in pairs]
    assert len(pairs) == len(truth) and named == [truth[i].class_name for i, _ in pairs]
    # The taught colours, not the models', name the classes: with the spring's and the cap's swapped,
    # springs are called caps and caps springs.
    colours = view.class_colours
    view.class_colours = {**colours, "spring": colours["cap"], "cap": colours["spring"]}
    swapped = view.detect(rgb, sim.surface_z)
    renamed = {"spring": "cap", "cap": "spring"}
    checked = [(truth[i].class_name, swapped[j].class_name) for i, j in match_to_truth(truth, swapped)
               if truth[i].class_name in renamed]
    assert checked and all(seen == renamed[true] for true, seen in checked)


def test_the_overview_names_blocks_with_the_wrist_classifier_where_the_package_ships_one():
    """Blocks wear palette colours, so the taught overview names them with the classifier that learnt
    the wrist camera's view; suspension ships none and keeps colour and silhouette."""
    from stablegrasp.task.views import TaughtView

    blocks = Appearance("blocks", INTRINSICS, np.eye(4), _scene()[1])
    learned = TaughtView(load_config("blocks"), blocks)
    assert learned.classifier is not None and learned.classifier.view == "wrist"
    assert learned.classes_by == "classifier"
    assert TaughtView(load_config("blocks"), blocks, learned=False).classes_by == "colour and silhouette"
    assert TaughtView(load_config("suspension"), _appearance()).classifier is None


def test_touching_teeth_are_counted_by_the_area_a_lone_tooth_was_seen_to_cover():
    """A lone tooth covers about 0.6 of its model silhouette's hull in the overview, so counted by the
    model two touching teeth pass for one; counted by the taught area they come apart."""
    from stablegrasp.cli.bench_perception import match_to_truth
    from stablegrasp.task.sim_workcell import WristOverview
    from stablegrasp.world.scenes import make_scene
    from stablegrasp.world.sim import SimCell

    cfg = load_config("teeth")
    sim = SimCell(cfg, render_side=True)
    view = WristOverview(sim, learned=False)
    assert set(view.appearance.areas) == {"incisor", "molar", "premolar"}
    assert all(len(looks) == 4 for looks in view.appearance.areas.values())
    sim.load_scene(make_scene(cfg, 1000))  # a development scene
    rgb, truth = view.render(sim), sim.objects()
    found = len(match_to_truth(truth, view.detect(rgb, sim.surface_z)))
    view.object_areas = None  # the model's silhouettes
    assert found >= len(truth) - 1 > len(match_to_truth(truth, view.detect(rgb, sim.surface_z)))


def test_parts_seen_about_as_large_as_their_silhouettes_are_still_counted_by_the_model():
    """A lone suspension part covers 0.8-0.9 of its silhouette's hull: the model's area counts one
    part and two touching parts right, so the measured areas change nothing."""
    from stablegrasp.perception.detect import _class_groups
    from stablegrasp.task.sim_workcell import SideView
    from stablegrasp.world.sim import SimCell

    sim = SimCell(load_config("suspension"), render_side=True)
    view = SideView(sim, learned=False)
    assert set(view.object_areas) == {"cap", "shaft", "spring"}
    groups = _class_groups(view.models, view.world_T_camera[:3, 3], sim.surface_z, view.resting, None)
    assert all(g.object_area(view.object_areas) == g.typical_area for g in groups)
