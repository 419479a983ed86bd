"""Perception's learned classifier: crops of found instances, training, naming within a colour group."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
import torch

from stablegrasp.errors import UserError
from stablegrasp.perception import classifier as learned
from stablegrasp.perception.classifier import CROP_PX, Classifier, CropNet, fit, load
from stablegrasp.perception.detect import perceive
from stablegrasp.perception.tracking import match


@pytest.fixture(scope="module")
def blocks(blocks_render):
    args, _ = blocks_render
    return args, sorted({m.class_name for m in args[3]})


def _rigged(classes: list[str], favourite: str, side_m: float) -> Classifier:
    """A classifier whose scores rank classes by a fixed order, ``favourite`` first."""
    net = CropNet(len(classes))
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.copy_(torch.arange(len(classes), dtype=torch.float32))
        net.head.bias[classes.index(favourite)] = 100.0
    return Classifier("blocks", tuple(classes), side_m, net, {})


def test_crops_centre_each_instance_and_mask_it(blocks):
    args, _ = blocks
    detections = perceive(*args, resting="stable")
    assert detections
    for d in detections:
        assert d.crop.shape == (4, CROP_PX, CROP_PX) and d.crop.dtype == np.uint8
        rows, cols = np.nonzero(d.crop[3] > 127)
        assert len(rows) > 20  # the instance is in its crop ...
        assert abs(rows.mean() - CROP_PX / 2) < CROP_PX / 6 and abs(cols.mean() - CROP_PX / 2) < CROP_PX / 6  # ... centred
        assert d.crop[:3].std() > 5  # and the colour channels hold the image, not a blank


def test_perceive_takes_the_classifiers_class_and_keeps_the_centres(blocks):
    args, classes = blocks
    shape_only = perceive(*args, resting="stable")
    named = perceive(*args, resting="stable", classifier=_rigged(classes, "2", 0.15))
    assert {d.class_name for d in named} == {"2"}
    assert len(named) == len(shape_only)
    # The centre comes from class 2's poses now: it moves, but stays on the instance.
    pairs = match(np.array([d.center_xy for d in named]), np.array([d.center_xy for d in shape_only]), 0.02)
    assert len(pairs) == len(named)


def test_predict_chooses_only_among_the_allowed_classes():
    classes = ["cap", "shaft", "spring"]
    clf = _rigged(classes, "spring", 0.1)
    crops = np.zeros((3, 4, CROP_PX, CROP_PX), np.uint8)
    assert clf.predict(crops, [set(classes), {"cap", "shaft"}, {"cap"}]) == ["spring", "shaft", "cap"]
    assert clf.predict(crops[:0], []) == []


class _Rows(CropNet):
    """Scores by where the mask lies: unsure of "incisor" when in the top rows (60%), sure of "molar"
    when in the bottom rows (99%)."""

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        mask = crops[:, 3].float() / 255.0
        top, bottom = mask[:, : CROP_PX // 2].mean(dim=(1, 2)), mask[:, CROP_PX // 2:].mean(dim=(1, 2))
        return torch.stack([0.405 * 2 * top, 4.6 * 2 * bottom], dim=1)


def test_an_unsure_side_crop_of_teeth_is_looked_at_in_the_mirror_too():
    crops = np.zeros((1, 4, CROP_PX, CROP_PX), np.uint8)
    crops[0, 3, : CROP_PX // 2] = 255  # the mask in the top rows: 60% "incisor"
    allowed = [{"incisor", "molar"}]

    def named(object_set: str, view: str) -> list[str]:
        return Classifier(object_set, ("incisor", "molar"), 0.05, _Rows(2), {}, view).predict(crops, allowed)

    # Mirrored across world y (rows reversed) it is 99% "molar": the two views together say molar ...
    assert named("teeth", "side") == ["molar"]
    # ... but only for a set whose classes hold their mirror images, and only from the side camera,
    # which stands in the mirror's plane.
    assert named("blocks", "side") == ["incisor"]
    assert named("teeth", "wrist") == ["incisor"]


def test_fit_tells_two_kinds_of_crop_apart_under_randomised_light():
    rng = np.random.default_rng(0)
    n = 160
    labels = np.arange(n) % 2
    crops = np.zeros((n, 4, CROP_PX, CROP_PX), np.uint8)
    yy, xx = np.mgrid[:CROP_PX, :CROP_PX] - CROP_PX / 2
    for i, label in enumerate(labels):
        shape = (np.abs(xx) < 10) & (np.abs(yy) < 10) if label else (xx**2 + yy**2 < 11**2)  # square or disc
        crops[i, :3] = (rng.uniform(60, 200, 3)[:, None, None] * (0.5 + 0.5 * shape)).astype(np.uint8)
        crops[i, 3] = 255 * shape
    history = []
    clf = fit(crops, labels, np.arange(n) // 4, ["disc", "square"], object_set="blocks", side_m=0.1, epochs=8, batch=16,
              seed=0, progress=lambda e, loss, acc: history.append(acc))
    assert len(history) == 8 and clf.info["held_out_crops"] == 16
    assert history[-1] >= 0.9
    held = np.arange(n) >= n - 20
    assert np.mean(np.array(clf.predict(crops[held], [{"disc", "square"}] * held.sum())) ==
                   np.array(["disc", "square"])[labels[held]]) >= 0.9


def test_weights_round_trip_and_bad_files_are_user_errors(tmp_path):
    clf = _rigged(["0", "1", "2"], "1", 0.12)
    path = tmp_path / "perception.pt"
    clf.save(path)
    again = load(path, "blocks")
    assert again.classes == clf.classes and again.side_m == pytest.approx(0.12)
    crops = np.random.default_rng(1).integers(0, 255, (2, 4, CROP_PX, CROP_PX), dtype=np.uint8)
    assert again.predict(crops, [{"0", "1", "2"}] * 2) == ["1", "1"]
    with pytest.raises(UserError, match="trained on blocks, not teeth"):
        load(path, "teeth")
    (tmp_path / "bad.pt").write_bytes(b"\x00not torch")
    with pytest.raises(UserError, match="not a readable perception weights file"):
        load(tmp_path / "bad.pt", "blocks")
    with pytest.raises(UserError, match="not found"):
        load(tmp_path / "none.pt", "blocks")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(UserError, match="not a stablegrasp perception weights file"):
        load(tmp_path / "other.pt", "blocks")
    with pytest.raises(UserError, match="learnt the side camera's view, not the wrist camera's"):
        load(path, "blocks", "wrist")


def test_a_weights_file_without_a_view_learnt_the_side_view(tmp_path):
    """Files written before the wrist view had a classifier hold no view: they are the side camera's."""
    path = tmp_path / "perception.pt"
    _rigged(["0", "1"], "1", 0.12).save(path)
    data = torch.load(path, weights_only=False)
    del data["view"]
    torch.save(data, path)
    assert load(path, "blocks").view == "side"
    with pytest.raises(UserError, match="not the wrist camera's"):
        load(path, "blocks", "wrist")


