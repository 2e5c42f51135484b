"""`activerl data list | make | show`."""

from __future__ import annotations

from activerl.cli import main
from activerl.datasets import minari_io
from activerl.tasks import task_names


def test_list_one_line_per_task(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    assert main(["data", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == task_names()


def test_make_and_show(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    args = ["maze2d-large-easy", "--num-samples", "4000", "--seed", "1"]
    assert main(["data", "make", *args]) == 0
    root = tmp_path / "minari"
    assert minari_io.dataset_exists("activerl/maze2d-large-n4000-s1-v0", root)
    assert minari_io.dataset_exists("activerl/maze2d-large-easy-n4000-s1-v0", root)
    png = tmp_path / "fig" / "show.png"
    assert main(["data", "show", *args, "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(png.parent.glob("*.tmp*"))


def test_unknown_task_lists_known_ones(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    assert main(["data", "make", "maze2d-tiny"]) == 2
    err = capsys.readouterr().err
    assert "unknown task 'maze2d-tiny'" in err and "maze2d-large-hard" in err


def test_show_draws_the_go1_terrains_and_refuses_a_task_without_a_map(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVERL_DATA_DIR", str(tmp_path))
    args = ["go1-hard", "--num-samples", "150", "--seed", "2"]
    png = tmp_path / "terrains.png"
    assert main(["data", "show", *args, "--out", str(png)]) == 0  # generates the tiny data first
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["data", "show", "roundabout", "--out", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert "maze tasks (maze2d, antmaze) and the go1 terrains; roundabout is roundabout" in err
