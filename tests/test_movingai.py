"""MovingAI .map / .scen IO and the ``movingai:`` world family."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from worldgen import movingai as mai
from worldgen.errors import FileFormatError, ParameterError, TrapbenchError, WorldError
from worldgen.registry import resolve

from mutation import apply_edits

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def reference_read_map(text: str) -> np.ndarray:
    """Plain per-character reader of a well-formed map (type/height/width/map header), for comparison."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    h = int(lines[1].split()[1])
    w = int(lines[2].split()[1])
    occ = np.zeros((h, w), dtype=bool)
    for r in range(h):
        for c in range(w):
            occ[r, c] = lines[4 + r][c] in "@OTW"
    return occ


def map_source(rows: list[str], eol: str = "\n", final: bool = True) -> str:
    text = eol.join(["type octile", f"height {len(rows)}", f"width {len(rows[0])}", "map", *rows])
    return text + (eol if final else "")


grids = st.tuples(st.integers(1, 12), st.integers(1, 12)).flatmap(
    lambda hw: st.lists(st.booleans(), min_size=hw[0] * hw[1], max_size=hw[0] * hw[1]).map(
        lambda v: np.array(v, dtype=bool).reshape(hw)))


# ----------------------------------------------------------------------------- .map reading

@pytest.mark.parametrize("n", [256, 512, 1024])
def test_shared_maps_read(movingai_dir: Path, n: int) -> None:
    raw = (movingai_dir / f"London_0_{n}.map").read_bytes()
    occ = mai.read_map(movingai_dir / f"London_0_{n}.map")
    assert occ.shape == (n, n) and occ.dtype == np.bool_
    assert int(occ.sum()) == raw.count(b"@")  # these maps use only '.' and '@'
    assert int((~occ).sum()) == raw.count(b".")


def test_shared_256_matches_plain_reader(movingai_dir: Path) -> None:
    text = (movingai_dir / "London_0_256.map").read_text()
    np.testing.assert_array_equal(mai.read_map_text(text), reference_read_map(text))


def test_every_terrain_character() -> None:
    occ = mai.read_map_text(map_source([".GS@OTW", "W.T.O.@"]))
    expected = np.array([[0, 0, 0, 1, 1, 1, 1], [1, 0, 1, 0, 1, 0, 1]], dtype=bool)
    np.testing.assert_array_equal(occ, expected)


@pytest.mark.parametrize("eol", ["\n", "\r\n", "\r"])
@pytest.mark.parametrize("final", [True, False])
def test_line_endings(eol: str, final: bool) -> None:
    rows = ["..@.", "@...", "...@"]
    occ = mai.read_map_text(map_source(rows, eol, final))
    np.testing.assert_array_equal(occ, np.array([[c == "@" for c in r] for r in rows]))
    assert np.array_equal(mai.read_map_text(map_source(rows, eol, final).encode()), occ)


def test_mixed_line_endings_and_trailing_blank_lines() -> None:
    text = "type octile\r\nheight 2\nwidth 3\r\nmap\n.@.\r\n@..\n\r\n  \n"
    np.testing.assert_array_equal(mai.read_map_text(text), [[False, True, False], [True, False, False]])


def test_header_in_any_order_and_bom() -> None:
    text = "\ufeffwidth 3\nheight 1\ntype octile\nmap\n.@.\n"
    np.testing.assert_array_equal(mai.read_map_text(text), [[False, True, False]])


@FAST
@given(grids)
def test_write_read_round_trip(tmp_path_factory: pytest.TempPathFactory, occ: np.ndarray) -> None:
    path = tmp_path_factory.mktemp("rt") / "g.map"
    mai.write_map(occ, path)
    back = mai.read_map(path)
    np.testing.assert_array_equal(back, occ)
    np.testing.assert_array_equal(reference_read_map(path.read_text()), occ)
    assert [p.name for p in path.parent.iterdir()] == ["g.map"]  # no temporary file left behind


def test_write_map_exact_text(tmp_path: Path) -> None:
    occ = np.array([[False, True, False], [True, False, False]])
    mai.write_map(occ, tmp_path / "a.map")
    assert (tmp_path / "a.map").read_text() == "type octile\nheight 2\nwidth 3\nmap\n.@.\n@..\n"
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a.map").stat().st_mode & 0o777 == 0o666 & ~mask  # not the temp file's 0600
    (tmp_path / "a.map").chmod(0o640)
    mai.write_map(occ, tmp_path / "a.map")
    assert (tmp_path / "a.map").stat().st_mode & 0o777 == 0o640  # an overwritten file keeps its mode


