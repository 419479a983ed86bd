import pytest

from stablegrasp.config import OBJECT_SETS, config_from_dict, load_config
from stablegrasp.errors import UserError


@pytest.mark.parametrize("name", OBJECT_SETS)
def test_every_set_loads(name):
    cfg = load_config(name)
    assert cfg.name == name
    assert cfg.heightmap.pixels > 0


def test_unknown_set_is_a_user_error():
    with pytest.raises(UserError, match="unknown object set"):
        load_config("spoons")


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"heightmap": {"size_m": -1.0}}, "size_m must be > 0"),
        ({"heightmap": {"sise_m": 0.3}}, "unknown setting 'sise_m'"),
        ({"learning": {"rotations": 15}}, "must be even"),
        ({"entropy": {"bins": "many"}}, "bins must be int"),
        ({"entropy": {"threshold": float("nan")}}, "threshold must be a finite number"),
        ({"heightmap": {"size_m": float("inf")}}, "size_m must be a finite number"),
        ({"heightmap": {"size_m": 20.0, "resolution_m": 0.002}}, "10000 pixels a side; at most 512"),
        ({"camera": {"hfov_deg": 400.0}}, "hfov_deg must be < 170"),
        ({"learning": {"epsilon_decay_steps": -5}}, "epsilon_decay_steps must be >= 0"),
        ({"learning": {"phase1_window": 0}}, "phase1_window must be > 0"),
        ({"learning": {"phase1_steps": -1}}, "phase1_steps must be >= 0 or null"),
        ({"primitive": {"grasp_depth_m": -0.01}}, "grasp_depth_m must be 0 to 0.1 m"),
        ({"primitive": {"push_height_m": 100.0}}, "push_height_m must be 0 to 0.1 m"),
    ],
)
def test_bad_values_name_the_key(raw, message):
    with pytest.raises(UserError, match=message):
        config_from_dict(raw)


def test_a_user_file_starts_from_its_base_and_changes_only_what_it_names(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("base: suspension\nheightmap: {resolution_m: 0.005}\n")
    cfg = load_config(str(path))
    shipped = load_config("suspension")
    assert cfg.heightmap.resolution_m == 0.005 and cfg.heightmap.size_m == shipped.heightmap.size_m == 0.20
    assert cfg.entropy == shipped.entropy and cfg.name == "suspension"
    for text, message in (("heightmap: {size_m: 0.3}\n", "base: SET"), ("", "base: SET"), ("- 1\n", "mapping"),
                          ("base: spoons\n", "not 'spoons'")):
        path.write_text(text)
        with pytest.raises(UserError, match=message):
            load_config(str(path))
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(UserError, match="not a text file"):
        load_config(str(path))


def test_set_changes_one_setting_and_is_validated():
    cfg = load_config("teeth", ["entropy.threshold=0.5", "primitive.push_height_m=0.003"])
    assert cfg.entropy.threshold == 0.5 and cfg.primitive.push_height_m == 0.003
    assert cfg.heightmap == load_config("teeth").heightmap
    for override, message in (("entropy.thresold=1", "unknown setting 'thresold'"), ("heightmap.size_m=-1", "> 0"),
                              ("nothing", "section.key=value"), ("action_budget.x=1", "not a section"),
                              ("scene.layout=grid", "one of packed, bin, clutter, rows"),
                              ("scene.layout=rows", "on a table; teeth's lie in a bin"),
                              ("entropy.finger_check=maybe", "finger_check must be bool")):
        with pytest.raises(UserError, match=message):
            load_config("teeth", [override])


def test_set_on_the_command_line(tmp_path, capsys):
    from stablegrasp.cli.main import main

    out = tmp_path / "scene.json"
    assert main(["scene", "--objects", "suspension", "--set", "heightmap.size_m=-2", "--save", str(tmp_path / "s.png"),
                 "--json", str(out)]) == 2
    assert "size_m must be > 0" in capsys.readouterr().err
