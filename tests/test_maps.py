"""The map format and its validator: every bad-map case gives a clear message naming file, place, reason."""

import subprocess
import sys

import numpy as np
import pytest

from envs import EnvConfig, MapError, Scenario, builtin_maps, load_map, maze_map, parse_map, random_map


def write(tmp_path, text, name="m.txt", binary=False):
    p = tmp_path / name
    p.write_bytes(text if binary else text.encode())
    return p


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
def test_builtin_maps_load_by_name_and_path(name):
    gm = load_map(name)
    assert gm.shape == (12, 12)
    assert len(gm.starts) == 8 and gm.starts[:3] == ((0, 0), (0, 1), (0, 2))
    by_path = load_map(f"envs/maps/{name}.txt")
    assert np.array_equal(by_path.obstacle, gm.obstacle) and by_path.starts == gm.starts


def test_builtin_complexity_rises():
    e1, e2, e3 = (load_map(n) for n in ("E1", "E2", "E3"))
    assert e1.obstacle.sum() < e2.obstacle.sum() < e3.obstacle.sum()
    assert e1.nfz.sum() == 0 and e2.nfz.sum() > 0 and e3.nfz.sum() > 0
    assert builtin_maps() == ["E1", "E2", "E3"]


def test_roundtrip_text():
    gm = load_map("E3")
    again = parse_map(gm.to_text(), "x")
    assert np.array_equal(again.obstacle, gm.obstacle) and np.array_equal(again.nfz, gm.nfz)
    assert again.starts == gm.starts


def test_windows_line_endings_and_trailing_newlines(tmp_path):
    p = write(tmp_path, "S...\r\n....\r\n....\r\n....\r\n\r\n")
    assert load_map(p).shape == (4, 4)


BAD = [
    ("empty", "", "empty map", None),
    ("blank", "\n\n  \n", "empty map", None),
    ("ragged", "S...\n.....\n....\n....\n", "ragged rows", ":2"),
    ("unknown", "S...\n..x.\n....\n....\n", "unknown character 'x'", ":2:3"),
    ("none_coverable", "####\n#NN#\n#NN#\n####\n", "no coverable cell", None),
    ("unreachable", "S.#.\n..#.\n###.\n....\n", "unreachable", ":1:4"),
    ("walled", "S#..\n##..\n....\n....\n", "walled in", ":1:1"),
    ("too_small", "S..\n...\n...\n", "outside the supported range 4..256", None),
    ("too_big", ("S" + "." * 256 + "\n") * 5, "width 257 outside", None),
    ("blank_inside", "S...\n\n....\n....\n", "blank line", ":2"),
]


@pytest.mark.parametrize("case,text,reason,where", BAD, ids=[b[0] for b in BAD])
def test_bad_maps_have_clear_messages(tmp_path, case, text, reason, where):
    p = write(tmp_path, text, f"{case}.txt")
    with pytest.raises(MapError) as err:
        load_map(p)
    msg = str(err.value)
    assert msg.startswith(str(p)), msg
    assert reason in msg, msg
    if where:
        assert f"{p}{where}" in msg, msg
    assert "\n" not in msg


def test_binary_and_non_utf8(tmp_path):
    with pytest.raises(MapError, match="binary content"):
        load_map(write(tmp_path, b"S...\x00\n", "bin.txt", binary=True))
    with pytest.raises(MapError, match="not UTF-8"):
        load_map(write(tmp_path, b"S..\xff\n....\n", "latin.txt", binary=True))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(MapError, match="no such map file"):
        load_map(tmp_path / "nope.txt")
    with pytest.raises(MapError, match="is a directory"):
        load_map(tmp_path)


def test_fewer_starts_than_uavs(tmp_path):
    p = write(tmp_path, "SS..\n....\n....\n....\n")
    with pytest.raises(MapError, match="2 start cell\\(s\\) but 3 UAVs"):
        Scenario(EnvConfig(map=str(p), n_uavs=3))
    Scenario(EnvConfig(map=str(p), n_uavs=2))


def test_no_starts_gives_seeded_random_starts(tmp_path):
    from envs import CoverageSim

    p = write(tmp_path, "....\n.#..\n....\n..N.\n")
    sc = Scenario(EnvConfig(map=str(p), n_uavs=3))
    a = CoverageSim(sc, 4, seed=7).starts
    b = CoverageSim(sc, 4, seed=7).starts
    assert np.array_equal(a, b)
    assert all(len(set(row)) == 3 for row in a)
    assert sc.coverable[a].all()


def test_random_map_generator_is_seeded_and_connected():
    m1, m2 = random_map(16, 20, seed=3), random_map(16, 20, seed=3)
    assert m1.to_text() == m2.to_text()
    assert random_map(16, 20, seed=4).to_text() != m1.to_text()
    assert m1.shape == (16, 20) and len(m1.starts) == 8


@pytest.mark.parametrize("size", [(12, 12), (9, 15), (24, 24)])
def test_maze_map_generator_is_seeded_connected_and_corridor_like(size):
    """Mazes (training augmentation for E3-like maps): same seed same map, every coverable cell reachable
    (parse_map validates it), a free start row, and mostly one-cell corridors (<= 2 free neighbours)."""
    m = maze_map(*size, seed=5)
    assert m.to_text() == maze_map(*size, seed=5).to_text() != maze_map(*size, seed=6).to_text()
    assert m.shape == size and len(m.starts) == 8 and all(r == 0 for r, _ in m.starts)
    g = np.array([list(row) for row in m.to_text().splitlines()])
    free = g != "#"
    pad = np.pad(free, 1)
    nb = pad[:-2, 1:-1].astype(int) + pad[2:, 1:-1] + pad[1:-1, :-2] + pad[1:-1, 2:]
    corridor = (nb[free][g[free] != "S"] <= 2).mean()
    r = np.array([list(row) for row in random_map(*size, seed=5).to_text().splitlines()]) != "#"
    rp = np.pad(r, 1)
    rnb = rp[:-2, 1:-1].astype(int) + rp[2:, 1:-1] + rp[1:-1, :-2] + rp[1:-1, 2:]
    assert corridor > 0.4 and corridor > (rnb[r] <= 2).mean()  # more corridor than a random map


def test_cli_prints_one_line_and_exits_2(tmp_path):
    p = write(tmp_path, "S...\n..?.\n....\n....\n")
    for cmd in (["maps", "validate", str(p)], ["evaluate", "--planner", "greedy", "--map", str(p)]):
        out = subprocess.run([sys.executable, "-m", "bench", *cmd], capture_output=True, text=True)
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in out.stderr
        assert f"{p}:2:3: unknown character '?'" in lines[0]
