"""Moving AI maps: the importer, the pocket rule, the connectivity rule for 8 actions, and the
small CLI fixes (every bad file of `maps validate` reported, `evaluate --json` without a training curve)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bench.cli import main
from bench.cli.evaluate import brief_summary
from envs import EnvConfig, Scenario
from envs.maps import MAX_SIDE, MapError, check_actions, load_map, movingai_map, parse_map

# 6 x 8, every Moving AI symbol: . G S passable (S is swamp, not a start), @ O T W blocked
MAP = """type octile
height 6
width 8
map
..@@....
.G....T.
.S..OO..
@@......
..W.....
.......@
"""
FIRST_ROW_LINE = 5
# the same with a one-cell pocket at row 5, column 7 (its three neighbours blocked): file line 10, column 8
POCKETED = MAP.replace("..W.....\n.......@", "..W...@@\n......@.")


def write(tmp_path, text, name="m.map"):
    p = tmp_path / name
    p.write_text(text)
    return p


def one_error_line(capsys, argv, code=2):
    assert main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ---- the importer ----------------------------------------------------------------------------------------
def test_symbols_and_header():
    gm = movingai_map(MAP, "m.map", starts="random")
    assert gm.shape == (6, 8) and gm.starts == () and not gm.nfz.any()
    rows = MAP.splitlines()[4:]
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            assert gm.obstacle[r, c] == (ch in "@OTW"), (r, c, ch)
    assert not gm.obstacle[2, 1]  # their S: swamp, passable; never one of our start cells


def test_load_map_reads_map_files_directly_with_corner_starts(tmp_path):
    gm = load_map(write(tmp_path, MAP))
    # corner rule: breadth-first (N, E, S, W) from the free cell nearest the top-left, 8 cells, row-major
    assert gm.starts == ((0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (1, 3), (2, 0), (2, 1))
    assert gm.to_text().splitlines()[0] == "SS##...."
    assert parse_map(gm.to_text()).to_text() == gm.to_text()  # the text form is a valid map of ours
    assert load_map(write(tmp_path, MAP.replace("\n", "\r\n"), "crlf.map")).to_text() == gm.to_text()


def test_crop_and_error_places_in_file_coordinates(tmp_path):
    gm = movingai_map(MAP, "m.map", crop=(1, 2, 4, 5), starts="random")
    assert gm.to_text() == "....#\n..##.\n.....\n#....\n"
    with pytest.raises(MapError, match="does not fit the 6x8 map"):
        movingai_map(MAP, "m.map", crop=(3, 3, 4, 4))
    # a pocket inside a crop is reported at its line and column in the file
    with pytest.raises(MapError) as err:
        movingai_map(POCKETED, "p.map", crop=(2, 2, 4, 6))
    assert f"p.map:{FIRST_ROW_LINE + 5}:8:" in str(err.value) and "unreachable" in str(err.value)


BAD = [
    ("no_type", MAP.replace("type octile\n", ""), "no 'type' line", None),
    ("wrong_type", MAP.replace("octile", "hex"), "only 'octile' is read", ":1"),
    ("bad_height", MAP.replace("height 6", "height six"), "height must be an integer", ":2"),
    ("zero_width", MAP.replace("width 8", "width 0"), "width must be an integer", ":3"),
    ("unknown_header", MAP.replace("width 8", "width 8\ncolour red"), "unknown header line", ":4"),
    ("twice", MAP.replace("width 8", "width 8\nwidth 8"), "given twice", ":4"),
    ("no_map_line", MAP.split("map\n")[0], "no 'map' line", None),
    ("short", MAP.rsplit(".......@\n", 1)[0], "5 map rows, the header says height 6", ":9"),
    ("long", MAP + "........\n", "more map rows", ":11"),
    ("ragged", MAP.replace("..W.....", "..W...."), "row has 7 cells, the header says width 8", ":9"),
    ("symbol", MAP.replace("..W.....", "..W..x.."), "unknown Moving AI symbol 'x'", ":9:6"),
    ("too_big", f"type octile\nheight 4\nwidth {MAX_SIDE + 1}\nmap\n" + ("." * (MAX_SIDE + 1) + "\n") * 4,
     f"width {MAX_SIDE + 1} outside the supported range", None),
    ("pocket", POCKETED, "unreachable", ":10:8"),
]


@pytest.mark.parametrize("case,text,reason,where", BAD, ids=[b[0] for b in BAD])
def test_bad_map_files_one_line(tmp_path, case, text, reason, where):
    p = write(tmp_path, text, f"{case}.map")
    with pytest.raises(MapError) as err:
        load_map(p)
    msg = str(err.value)
    assert msg.startswith(str(p)) and reason in msg and "\n" not in msg, msg
    if where:
        assert msg.startswith(f"{p}{where}:"), msg


def test_too_big_says_crop(tmp_path):
    p = write(tmp_path, BAD[-2][1])
    with pytest.raises(MapError, match="--crop R0 C0 H W"):
        load_map(p)
    gm = movingai_map(p.read_text(), str(p), crop=(0, 0, 4, MAX_SIDE))
    assert gm.shape == (4, MAX_SIDE)


def test_bad_header_through_the_cli_exits_2_with_one_line(tmp_path):
    p = write(tmp_path, MAP.replace("octile", "hex"))
    for cmd in (["maps", "import", str(p)], ["evaluate", "--planner", "greedy", "--map", str(p)]):
        out = subprocess.run([sys.executable, "-m", "bench", *cmd], capture_output=True, text=True)
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert lines == [f"uavbench: error: {p}:1: map type 'hex', only 'octile' is read"], out.stderr


# ---- scenario starts ----------------------------------------------------------------------------------------
SCEN = "version 1\n" + "".join(f"0\tm.map\t8\t6\t{x}\t{y}\t0\t0\t9.0\n" for x, y in
                               [(7, 0), (3, 5), (7, 0), (0, 0), (4, 1)])


def test_scen_starts_in_order_and_cropped(tmp_path):
    scen = write(tmp_path, SCEN, "m.scen")
    gm = movingai_map(MAP, "m.map", starts=str(scen), n_starts=3)
    assert gm.starts == ((0, 0), (0, 7), (5, 3))  # first 3 distinct starts (x = column, y = row), row-major
    gm = movingai_map(MAP, "m.map", crop=(0, 3, 6, 5), starts=str(scen))
    assert gm.starts == ((0, 4), (1, 1), (5, 0))  # (0, 0) lies outside the crop


@pytest.mark.parametrize("line,reason", [
    ("0\tm.map\t9\t6\t1\t1\t0\t0\t1\n", "scenario for a 6x9 map"),
    ("0\tm.map\t8\t6\t2\t0\t0\t0\t1\n", "start x=2 y=0 is a blocked cell"),
    ("0\tm.map\t8\t6\t8\t0\t0\t0\t1\n", "outside the 6x8 map"),
    ("0\tm.map\t8\t6\n", "4 fields"),
    ("0\tm.map\t8\t6\tone\t0\t0\t0\t1\n", "must be integers"),
])
def test_bad_scen_one_line(tmp_path, line, reason):
    scen = write(tmp_path, "version 1\n" + line, "bad.scen")
    with pytest.raises(MapError) as err:
        movingai_map(MAP, "m.map", starts=str(scen))
    assert str(err.value).startswith(f"{scen}:2: ") and reason in str(err.value)
    with pytest.raises(MapError, match="no such scenario file"):
        movingai_map(MAP, "m.map", starts=str(tmp_path / "none.scen"))


# ---- maps import from the CLI ----------------------------------------------------------------------------
def test_import_cli_writes_the_text_map(tmp_path, capsys):
    src, scen, out = write(tmp_path, MAP), write(tmp_path, SCEN, "m.scen"), tmp_path / "sub" / "m.txt"
    argv = ["maps", "import", str(src), "--crop", "0", "0", "6", "8", "--starts", str(scen), "--out", str(out)]
    assert main(argv) == 0
    assert f"wrote {out}: m: 6x8" in capsys.readouterr().out
    gm = load_map(out)
    assert gm.starts == ((0, 0), (0, 7), (1, 4), (5, 3)) and not list(out.parent.glob(".*"))
    assert main(["maps", "import", str(src), "--starts", "random", "--n-starts", "2"]) == 0
    cap = capsys.readouterr()
    assert parse_map(cap.out).starts == () and "imported" in cap.err  # stdout holds the map alone
    assert main(["evaluate", "--planner", "greedy", "--map", str(src), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["coverage"] == 1.0  # a raw .map evaluates with one command


@pytest.mark.parametrize("argv,msg", [
    (["maps", "validate", "E1", "--crop", "0", "0", "4", "4"], "--crop applies to maps import only"),
    (["maps", "show", "E1", "--out", "x.txt"], "--out applies to maps import only"),
    (["maps", "import", "E1", "E2"], "takes one FILE.map"),
    (["maps", "import", "envs/maps/E1.txt"], "envs/maps/E1.txt:1: not a Moving AI map"),
    (["maps", "show", "E1", "--actions", "8"], "--actions applies to maps validate only"),
])
def test_import_cli_refusals(capsys, argv, msg):
    assert msg in one_error_line(capsys, argv)


# ---- pockets ----------------------------------------------------------------------------------------------
def test_pockets_refused_or_made_obstacles(tmp_path, capsys):
    with pytest.raises(MapError, match=r"unreachable from the start cells.*--pockets obstacle"):
        movingai_map(POCKETED, "p.map")
    gm = movingai_map(POCKETED, "p.map", pockets="obstacle")
    assert gm.dropped == 1 and gm.obstacle[5, 7] and gm.n_coverable == movingai_map(MAP, "m").n_coverable - 3
    assert gm.unreachable(diagonal=False).sum() == 0
    # the same rule for text maps, through load_map and the CLI
    p = write(tmp_path, "S.#.\n..#.\n###.\n....\n", "t.txt")
    assert load_map(p, pockets="obstacle").dropped == 7
    assert main(["maps", "validate", str(p), "--pockets", "obstacle"]) == 0
    assert "7 unreachable cell(s) made obstacles" in capsys.readouterr().out
    out = tmp_path / "p.txt"
    assert main(["maps", "import", str(write(tmp_path, POCKETED, "p.map")), "--pockets", "obstacle",
                 "--out", str(out)]) == 0
    assert "1 unreachable cell(s) made obstacles" in capsys.readouterr().out
    assert main(["evaluate", "--planner", "greedy", "--map", str(out), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["coverage"] == 1.0  # coverage over the reachable part


def test_pockets_without_starts_keep_the_largest_region():
    text = "....#..\n....#..\n....###\n.......\n"  # a 4-cell pocket top right
    gm = parse_map(text, "t", pockets="obstacle")
    assert gm.dropped == 4 and gm.obstacle[0, 5] and gm.n_coverable == 19


# ---- connectivity rule: a diagonal move checks only its destination -----------------------------------------
DIAG = "S..#....\n...#....\n...#....\n###.....\n........\n"  # the right part is reached only across a corner


def test_diagonal_only_region_needs_8_actions():
    gm = parse_map(DIAG, "d.txt")  # valid as a map: the 8-action rule
    with pytest.raises(MapError) as err:
        Scenario(EnvConfig(map="E1", n_uavs=1, actions=4), grid=gm)
    msg = str(err.value)
    assert msg.startswith("d.txt:1:5: 25 coverable cell(s) reachable only by diagonal moves") and "8 actions" in msg
    with pytest.raises(MapError):
        check_actions(gm, 5)
    sc = Scenario(EnvConfig(map="E1", n_uavs=1, actions=8), grid=gm)
    assert (sc.distances_from(np.array([0]))[sc.coverable] >= 0).all()  # the simulator reaches every cell
    assert parse_map(DIAG, "d", pockets="obstacle").dropped == 25  # pockets use the 4-action rule


@pytest.mark.parametrize("planner", ["greedy", "ga", "boustrophedon"])
def test_planners_cover_a_diagonal_only_region_with_8_actions(tmp_path, capsys, planner):
    p = write(tmp_path, DIAG, "d.txt")
    argv = ["evaluate", "--planner", planner, "--map", str(p), "--uavs", "1", "--episodes", "1", "--json"]
    assert main(argv + ["--actions", "8"]) == 0
    assert json.loads(capsys.readouterr().out)["coverage"] == 1.0
    assert "reachable only by diagonal moves" in one_error_line(capsys, argv + ["--actions", "4"])


def test_validate_checks_the_action_set(tmp_path, capsys):
    p = write(tmp_path, DIAG, "d.txt")
    assert "reachable only by diagonal" in one_error_line(capsys, ["maps", "validate", str(p)])
    assert main(["maps", "validate", str(p), "--actions", "8"]) == 0


# ---- small things --------------------------------------------------------------------------------------------
def test_validate_reports_every_bad_file(tmp_path, capsys):
    bad1 = write(tmp_path, "S...\n..?.\n....\n....\n", "b1.txt")
    bad2 = write(tmp_path, MAP.replace("octile", "hex"), "b2.map")
    assert main(["maps", "validate", str(bad1), "E1", str(bad2), str(tmp_path / "none.txt")]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 3 and str(bad1) in err[0] and str(bad2) in err[1] and "none.txt" in err[2]
    assert all(line.startswith("uavbench: error: ") for line in err)
    assert cap.out.count("OK ") == 1
    assert main(["maps", "validate", "E1", "E2"]) == 0


def test_brief_summary_drops_bulky_info():
    curve = {"coverage": [0.5] * 3000, "timesteps": list(range(3000))}
    s = brief_summary({"coverage": 1.0, "curve": curve, "big": list(range(1000)), "small": [1, 2],
                       "model": "/no/such/model.zip", "model_timesteps": 5})
    assert s == {"coverage": 1.0, "small": [1, 2], "model": "/no/such/model.zip", "model_timesteps": 5,
                 "omitted": ["big", "curve"]}


def test_evaluate_json_of_the_shipped_model_is_short(capsys):
    assert main(["evaluate", "--planner", "ppo", "--map", "E1", "--episodes", "1", "--json"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)
    assert len(out) < 3000 and "curve" not in d and d["omitted"] == ["curve"]
    assert d["model_trained_on"].startswith("E1, 3 UAVs") and d["model_curve_points"] > 100
