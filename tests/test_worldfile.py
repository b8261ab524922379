"""The toolkit's world file (save / load / export) and the ``file:`` world family."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from worldgen import movingai as mai
from worldgen import worldfile as wf
from worldgen.errors import FileFormatError, ParameterError, TrapbenchError, WorldError
from worldgen.registry import resolve
from worldgen.world import World

from mutation import apply_edits

FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def assert_same_world(a: World, b: World) -> None:
    np.testing.assert_array_equal(a.occ, b.occ)
    assert (a.start, a.goal, a.cell_size, a.altitude, a.name, a.seed, a.metadata) == \
        (b.start, b.goal, b.cell_size, b.altitude, b.name, b.seed, b.metadata)
    assert type(a.seed) is type(b.seed)


def small_world(**kw: object) -> World:
    occ = np.zeros((3, 5), dtype=bool)
    occ[1, 1:4] = True
    args: dict = dict(start=(0, 0), goal=(2, 4), cell_size=0.1 + 0.2, altitude=-3.25, name='odd "name" \u00e9',
                      seed=2**40 + 7, metadata={"a": [1, 2.5, None, True], "b": {"c": "d", "e": []}})
    args.update(kw)
    return World(occ, **args)


json_data = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**63) | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
    max_leaves=12,
)


@st.composite
def worlds(draw: st.DrawFn) -> World:
    h, w = draw(st.integers(1, 9)), draw(st.integers(1, 9))
    occ = np.array(draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w)), dtype=bool).reshape(h, w)
    free = np.argwhere(~occ)
    if len(free) == 0:
        occ[0, 0] = False
        free = np.array([[0, 0]])
    s = tuple(int(v) for v in free[draw(st.integers(0, len(free) - 1))])
    g = tuple(int(v) for v in free[draw(st.integers(0, len(free) - 1))])
    return World(occ, s, g,
                 cell_size=draw(st.floats(1e-6, 1e6, allow_nan=False)),
                 altitude=draw(st.floats(-1e6, 1e6, allow_nan=False)),
                 name=draw(st.text(max_size=10)),
                 seed=draw(st.none() | st.integers(-2**70, 2**70)),
                 metadata=draw(st.dictionaries(st.text(max_size=6), json_data, max_size=4)))


# ----------------------------------------------------------------------------- round trips

def test_save_load_round_trip(tmp_path: Path) -> None:
    w = small_world()
    path = wf.save_world(w, tmp_path / "w.world.json")
    assert_same_world(wf.load_world_file(path), w)
    assert json.loads(path.read_text())["grid"] == [".....", ".@@@.", "....."]
    assert json.loads(path.read_text())["shape"] == [3, 5]


@FAST
@given(worlds())
def test_round_trip_property(tmp_path_factory: pytest.TempPathFactory, w: World) -> None:
    assert_same_world(wf.world_from_dict(wf.world_to_dict(w)), w)
    assert_same_world(wf.world_from_text(wf.world_text(w)), w)
    path = tmp_path_factory.mktemp("w") / "any-name.txt"
    wf.save_world(w, path)
    assert_same_world(wf.load_world_file(path), w)
    assert [p.name for p in path.parent.iterdir()] == ["any-name.txt"]


def test_round_trip_movingai_world(movingai_dir: Path, tmp_path: Path) -> None:
    w = resolve(f"movingai:{movingai_dir / 'London_0_256.map'}").world
    assert_same_world(wf.load_world_file(wf.save_world(w, tmp_path / "l.world.json")), w)


def test_metadata_conversions_and_rejections(tmp_path: Path) -> None:
    w = small_world(metadata={"t": (1, 2), "n": np.int64(3), "f": np.float32(0.5), "b": np.bool_(True)})
    back = wf.load_world_file(wf.save_world(w, tmp_path / "w.json"))
    assert back.metadata == {"t": [1, 2], "n": 3, "f": 0.5, "b": True}
    assert type(back.metadata["n"]) is int and type(back.metadata["b"]) is bool
    target = tmp_path / "keep.json"
    target.write_text("old")
    for bad, fragment in [({"s": {1, 2}}, "set"), ({"x": float("nan")}, "finite"), ({"k": {3: "v"}}, "key 3"),
                          ({"a": [np.zeros(2)]}, "ndarray"), ({"o": object()}, "object")]:
        with pytest.raises(WorldError, match=fragment):
            wf.save_world(small_world(metadata=bad), target)
        assert target.read_text() == "old"  # nothing written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.json", "w.json"]


def test_atomic_save_keeps_old_file_when_replace_fails(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "w.world.json"
    wf.save_world(small_world(), target)
    before = target.read_bytes()

    def boom(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mai.os, "replace", boom)
    with pytest.raises(TrapbenchError, match="cannot write"):
        wf.save_world(small_world(name="other"), target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["w.world.json"]


def test_export_by_extension(tmp_path: Path) -> None:
    w = small_world()
    for name in ("w.map", "W.MAP"):
        p = wf.export_world(w, tmp_path / name)
        np.testing.assert_array_equal(mai.read_map(p), w.occ)
    p = wf.export_world(w, tmp_path / "w.world.json")
    assert_same_world(wf.load_world_file(p), w)


# ----------------------------------------------------------------------------- malformed files

def line_of(text: str, needle: str) -> int:
    return text[:text.index(needle)].count("\n") + 1


def test_json_syntax_error_line(tmp_path: Path) -> None:
    text = wf.world_text(small_world())
    broken = text.replace('"goal": [2, 4],', '"goal": [2, 4]', 1)
    p = tmp_path / "b.json"
    p.write_text(broken)
    with pytest.raises(FileFormatError) as exc:
        wf.load_world_file(p)
    assert exc.value.path == str(p) and exc.value.line == line_of(text, '"metadata"')


@pytest.mark.parametrize("edit, key, fragment", [
    (lambda d: d.update(format="other"), "format", "'format'"),
    (lambda d: d.update(version=2), "version", "version"),
    (lambda d: d.update(version=1.0), "version", "version"),
    (lambda d: d.update(seed=True), "seed", "'seed'"),
    (lambda d: d.update(seed=1.5), "seed", "'seed'"),
    (lambda d: d.update(name=3), "name", "'name'"),
    (lambda d: d.update(cell_size_m=0), "cell_size_m", "positive"),
    (lambda d: d.update(altitude_m="high"), "altitude_m", "finite number"),
    (lambda d: d.update(start=[0]), "start", "[row, col]"),
    (lambda d: d.update(start=[1, 1]), "start", "obstacle"),
    (lambda d: d.update(goal=[3, 0]), "goal", "outside"),
    (lambda d: d.update(metadata=[]), "metadata", "JSON object"),
    (lambda d: d.update(shape=[3, 0]), "shape", "'shape'"),
    (lambda d: d.update(shape=[4, 5]), "grid", "expected 4 rows"),
    (lambda d: d.update(colour="red"), "colour", "unknown key"),
    (lambda d: d.update(grid="....."), "grid", "list"),
])
def test_bad_field_reports_its_line(tmp_path: Path, edit, key: str, fragment: str) -> None:
    d = wf.world_to_dict(small_world())
    edit(d)
    text = json.dumps(d, indent=1)
    p = tmp_path / "b.world.json"
    p.write_text(text)
    with pytest.raises(FileFormatError) as exc:
        wf.load_world_file(p)
    assert fragment in exc.value.message
    assert exc.value.line == line_of(text, f'"{key}"'), str(exc.value)


@pytest.mark.parametrize("row, new, fragment", [
    (2, "..x..", "row 2 column 2"),
    (1, ".@@", "row 1: expected a string of 5"),
    (0, "...\u00e9.", "row 0 column 3"),
])
def test_bad_grid_row_reports_its_line(tmp_path: Path, row: int, new: str, fragment: str) -> None:
    text = wf.world_text(small_world())
    lines = text.split("\n")
    grid_line = lines.index('  "grid": [') + 1 + row  # 0-based index of that row's line
    old = lines[grid_line]
    lines[grid_line] = old.replace(old.strip().rstrip(",").strip('"'), new)
    p = tmp_path / "g.json"
    p.write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(FileFormatError) as exc:
        wf.load_world_file(p)
    assert exc.value.line == grid_line + 1 and fragment in exc.value.message, str(exc.value)


@pytest.mark.parametrize("text, fragment", [
    ("", "JSON"),
    ("[1, 2]", "JSON object"),
    ('{"format": "trapbench-world", "version": 1, "version": 1}', "twice"),
    ('{"format": "trapbench-world", "version": 1}', "missing key 'name'"),
    ('{"format": "trapbench-world", "version": NaN}', "NaN"),
    ("[" * 100000, "JSON"),
])
def test_other_malformed_files(text: str, fragment: str) -> None:
    with pytest.raises(FileFormatError, match=fragment):
        wf.world_from_text(text, "x.json")


def test_undecodable_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "u.json"
    p.write_bytes(b'{\n"name":\n "\xff"}')
    with pytest.raises(FileFormatError) as exc:
        wf.load_world_file(p)
    assert exc.value.line == 3
    with pytest.raises(TrapbenchError, match="no such file"):
        wf.load_world_file(tmp_path / "none.world.json")


@FAST
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_garbage_raises_only_format_error(data: bytes) -> None:
    try:
        wf.world_from_text(data, "g.json")
    except FileFormatError:
        pass


VALID_TEXT = wf.world_text(World(np.array([[False, True], [False, False]]), (0, 0), (1, 1), seed=3,
                                 metadata={"k": [1, {"j": "v"}]}))


@FAST
@given(st.lists(st.tuples(st.integers(0, len(VALID_TEXT) - 1), st.sampled_from(["del", "ins", "set"]),
                          st.sampled_from(list('{}[]",:.@0123456789-eE ntrufalse\n\\') + ["\u00e9"])),
                min_size=1, max_size=3))
def test_mutated_file_raises_only_format_error(edits: list[tuple[int, str, str]]) -> None:
    text = list(VALID_TEXT)
    apply_edits(text, edits)
    try:
        w = wf.world_from_text("".join(text), "m.json")
    except FileFormatError:
        return
    assert isinstance(w, World)


# ----------------------------------------------------------------------------- file: family

def test_file_family_world_file(tmp_path: Path) -> None:
    w = small_world()
    p = wf.save_world(w, tmp_path / "w.world.json")
    res = resolve(f"file:{p}")
    assert_same_world(res.world, w)
    res = resolve(f"file:{p},start=2:0,goal=0:4,cell=2,alt=50")
    assert (res.world.start, res.world.goal, res.world.cell_size, res.world.altitude) == ((2, 0), (0, 4), 2.0, 50.0)
    assert "options" in res.note
    with pytest.raises(WorldError):
        resolve(f"file:{p},start=1:1,goal=0:4")
    with pytest.raises(ParameterError):
        resolve(f"file:{p},start=2:0")
    with pytest.raises(ParameterError):
        resolve(f"file:{p},bogus=1")
    with pytest.raises(TrapbenchError, match="no such file"):
        resolve(f"file:{tmp_path / 'none.json'}")
    with pytest.raises(ParameterError):
        resolve("file:")


def test_file_family_map_delegates_to_movingai(movingai_dir: Path) -> None:
    path = movingai_dir / "London_0_256.map"
    a = resolve(f"file:{path}")
    b = resolve(f"movingai:{path}")
    assert a.note == b.note and a.world.content_hash() == b.world.content_hash()
    c = resolve(f"file:{path},start=0:9,goal=0:10")
    assert (c.world.start, c.world.goal) == ((0, 9), (0, 10))