def test_write_map_rejects_non_grids(tmp_path: Path) -> None:
    with pytest.raises(WorldError):
        mai.write_map(np.zeros((2, 2), dtype=int), tmp_path / "a.map")
    with pytest.raises(WorldError):
        mai.write_map(np.zeros((0, 2), dtype=bool), tmp_path / "a.map")
    with pytest.raises(TrapbenchError, match="cannot write"):
        mai.write_map(np.zeros((2, 2), dtype=bool), tmp_path / "no" / "such" / "a.map")


# ----------------------------------------------------------------------------- .map errors

@pytest.mark.parametrize("text, line, fragment", [
    ("", 1, "end of file"),
    ("type octile\nheight 2\nwidth 2\n", 4, "'map'"),
    ("type octile\nheight 2\nmap\n..\n..\n", 3, "width"),
    ("type grid\nheight 1\nwidth 1\nmap\n.\n", 1, "type octile"),
    ("type octile\nheight x\nwidth 1\nmap\n.\n", 2, "positive integer"),
    ("type octile\nheight 0\nwidth 1\nmap\n", 2, "positive integer"),
    ("type octile\nheight -3\nwidth 1\nmap\n", 2, "positive integer"),
    ("type octile\nheight 1\nheight 1\nwidth 1\nmap\n.\n", 3, "twice"),
    ("type octile\ndepth 1\nwidth 1\nmap\n.\n", 2, "header line"),
    ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", 7, "3 grid rows"),
    ("type octile\nheight 3\nwidth 2\nmap\n..\n.\n..\n", 6, "2 characters"),
    ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n.x\n", 7, "column 2"),
    ("type octile\nheight 2\nwidth 2\nmap\n..\n..\n..\n", 7, "end of file after 2"),
    ("type octile\r\nheight 2\r\nwidth 2\r\nmap\r\n..\r\n.\xe9\r\n", 6, "2 characters"),
    ("type octile\nheight 999999999\nwidth 999999999\nmap\n.\n", 6, "grid rows"),
])
def test_malformed_map_reports_line(text: str, line: int, fragment: str) -> None:
    with pytest.raises(FileFormatError) as exc:
        mai.read_map_text(text, "bad.map")
    assert exc.value.path == "bad.map"
    assert exc.value.line == line, str(exc.value)
    assert fragment in exc.value.message
    assert str(exc.value).startswith(f"bad.map, line {line}: ")


def test_missing_map_file(tmp_path: Path) -> None:
    with pytest.raises(TrapbenchError, match="nope.map: no such file"):
        mai.read_map(tmp_path / "nope.map")
    with pytest.raises(TrapbenchError, match="directory"):
        mai.read_map(tmp_path)


@FAST
@given(st.binary(max_size=300))
def test_garbage_bytes_map(data: bytes) -> None:
    try:
        occ = mai.read_map_text(data, "g.map")
    except FileFormatError as exc:
        assert exc.path == "g.map"
        return
    assert occ.dtype == np.bool_ and occ.ndim == 2


VALID_MAP = map_source(["..@.G", "@.S.T", "O..W."], "\r\n", final=False).encode()