def test_a_set_without_shipped_weights_has_no_classifier(monkeypatch, tmp_path):
    monkeypatch.setattr(learned, "SHIPPED_NAMES", {"side": "no-such-file.pt", "wrist": "no-such-file.pt"})
    assert learned.shipped("suspension") is None
    assert learned.shipped("blocks", "wrist") is None


def test_train_perception_writes_weights_and_trains_again_from_its_crops(tmp_path, monkeypatch):
    import json

    from stablegrasp.cli import train_perception
    from stablegrasp.cli.main import main

    out, record = tmp_path / "perception.pt", tmp_path / "training.json"
    argv = ["train-perception", "--objects", "suspension", "--scenes", "10", "--epochs", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    clf = load(out, "suspension")
    assert clf.classes == ("cap", "shaft", "spring")
    info = json.loads(record.read_text())
    assert info["scene_seeds"] == [train_perception.PERCEPTION_SEED_BASE, train_perception.PERCEPTION_SEED_BASE + 9]
    assert sum(info["class_counts"].values()) == info["crops"] > 30  # 7 parts a scene, nearly all matched

    def no_rendering(*args, **kwargs):
        raise AssertionError("rendered again although the crops were kept")

    monkeypatch.setattr(train_perception, "render_crops", no_rendering)
    out.unlink()
    assert main(argv) == 0 and out.is_file()


def test_train_perception_learns_the_wrist_overview_apart_from_the_side_view(tmp_path):
    from stablegrasp.cli.main import main

    argv = ["train-perception", "--objects", "suspension", "--view", "wrist", "--scenes", "10", "--epochs", "1",
            "--out", str(tmp_path)]
    assert main(argv) == 0
    clf = load(tmp_path / "perception_wrist.pt", "suspension", "wrist")
    assert clf.view == "wrist" and clf.info["crops"] > 30
    assert not (tmp_path / "perception.pt").exists()
    with pytest.raises(UserError, match="not the side camera's"):
        load(tmp_path / "perception_wrist.pt", "suspension")
    # The kept crops are the wrist's: training the side view from them is refused.
    assert main(["train-perception", "--objects", "suspension", "--scenes", "10", "--epochs", "1",
                 "--out", str(tmp_path)]) == 2
