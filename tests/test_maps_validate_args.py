"""``uavbench maps validate``: options may come before or between the map files."""

from __future__ import annotations

from bench.cli import main
from envs.maps import load_map


def test_option_before_the_files(tmp_path, capsys):
    files = []
    for ref in ("random:16:16:1", "maze:16:16:1"):
        path = tmp_path / f"{ref.replace(':', '_')}.txt"
        path.write_text(load_map(ref).to_text())
        files.append(str(path))
    assert main(["maps", "validate", "--unreachable", "ignore", *files]) == 0
    out = capsys.readouterr().out
    assert all(f"OK {f}" in out for f in files)
    assert main(["maps", "validate", files[0], "--no-such-option"]) == 2