@FAST
@given(st.lists(st.tuples(st.integers(0, len(VALID_MAP) - 1), st.sampled_from(["del", "ins", "set"]),
                          st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_map_raises_only_format_error(edits: list[tuple[int, str, int]]) -> None:
    data = bytearray(VALID_MAP)
    apply_edits(data, edits)
    try:
        occ = mai.read_map_text(bytes(data), "m.map")
    except FileFormatError:
        return
    assert occ.dtype == np.bool_ and occ.ndim == 2


@FAST
@given(st.text(alphabet=st.sampled_from(list("typeoctilhgwdma 0123456789\n\r\t.@GSOTWx")), max_size=200))
def test_garbage_text_map(text: str) -> None:
    try:
        mai.read_map_text(text)
    except FileFormatError:
        pass


# ----------------------------------------------------------------------------- .scen

@pytest.mark.parametrize("n, count, first, last", [
    (256, 1000, (0, (16, 199), (16, 202), 3.0, 2), (99, (108, 31), (25, 132), 397.83051910, 1001)),
    (512, 2080, (0, (334, 130), (335, 127), 3.41421356, 2), (207, (26, 214), (199, 51), 828.53109588, 2081)),
    (1024, 4010, (0, (690, 961), (691, 962), 1.41421356, 2), (400, (51, 415), (842, 147), 1603.24090728, 4011)),
])
def test_shared_scen_files(movingai_dir: Path, n: int, count: int, first: tuple, last: tuple) -> None:
    path = movingai_dir / f"London_0_{n}.map.scen"
    scens = mai.read_scen(path)
    assert len(scens) == count
    for s, (bucket, start, goal, optimal, line) in ((scens[0], first), (scens[-1], last)):
        assert (s.bucket, s.start, s.goal, s.optimal, s.line) == (bucket, start, goal, optimal, line)
        assert (s.map_name, s.width, s.height, s.decimals) == (f"London_0_{n}.map", n, n, 8)
    assert [s.line for s in scens] == list(range(2, count + 2))
    mai.check_scenarios(mai.read_map(movingai_dir / f"London_0_{n}.map"), scens, path, f"London_0_{n}.map")


def test_scen_map_field_path_whitespace_and_no_version() -> None:
    text = ("1 maps/street/London_0_256.map 256 256 199 16 202 16 3\n"
            "2\tC:\\bench\\maps\\x.map\t4\t3\t3\t2\t0\t0\t397.831\n")
    a, b = mai.read_scen_text(text)
    assert (a.bucket, a.map_name, a.start, a.goal, a.optimal, a.line, a.decimals) == \
        (1, "London_0_256.map", (16, 199), (16, 202), 3.0, 1, 0)
    assert (b.bucket, b.map_name, b.width, b.height, b.start, b.goal, b.line, b.decimals) == \
        (2, "x.map", 4, 3, (2, 3), (0, 0), 2, 3)


def test_scen_tab_separated_map_path_with_spaces() -> None:
    (s,) = mai.read_scen_text("version 1.0\r\n0\tmy maps/a b.map\t2\t2\t0\t0\t1\t1\t1.4142\r\n")
    assert (s.map_name, s.start, s.goal, s.decimals, s.line) == ("a b.map", (0, 0), (1, 1), 4, 2)


def test_scen_printed_precision() -> None:
    (s,) = mai.read_scen_text("version 1\n0\tm.map\t400\t400\t0\t0\t1\t1\t397.831")
    assert s.decimals == 3 and math.isclose(s.tolerance, 5e-4)
    assert s.matches(397.83051910)  # printed to 6 significant digits
    assert not s.matches(397.8330)
    (e,) = mai.read_scen_text("0 m.map 9 9 0 0 1 1 1.5e1\n")
    assert e.optimal == 15.0 and e.decimals == 0
    (f,) = mai.read_scen_text("0 m.map 9 9 0 0 1 1 1.4142135623730951\n")
    assert f.matches(math.sqrt(2)) and not f.matches(1.4142)


@pytest.mark.parametrize("text, line, fragment", [
    ("version 2\n0 m.map 2 2 0 0 1 1 1\n", 1, "version 1"),
    ("version 1\n0 m.map 2 2 0 0 1 1\n", 2, "9 tab-separated fields"),
    ("version 1\n\n0 m.map 2 2 0 0 1 1 1 7\n", 3, "got 10"),
    ("0 m.map 2 2 0 0 1 1 1\n0 m.map 2 2 a 0 1 1 1\n", 2, "start x"),
    ("0 m.map 2 2 0 -1 1 1 1\n", 1, "start y"),
    ("x m.map 2 2 0 0 1 1 1\n", 1, "bucket"),
    ("0 m.map 2 2 0 0 1 1 nan\n", 1, "optimal length"),
    ("0 m.map 2 2 0 0 1 1 inf\n", 1, "optimal length"),
    ("0 m.map 2 2 0 0 1 1 -1\n", 1, "optimal length"),
    ("0 m.map 2 2 0 0 1 1 1e999\n", 1, "optimal length"),
    ("0 m.map 2 2 0 0 2 1 1\n", 1, "goal (x=2, y=1) is outside the 2x2"),
    ("0 m.map 0 2 0 0 0 1 1\n", 1, "positive map width"),
    ("0 m.map 2 2 0 0 1 1 1\n0 m.map/ 2 2 0 0 1 1 1\n", 2, "map file name"),
    (b"0 m.map 2 2 0 0 1 1 1\n0 \xff.map 2 2 0 0 1 1 1\n", 2, "UTF-8"),
])
def test_malformed_scen_reports_line(text: str | bytes, line: int, fragment: str) -> None:
    with pytest.raises(FileFormatError) as exc:
        mai.read_scen_text(text, "bad.scen")
    assert (exc.value.path, exc.value.line) == ("bad.scen", line), str(exc.value)
    assert fragment in exc.value.message


def test_check_scenarios_errors() -> None:
    occ = mai.read_map_text(map_source(["...", ".@.", "..."]))
    good = "version 1\n0\tm.map\t3\t3\t0\t0\t2\t2\t2.82842712\n"
    mai.check_scenarios(occ, mai.read_scen_text(good), "s.scen", "m.map")
    cases = [
        (good + "0\tm.map\t3\t4\t0\t0\t2\t2\t1\n", "3x4 map"),
        (good + "0\tm.map\t3\t3\t1\t1\t2\t2\t1\n", "start (x=1, y=1) is an impassable"),
        (good + "0\tm.map\t3\t3\t0\t0\t1\t1\t1\n", "goal (x=1, y=1) is an impassable"),
        (good + "0\tother.map\t3\t3\t0\t0\t2\t2\t1\n", "'other.map'"),
    ]
    for text, fragment in cases:
        with pytest.raises(FileFormatError) as exc:
            mai.check_scenarios(occ, mai.read_scen_text(text), "s.scen", "m.map")
        assert (exc.value.path, exc.value.line) == ("s.scen", 3) and fragment in exc.value.message


@FAST
@given(st.binary(max_size=300))
def test_garbage_bytes_scen(data: bytes) -> None:
    try:
        mai.read_scen_text(data, "g.scen")
    except FileFormatError:
        pass


VALID_SCEN = "version 1\n0\tm.map\t4\t4\t0\t0\t3\t3\t4.24264069\n1\tm.map\t4\t4\t1\t0\t2\t3\t3.41421356\n"


@FAST
@given(st.lists(st.tuples(st.integers(0, len(VALID_SCEN) - 1), st.sampled_from(["del", "ins", "set"]),
                          st.characters(codec="utf-8")), min_size=1, max_size=4))
def test_mutated_scen_raises_only_format_error(edits: list[tuple[int, str, str]]) -> None:
    text = list(VALID_SCEN)
    apply_edits(text, edits)
    try:
        scens = mai.read_scen_text("".join(text), "m.scen")
    except FileFormatError:
        return
    for s in scens:
        assert 0 <= s.start[0] < s.height and 0 <= s.start[1] < s.width and s.optimal >= 0


def test_missing_scen_file(tmp_path: Path) -> None:
    with pytest.raises(TrapbenchError, match="x.scen: no such file"):
        mai.read_scen(tmp_path / "x.scen")


# ----------------------------------------------------------------------------- movingai: family

def test_london_256_uses_longest_scenario(movingai_dir: Path) -> None:
    path = movingai_dir / "London_0_256.map"
    rows = [ln.split("\t") for ln in (movingai_dir / "London_0_256.map.scen").read_text().splitlines()[1:]]
    best_i = max(range(len(rows)), key=lambda i: (float(rows[i][8]), -i))
    best = rows[best_i]
    res = resolve(f"movingai:{path}")
    w = res.world
    assert w.start == (int(best[5]), int(best[4])) and w.goal == (int(best[7]), int(best[6]))
    assert w.name == "London_0_256" and w.shape == (256, 256) and w.cell_size == 1.0 and w.altitude == 20.0
    assert f"London_0_256.map.scen line {best_i + 2} (longest, optimal {float(best[8]):.2f})" in res.note
    ep = w.metadata["endpoints"]
    assert ep["method"] == "scen" and ep["line"] == best_i + 2 and ep["optimal_length"] == float(best[8])
    assert w.metadata["source"]["path"] == str(path.resolve())
    assert "MovingAI" in w.metadata["attribution"] and "OpenStreetMap" in w.metadata["attribution"]
    # a bare file name is looked up in the shared data
    assert resolve("movingai:London_0_256.map").world.content_hash() == w.content_hash()


def write_map_file(folder: Path, name: str, rows: list[str]) -> Path:
    p = folder / name
    p.write_text(map_source(rows))
    return p


CORNER_ROWS = [".@.....", "@@.....", ".......", "..@@@..", ".......", "......@"]


def test_corner_fallback(tmp_path: Path) -> None:
    p = write_map_file(tmp_path, "corners.map", CORNER_ROWS)
    res = resolve(f"movingai:{p}")
    # (0,0) is an isolated cell; in the large region (0,2) and (2,0) tie for the top-left corner
    # (row-major first wins); (5,6) is blocked, (4,6) and (5,5) tie for the bottom-right.
    assert (res.world.start, res.world.goal) == ((0, 2), (4, 6))
    assert res.world.metadata["endpoints"]["method"] == "corners"
    assert "no .scen file" in res.note and "corner" in res.note
    assert res.world.name == "corners"


def test_corner_endpoints_edge_cases() -> None:
    assert mai.corner_endpoints(np.array([[True, False], [True, True]])) == ((0, 1), (0, 1))
    with pytest.raises(WorldError):
        mai.corner_endpoints(np.ones((3, 3), dtype=bool))


def test_scen_beside_variants(tmp_path: Path) -> None:
    p = write_map_file(tmp_path, "m.map", CORNER_ROWS)
    (tmp_path / "m.scen").write_text("version 1\n0\tm.map\t7\t6\t2\t0\t6\t2\t5\n0\tm.map\t7\t6\t3\t0\t3\t2\t2\n"
                                     "0\tm.map\t7\t6\t0\t2\t6\t0\t6\n0\tm.map\t7\t6\t0\t4\t6\t4\t6\n")
    res = resolve(f"movingai:{p}")
    assert (res.world.start, res.world.goal) == ((2, 0), (0, 6))  # first of the two longest
    assert "m.scen line 4" in res.note
    (tmp_path / "m.map.scen").write_text("version 1\n")  # preferred, but empty: corners
    res = resolve(f"movingai:{p}")
    assert res.world.metadata["endpoints"]["method"] == "corners" and "m.map.scen has no problems" in res.note


def test_scen_beside_that_does_not_fit(tmp_path: Path) -> None:
    p = write_map_file(tmp_path, "m.map", CORNER_ROWS)
    (tmp_path / "m.map.scen").write_text("version 1\n0\tm.map\t7\t6\t2\t0\t6\t2\t5\n0\tm.map\t7\t6\t1\t0\t6\t2\t5\n")
    with pytest.raises(FileFormatError) as exc:
        resolve(f"movingai:{p}")
    assert exc.value.path.endswith("m.map.scen") and exc.value.line == 3


def test_explicit_endpoints_and_scale(tmp_path: Path) -> None:
    p = write_map_file(tmp_path, "m.map", CORNER_ROWS)
    res = resolve(f"movingai:{p},start=2:3,goal=5:0,cell=2.5,alt=35")
    w = res.world
    assert (w.start, w.goal, w.cell_size, w.altitude) == ((2, 3), (5, 0), 2.5, 35.0)
    assert w.metadata["endpoints"]["method"] == "options" and "options" in res.note


@pytest.mark.parametrize("opts, error", [
    (",start=0:1,goal=4:4", WorldError),      # start in an obstacle
    (",start=2:2,goal=9:9", WorldError),      # goal outside the grid
    (",start=2:2", ParameterError),           # goal missing
    (",start=2-2,goal=4:4", ParameterError),
    (",cell=0", ParameterError),
    (",cell=abc", ParameterError),
    (",alt=inf", ParameterError),
    (",speed=3", ParameterError),
    (",other.map", ParameterError),
])
def test_bad_options(tmp_path: Path, opts: str, error: type[Exception]) -> None:
    p = write_map_file(tmp_path, "m.map", CORNER_ROWS)
    with pytest.raises(error):
        resolve(f"movingai:{p}{opts}")


def test_missing_map_world(tmp_path: Path) -> None:
    with pytest.raises(TrapbenchError, match="no such file"):
        resolve(f"movingai:{tmp_path / 'none.map'}")
    with pytest.raises(TrapbenchError, match="no such file"):
        resolve("movingai:not_a_shared_map.map")
    with pytest.raises(ParameterError):
        resolve("movingai:")
