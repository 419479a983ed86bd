"""A user's mistakes on the main commands: one line on stderr, exit code 2, no traceback."""

import pytest

from stablegrasp.cli.main import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["demo", "--objects", "spoons"], "unknown object set 'spoons'"),
        (["demo", "--policy", "no/such/run"], "no weights file"),
        (["demo", "--targets", "0"], "--targets must be 1..100"),
        (["demo", "--objects", "teeth", "--target", "canine"], "--target canine: teeth has no class 'canine' (its classes: incisor, molar, premolar)"),
        (["demo", "--target-id", "-1"], "--target-id must be 0..99, not -1"),
        (["evaluate", "--objects", "suspension", "--policy", "no/such/run"], "no weights file"),
        (["evaluate", "--objects", "suspension", "--policy", "x", "--episodes", "0"], "--episodes must be > 0"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--entropy-threshold", "nan"],
         "--entropy-threshold must be a finite number"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--method", "vpg", "--entropy-threshold", "1"],
         "without the entropy gate"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--method", "vpg", "--action-prior", "on"],
         "whose rule has no action prior"),
        (["evaluate", "--objects", "blocks", "--policy", "pretrained", "--method", "vpg", "--finger-check", "on"],
         "chooses its primitive without the entropy gate, whose check it is"),
        (["scene", "--objects", "teeth", "--set", "scene.layout=rows", "--save", "x.png"], "teeth's lie in a bin"),
        (["benchmark", "--out", "x", "--variants", "ours-but-better"], "unknown variant 'ours-but-better'"),
        (["evaluate", "--objects", "blocks", "--policy", "pretrained", "--xu-cases", "--trials", "0"],
         "--trials must be 1..1000, not 0"),
        (["evaluate", "--objects", "teeth", "--policy", "pretrained", "--xu-cases"], "VPG's test cases hold blocks"),
        (["evaluate", "--objects", "blocks", "--policy", "pretrained", "--trials", "3"], "--trials goes with --cases"),
        (["benchmark", "--out", "x", "--case-trials", "-1"], "--case-trials must be 0..1000, not -1"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--workers", "-1"],
         "--workers must be between 0 and 1024, not -1"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--workers", "5000"],
         "--workers must be between 0 and 1024, not 5000"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--ray-address", "10.0.0.5:6379"],
         "--ray-address needs --workers >= 1"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--workers", "1", "--ray-address", "head"],
         "--ray-address must be HOST:PORT"),
        (["benchmark", "--out", "x", "--workers", "-3"], "--workers must be between 0 and 1024, not -3"),
        (["benchmark", "--out", "x", "--workers", "0", "--ray-address", "auto"], "--ray-address needs --workers >= 1"),
        (["train", "--objects", "suspension", "--method", "ours", "--steps", "0", "--out", "x"], "--steps must be 1..100000000"),
        (["train", "--objects", "suspension", "--method", "ours", "--workers", "-1", "--out", "x"],
         "--workers must be between 0 and 1024, not -1"),
        (["train", "--objects", "suspension", "--method", "ours", "--workers", "1", "--ray-address", "127.0.0.1:9",
          "--out", "x"], "--ray-address 127.0.0.1:9: no Ray head answers there"),
        (["bench", "train", "--workers", "0,-2"], "worker counts must lie in 0..1024"),
        (["bench", "sim", "--repeats", "1000000000000000000000000000000"], "--repeats must be 1..10000"),
        (["bench", "planning", "--scenes", "0"], "--scenes must be 1..100000, not 0"),
        (["bench", "perception", "--scenes", "10000000"], "--scenes must be 1..100000"),
        (["bench", "train", "--steps", "1"], "--steps must be 2..100000000, not 1"),
        (["train-perception", "--objects", "blocks", "--out", "p", "--scenes", "5"], "--scenes must be 10..100000, not 5"),
        (["train-perception", "--objects", "blocks", "--out", "p", "--epochs", "0"], "--epochs must be 1..1000, not 0"),
        (["train-perception", "--objects", "blocks", "--out", "p", "--seed", str(2**32)],
         f"--seed must be 0..{2**32 - 1}, not {2**32}"),
        (["train-perception", "--objects", "spoons", "--out", "p"], "unknown object set 'spoons'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_corrupt_weights_file(tmp_path, capsys):
    weights = tmp_path / "weights.pt"
    weights.write_bytes(b"not a torch file")
    assert main(["evaluate", "--objects", "suspension", "--policy", str(weights)]) == 2
    assert "not a readable weights file" in capsys.readouterr().err


def test_corrupt_crops_file_for_train_perception(tmp_path, capsys):
    (tmp_path / "crops.npz").write_bytes(b"PK\x03\x04 not really a zip")
    assert main(["train-perception", "--objects", "blocks", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a crops file of train-perception" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "perception.pt").exists()


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--objects", "suspension"])
    assert exit_info.value.code == 2
    assert "--policy" in capsys.readouterr().err


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_one_line(capsys, tmp_path):
    argv = ["train", "--objects", "suspension", "--method", "ours", "--device", "cuda", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "--device cuda: no CUDA device here" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()  # refused before the run directory was made


def test_output_paths_are_checked_before_the_work(tmp_path, capsys):
    from stablegrasp.cli.main import main

    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = [
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--json", str(tmp_path)], "a folder, not a file"),
        (["evaluate", "--objects", "suspension", "--policy", "pretrained", "--json", str(a_file / "x.json")], "is a file, not a folder"),
        (["calibrate-entropy", "--objects", "suspension", "--json", "/proc/c.json"], "not writable"),
        (["train", "--objects", "suspension", "--method", "vpg", "--out", str(a_file)], "a file, not a folder"),
        (["scene", "--objects", "suspension", "--save", str(tmp_path / ("n" * 300 + ".png"))], "longer than 255"),
        (["scene", "--objects", "suspension", "--save", str(tmp_path / "picture")], "give a .png file name"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)
    from stablegrasp.storage import check_output

    check_output(a_file, "--json")  # an existing result file is replaced, not refused
    check_output(tmp_path / "new" / "deeper" / "x.json", "--json")  # folders are made
    check_output(tmp_path, "--out", folder=True)
