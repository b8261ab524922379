"""``trapbench worlds list | show | export`` through the real entry point."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from evaluation.cli.main import main
from worldgen.generators import env1, fig13


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_worlds_list(capsys) -> None:
    code, out, _ = run(capsys, "worlds", "list")
    assert code == 0
    for name in ("fig13", "env1", "env2", "env3", "env4", "trap:..."):
        assert name in out
    assert "20x20" in out and "26x26" in out


def test_worlds_show_writes_png(capsys, tmp_path) -> None:
    out_png = tmp_path / "a" / "b" / "tmp.png"
    code, out, err = run(capsys, "worlds", "show", "fig13", "-o", str(out_png))
    assert code == 0 and err == ""
    img = cv2.imread(str(out_png))
    assert img is not None and img.shape[1] == 640
    assert "tmp.png" in out and "start (1, 9)" in out


def test_worlds_show_default_name_and_note(capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, _ = run(capsys, "worlds", "show", "trap:size=24,traps=2,seed=3", "--scale", "4", "--title", "")
    assert code == 0
    written = tmp_path / "trap_size=24_traps=2_seed=3.png"
    img = cv2.imread(str(written))
    assert img.shape == (96, 96, 3)
    assert "note:" in out and "U-traps placed" in out


@pytest.mark.parametrize("argv", [
    ("worlds", "show", "nope", "-o", "x.png"),
    ("worlds", "show", "trap:size=3", "-o", "x.png"),
    ("worlds", "show", "trap:clutter=2", "-o", "x.png"),
    ("worlds", "show", "fig13", "-o", "x.jpg"),
    ("worlds", "show", "fig13", "--scale", "0", "-o", "x.png"),
    ("worlds", "export", "trap:bogus=1", "-o", "x.map"),
])
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, monkeypatch, argv) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "error" in err
    assert "Traceback" not in err + out


def test_missing_argument_exits_2(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["worlds", "export", "fig13"])
    assert exc.value.code == 2


def test_worlds_export_map_and_world_file(capsys, tmp_path) -> None:
    pytest.importorskip("worldgen.worldfile")
    from worldgen.movingai import read_map
    from worldgen.worldfile import load_world_file

    m = tmp_path / "sub" / "env1.map"
    code, out, _ = run(capsys, "worlds", "export", "env1", "-o", str(m))
    assert code == 0 and "env1.map" in out
    assert np.array_equal(read_map(m), env1().occ)
    f = tmp_path / "fig13.world.json"
    code, _, _ = run(capsys, "worlds", "export", "fig13", "-o", str(f))
    assert code == 0
    assert load_world_file(f).content_hash() == fig13().content_hash()
    code, out, _ = run(capsys, "worlds", "show", f"file:{f}", "-o", str(tmp_path / "back.png"))
    assert code == 0 and (tmp_path / "back.png").exists()
