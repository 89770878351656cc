"""Command lines that used to fail: ``maps validate`` with an option before the files, ``optimum`` with an
OR-Tools backend where OR-Tools is missing."""

from __future__ import annotations

import bench.optimum
from bench.cli import main
from envs.maps import load_map


def test_maps_validate_option_before_the_files(tmp_path, capsys):
    files = []
    for ref in ("random:16:16:1", "maze:16:16:1"):
        path = tmp_path / f"{ref.replace(':', '_')}.txt"
        path.write_text(load_map(ref).to_text())
        files.append(str(path))
    assert main(["maps", "validate", "--unreachable", "ignore", *files]) == 0
    out = capsys.readouterr().out
    assert all(f"OK {f}" in out for f in files)
    assert main(["maps", "validate", files[0], "--no-such-option"]) == 2


def test_optimum_walks_without_ortools_is_one_line(tmp_path, capsys, monkeypatch):
    path = tmp_path / "random16.txt"
    path.write_text(load_map("random:16:16:1").to_text())
    monkeypatch.setattr(bench.optimum, "have_cpsat", lambda: False)
    assert main(["optimum", "--maps", str(path), "--backend", "walks", "--time-limit", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs OR-Tools" in err[0]


def test_n_starts_for_movingai_and_generated_maps(tmp_path, capsys):
    rows = load_map("rooms:16:16:4").to_text().replace("S", ".").replace("N", ".").replace("#", "@").splitlines()
    path = tmp_path / "rooms16.map"
    path.write_text("type octile\nheight 16\nwidth 16\nmap\n" + "\n".join(rows) + "\n")
    assert len(load_map(f"starts:16:{path}").starts) == 16
    assert len(load_map("starts:24:maze:24:24:1").starts) == 24
    assert main(["evaluate", "--planner", "darp", "--map", str(path), "--uavs", "16", "--episodes", "1"]) == 2
    assert "8 start cell(s) but 16 UAVs" in capsys.readouterr().err
    assert main(["evaluate", "--planner", "darp", "--map", str(path), "--n-starts", "16", "--uavs", "16",
                 "--episodes", "1", "--json"]) == 0
    assert main(["evaluate", "--planner", "darp", "--map", "E1", "--n-starts", "4", "--episodes", "1"]) == 2
    assert "start cells of a text map are its S cells" in capsys.readouterr().err
