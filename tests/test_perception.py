"""Side-camera perception: plane geometry, detections on a rendered scene, stable ids."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stablegrasp.config import load_config
from stablegrasp.geometry.heightmap import Intrinsics, nonzero_pixels
from stablegrasp.perception.appearance import chromaticity, silhouette_stats
from stablegrasp.perception.detect import Detection, colour_distance, perceive
from stablegrasp.perception.projection import PlaneGrid, plane_to_image, project_to_plane
from stablegrasp.perception.tracking import Tracker, match
from stablegrasp.world.scenes import make_scene, object_models
from stablegrasp.world.sim import SimCell


def _camera() -> tuple[Intrinsics, np.ndarray]:
    intrinsics = Intrinsics.from_fov(640, 480, 60.0, 47.0)
    pose = np.eye(4)  # 1 m above (0.2, 0.1), looking straight down, image x along world x
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (0.2, 0.1, 1.0)
    return intrinsics, pose


@settings(max_examples=60, deadline=None, derandomize=True)  # the same examples in every run
@given(st.integers(1, 6), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_the_shortcuts_give_what_numpy_gives(rows, cols, seed):
    """Perception's fast forms of np.nonzero, np.median over masked rows, np.unique over colours and
    np.linalg.norm over 3-vectors give numpy's results exactly (detections are compared to the digit
    across versions)."""
    from stablegrasp.perception.detect import _distinct, _length, _masked_median

    rng = np.random.default_rng(seed)
    mask = rng.random((rows, cols)) < rng.random()
    assert all(np.array_equal(a, b) for a, b in zip(nonzero_pixels(mask), np.nonzero(mask)))
    values = rng.normal(size=(rows, cols)).astype(np.float32)
    expected = [np.median(v[k]) if k.any() else 0.0 for v, k in zip(values, mask)]
    assert np.array_equal(_masked_median(values, mask), expected)
    pixels = rng.integers(0, 4, (rows * cols, 3)).astype(np.uint8) * 85
    colours, of = _distinct(pixels)
    assert np.array_equal(colours[of], pixels) and len(colours) == len(np.unique(pixels, axis=0))
    vectors = rng.normal(size=(rows, cols, 3)) * rng.uniform(0, 100, (rows, cols, 1))
    for v in (vectors, vectors.astype(np.float32)):
        assert np.array_equal(_length(v), np.linalg.norm(v, axis=-1))
    if mask.any():  # the minimum-area rectangle from each row's two ends is that of every cell
        import cv2

        from stablegrasp.perception.appearance import shape_of

        r, c = np.nonzero(mask)
        cells = np.stack([c, r], axis=1).astype(np.float32)[rng.permutation(len(r))]
        _, length, width, _, _ = shape_of(cells)
        (_, _), (w, h), _ = cv2.minAreaRect(cells)
        assert (length - 1.0) * (width - 1.0) == pytest.approx(w * h, rel=1e-4, abs=1e-4)
        assert length - 1.0 == pytest.approx(max(w, h), rel=1e-4, abs=1e-4) or w * h < 1e-3


def test_plane_homography_matches_the_pinhole_model():
    intrinsics, pose = _camera()
    world = np.array([0.25, 0.02, 0.05])
    camera = np.linalg.inv(pose) @ np.append(world, 1.0)
    u, v = intrinsics.fx * camera[0] / camera[2] + intrinsics.cx, intrinsics.fy * camera[1] / camera[2] + intrinsics.cy
    p = plane_to_image(intrinsics, pose, 0.05) @ np.array([world[0], world[1], 1.0])
    np.testing.assert_allclose(p[:2] / p[2], (u, v), atol=1e-9)
    # A point above the plane is seen where its ray meets the plane: farther from the camera's foot.
    flat = project_to_plane(np.array([[0.3, 0.1, 0.5]]), pose[:3, 3], 0.0)[0]
    np.testing.assert_allclose(flat, (0.4, 0.1))
    grid = PlaneGrid((0.0, 0.0), 0.1, 0.001, 0.0)
    np.testing.assert_allclose(grid.to_world(np.array([0.0, 99.0]), np.array([0.0, 99.0])), [[-0.0495, -0.0495], [0.0495, 0.0495]])


@pytest.fixture(scope="module")
def rendered():
    cfg = load_config("suspension")
    cell = SimCell(cfg, render_side=True)
    background = cell.render_side()
    cell.load_scene(make_scene(cfg, 1000))  # a development seed
    return cell, background, cell.render_side(), object_models(cfg)


def test_silhouettes_are_unions_of_overlapping_parts():
    square = [np.array([[0, 0], [0.05, 0], [0.05, 0.05]]), np.array([[0, 0], [0.05, 0.05], [0, 0.05]]),
              np.array([[0.01, 0.01], [0.02, 0.01], [0.02, 0.02]])]  # the last lies inside the others
    stats, cells = silhouette_stats(square)
    np.testing.assert_allclose(stats[:4], [0.051**2, 0.051, 0.051, 1.0], rtol=1e-6)
    assert abs(stats[4] - stats[0]) < 0.02 * stats[0]  # convex: the hull covers the same
    np.testing.assert_allclose(stats[5:], [0.025, 0.025], atol=1e-9)
    assert len(cells) == 51 * 51 and np.abs(cells.mean(axis=0)).max() < 0.5


def test_highlights_keep_a_colour_but_not_another():
    banana = chromaticity(np.array([0.95, 0.85, 0.2]))
    lit = chromaticity(0.6 * np.array([0.95, 0.85, 0.2]) + 0.3)  # diffuse plus white specular light
    assert colour_distance(lit, banana) < 0.005
    assert colour_distance(lit, chromaticity(np.array([0.2, 0.35, 0.7]))) > 0.2


def test_finds_the_suspension_parts_with_their_class(rendered):
    cell, background, image, models = rendered
    intrinsics, world_T_camera = cell.side_camera
    detections = perceive(image, intrinsics, world_T_camera, models, cell.surface_z, background)
    truth = cell.objects()
    pairs = match(np.array([t.pose[:2, 3] for t in truth]), np.array([d.center_xy for d in detections]), 0.03)
    # Seed 1000 has three shafts crossing in one spot of the image: one of them may be lost or split.
    assert len(pairs) >= len(truth) - 1 and len(detections) <= len(truth) + 1
    assert all(truth[i].class_name == detections[j].class_name for i, j in pairs)
    errors = [np.linalg.norm(truth[i].pose[:2, 3] - detections[j].center_xy) for i, j in pairs]
    assert np.median(errors) < 0.008  # the crossing shafts' centres are off by 7-12 mm here
    assert sorted(d.id for d in detections) == list(range(len(detections)))
    assert all(d.pixel_mask_area > 50 for d in detections)


def test_blocks_by_shape_alone_on_their_resting_faces(blocks_render):
    args, cell = blocks_render
    detections = perceive(*args, resting="stable")
    truth = cell.objects()
    pairs = match(np.array([t.pose[:2, 3] for t in truth]), np.array([d.center_xy for d in detections]), 0.03)
    assert len(pairs) >= 0.8 * len(truth)  # a block hidden behind others may be missed
    assert sum(truth[i].class_name == detections[j].class_name for i, j in pairs) >= len(truth) // 2
    assert np.median([np.linalg.norm(truth[i].pose[:2, 3] - detections[j].center_xy) for i, j in pairs]) < 0.008


def test_the_silhouette_match_scores_all_poses_as_one_pose_at_a_time(blocks_render):
    from stablegrasp.perception.appearance import best_overlaps, class_models

    (_, _, world_T_camera, models, surface_z, _, _), _ = blocks_render
    poses = [p for c in class_models(models, world_T_camera[:3, 3], surface_z) for p in c.poses]
    rng = np.random.default_rng(0)
    base = np.argwhere(rng.random((30, 40)) < 0.7) - [15, 20]  # a ragged region, (row, col)
    # Scaled up to four times, some poses' regions reach beyond every template.
    regions = np.stack([np.round(base[:, ::-1] * rng.uniform(0.8, 4.0)).astype(np.int64) for _ in poses])
    reach = max(int(np.abs(p.templates).max()) for p in poses)
    assert (np.abs(regions).max(axis=(1, 2)) > reach).any() and (np.abs(regions).max(axis=(1, 2)) <= reach).any()
    overlaps, yaws = best_overlaps(regions, poses)
    for pose, region, overlap, yaw in zip(poses, regions, overlaps, yaws):
        occupied = {tuple(c) for c in region}
        starts = np.r_[0, np.cumsum(pose.template_sizes)]
        ious = []
        for k, area in enumerate(pose.template_areas):
            hits = sum(tuple(c) in occupied for c in pose.templates[starts[k]:starts[k + 1]])
            common = hits * area / max(pose.template_sizes[k], 1)
            ious.append(common / (len(occupied) + area - common))
        assert yaw == int(np.argmax(ious)) and overlap == pytest.approx(max(ious), rel=1e-12)


def test_top_down_masks_come_from_a_window_as_from_the_whole_grid(blocks_render):
    import cv2

    from stablegrasp.perception.detect import CELL_M, REGION_M, _class_models, _colour_labels, _groups
    from stablegrasp.perception.projection import top_down_mask

    (rgb, intrinsics, world_T_camera, models, surface_z, background, colours), _ = blocks_render
    groups = _groups(_class_models(models, world_T_camera[:3, 3], surface_z, "built"), colours)
    labels = _colour_labels(rgb, background, groups)
    for g, group in enumerate(groups):
        grid = PlaneGrid((0.0, 0.0), REGION_M, CELL_M, surface_z + group.plane_height)
        image_from_grid = grid.image_from_grid(intrinsics, world_T_camera)
        mask = (labels == g).astype(np.uint8)
        whole = cv2.warpPerspective(mask, image_from_grid, (grid.cells, grid.cells),
                                    flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP)
        close = group.close_cells
        whole = cv2.morphologyEx(whole, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close, close)))
        whole = cv2.morphologyEx(whole, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
        window, (col, row) = top_down_mask(mask, grid, image_from_grid, close)
        placed = np.zeros_like(whole)
        placed[row:row + window.shape[0], col:col + window.shape[1]] = window
        assert whole.any() == bool(mask.any()) and np.array_equal(placed, whole)


def test_empty_cell_has_no_objects(rendered):
    cell, background, _, models = rendered
    intrinsics, world_T_camera = cell.side_camera
    assert perceive(background, intrinsics, world_T_camera, models, cell.surface_z, background) == []


def test_tracker_keeps_ids_when_objects_move_a_little():
    tracker = Tracker(gate_m=0.05)
    first = tracker.update([Detection(0, "cap", (0.0, 0.0), 100, 1e-3, 0.0), Detection(1, "shaft", (0.1, 0.0), 100, 1e-3, 0.0)])
    # Renumbered by a new image, moved by a push, and a new spring appears.
    second = tracker.update([
        Detection(0, "shaft", (0.12, 0.01), 100, 1e-3, 0.0),
        Detection(1, "spring", (0.3, 0.3), 100, 1e-3, 0.0),
        Detection(2, "cap", (0.01, -0.02), 100, 1e-3, 0.0),
    ])
    ids = {d.class_name: d.id for d in second}
    assert ids["cap"] == first[0].id and ids["shaft"] == first[1].id
    assert ids["spring"] not in (first[0].id, first[1].id)


def test_tracker_keeps_an_id_when_perception_renames_the_class():
    tracker = Tracker(gate_m=0.05)
    first = tracker.update([Detection(0, "cap", (0.0, 0.0), 100, 1e-3, 0.0), Detection(1, "shaft", (0.1, 0.0), 100, 1e-3, 0.0)])
    # The cap is now seen as a spring beside where it was; the shaft stays a shaft.
    second = tracker.update([Detection(0, "spring", (0.005, 0.0), 100, 1e-3, 0.0),
                             Detection(1, "shaft", (0.1, 0.0), 100, 1e-3, 0.0)])
    assert [d.id for d in second] == [first[0].id, first[1].id]
    # A same-class detection wins over a nearer renamed one.
    tracker = Tracker(gate_m=0.05)
    (cap,) = tracker.update([Detection(0, "cap", (0.0, 0.0), 100, 1e-3, 0.0)])
    third = tracker.update([Detection(0, "spring", (0.01, 0.0), 100, 1e-3, 0.0),
                            Detection(1, "cap", (0.03, 0.0), 100, 1e-3, 0.0)])
    assert third[1].id == cap.id and third[0].id != cap.id


def test_a_track_is_named_by_the_class_most_of_its_looks_gave_it():
    tracker = Tracker(gate_m=0.05)

    def look(name):
        (block,) = tracker.update([Detection(0, name, (0.0, 0.0), 100, 1e-3, 0.0)])
        return block.class_name

    # Turned onto another face, the "3" is seen as a "5" once: a tie keeps the name given first ...
    assert [look("3"), look("5")] == ["3", "3"]
    # ... the name given most wins, whichever came first, and a tie again goes to the first.
    assert [look("5"), look("3"), look("5")] == ["5", "3", "5"]
    assert tracker.voted_class(0) == "5"
    # A neighbour within CLASS_CHANGE_M as near puts the match in doubt (in a pile of teeth a track can
    # pass to a neighbour): the votes start again from that look's name.
    beside = Detection(1, "7", (0.04, 0.0), 100, 1e-3, 0.0)
    block, _ = tracker.update([Detection(0, "3", (0.015, 0.0), 100, 1e-3, 0.0), beside])
    assert block.class_name == "3" and tracker.voted_class(block.id) == "3"
    assert look("5") == "3"


def test_tracker_keeps_the_one_object_a_push_carried_beyond_the_gate():
    def cans(*xs):
        return [Detection(k, "can", (x, 0.0), 100, 1e-3, 0.0) for k, x in enumerate(xs)]

    tracker = Tracker(gate_m=0.05, reach_m=0.2)
    first = tracker.update(cans(0.0, 0.3))
    # The can at 0 rolled 12 cm and is seen as a box: the only object gone, the only one new.
    moved = tracker.update([Detection(0, "box", (0.12, 0.0), 100, 1e-3, 0.0), *cans(0.3)[:1]])
    assert [d.id for d in moved] == [first[0].id, first[1].id]
    # After a grasp took the can at 0 away, a can seen at 0.12 is one it had hidden.
    taken = Tracker(gate_m=0.05, reach_m=0.2)
    first = taken.update(cans(0.0, 0.3))
    assert taken.update(cans(0.12, 0.3), taken=True)[0].id not in {d.id for d in first}
    # Beyond reach it is a new object.
    far = Tracker(gate_m=0.05, reach_m=0.1)
    first = far.update(cans(0.0, 0.3))
    assert far.update(cans(0.12, 0.3))[0].id not in {d.id for d in first}
    # Two gone and two new at once: nothing tells which is which, so both are new.
    pile = Tracker(gate_m=0.05, reach_m=0.2)
    first = pile.update(cans(0.0, 0.02, 0.3))
    assert {d.id for d in pile.update(cans(0.12, 0.14, 0.3))[:2]}.isdisjoint({first[0].id, first[1].id})


def test_a_stroke_carries_what_lies_in_its_path_to_just_beyond_its_end():
    from stablegrasp.perception.tracking import AHEAD_M, Stroke

    stroke = Stroke((0.0, 0.0), np.pi / 2, 0.1)  # along world +y
    xy = np.array([[0.02, 0.05], [0.0, -0.01], [0.06, 0.05], [0.0, 0.2]])
    carried = stroke.carried(xy)
    # In its path, ahead of its start: carried to AHEAD_M beyond its end, keeping its offset across it.
    np.testing.assert_allclose(carried[0], [0.02, 0.1 + AHEAD_M], atol=1e-12)
    # Behind its start, beside its path, beyond its end: where they were.
    np.testing.assert_allclose(carried[1:], xy[1:])
    # Two in its path (a heap): where they end is anyone's guess, so nothing moves.
    heap = np.array([[0.0, 0.03], [0.01, 0.06], [0.06, 0.05]])
    np.testing.assert_allclose(stroke.carried(heap), heap)


def test_tracker_looks_for_a_pushed_object_ahead_of_the_push():
    from stablegrasp.perception.tracking import Stroke

    def scene():
        tracker = Tracker.for_push(0.1)
        target, _ = tracker.update([Detection(0, "6", (0.0, 0.0), 100, 1e-3, 0.0),
                                    Detection(1, "7", (-0.08, -0.05), 100, 1e-3, 0.0)])
        return tracker, target

    # A push from x = 0.03 along -x carries the "6" 10 cm on, where perception names it a "7"; the
    # "7" beside the push's path is hidden now. Only the push says which of the two this one is.
    after = [Detection(0, "7", (-0.1, 0.0), 100, 1e-3, 0.0)]
    tracker, target = scene()
    assert tracker.update(after, pushed=Stroke((0.03, 0.0), np.pi, 0.1))[0].id == target.id
    tracker, target = scene()
    assert tracker.update(after)[0].id != target.id


def test_bench_perception_times_perception_apart_from_rendering(tmp_path):
    import json

    from stablegrasp.cli.main import main

    out = tmp_path / "perception.json"
    assert main(["bench", "perception", "--objects", "suspension", "--scenes", "1", "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["scenes"] == 1 and figures["true_objects"] > 0 and figures["classes_by"] == "colour and silhouette"
    assert figures["render_ms_median"] > 0 and 0 < figures["perceive_cpu_ms_median"]
    assert figures["identification_accuracy"] > 0.5
