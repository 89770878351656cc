"""``uavbench export --format bundle``: one archive of an experiment (its file, maps, records, tables, figures,
versions); ``uavbench report`` rebuilds the same tables from it unpacked elsewhere, the map files gone."""

from __future__ import annotations

import json
import os
import tarfile
import zipfile
from pathlib import Path

import pytest

from bench.cli import main
from bench.experiment import load_experiment
from bench.run.runner import run_experiment


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A finished experiment on a built-in map, a map file named by its absolute path and a generated map;
    its report written."""
    tmp = tmp_path_factory.mktemp("bundle")
    grid = tmp / "maps" / "mine.txt"
    assert main(["genmap", "--size", "8", "--seed", "3", "--out", str(grid)]) == 0
    exp = tmp / "small.toml"
    exp.write_text(f'name = "small"\nepisodes = 1\ntest_maps = ["E2", "{grid}", "maze:9:9:2"]\nuavs = [3]\n'
                   'seeds = [0, 1]\nplanners = ["greedy", "random"]\n')
    out = tmp / "out"
    with open(os.devnull, "w") as devnull:
        assert run_experiment(load_experiment(exp), out=out, stream=devnull).ok
    assert main(["report", str(exp), "--out", str(out)]) == 0
    return exp, out, grid


@pytest.fixture(scope="module")
def bundles(finished, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The experiment's bundle as .tar.gz and as .zip."""
    exp, out, _ = finished
    folder = tmp_path_factory.mktemp("archives")
    made = {}
    for suffix in (".tar.gz", ".zip"):
        made[suffix] = folder / f"small{suffix}"
        assert main(["export", str(exp), "--results", str(out), "--format", "bundle", "--out", str(made[suffix])]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["small.tar.gz", "small.zip"]  # no temporary file left
    return made


def _unpack(archive: Path, into: Path) -> Path:
    if archive.suffix == ".zip":
        with zipfile.ZipFile(archive) as z:
            z.extractall(into)
    else:
        with tarfile.open(archive) as t:
            t.extractall(into, filter="data")
    (root,) = into.iterdir()
    return root


def _tables(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((folder / "tables").iterdir())}


@pytest.mark.parametrize("suffix", [".tar.gz", pytest.param(".zip", marks=pytest.mark.slow)])
def test_report_rebuilds_the_same_tables_elsewhere(finished, bundles, tmp_path, suffix):
    _, out, grid = finished
    saved = grid.read_bytes()
    grid.unlink()  # the other machine has no such file: the bundle's copy is read
    try:
        root = _unpack(bundles[suffix], tmp_path / "elsewhere")
        packed = _tables(root)
        for t in list((root / "tables").iterdir()):
            t.unlink()
        assert main(["report", "--out", str(root)]) == 0
    finally:
        grid.write_bytes(saved)
    rebuilt = _tables(root)
    assert rebuilt == packed == _tables(out)
    assert {"table3.md", "planners.csv", "aggregate.csv", "runs.csv"} <= set(rebuilt)


def test_bundle_holds_the_experiment_maps_records_and_versions(finished, bundles, tmp_path):
    exp, out, grid = finished
    root = _unpack(bundles[".tar.gz"], tmp_path / "x")
    index = json.loads((root / "bundle.json").read_text())
    assert root.name == "small" and (root / "small.toml").read_bytes() == exp.read_bytes()
    kinds = {m["ref"]: m["kind"] for m in index["maps"]}
    assert kinds == {"E1": "builtin", "E2": "builtin", str(grid): "file", "maze:9:9:2": "generated"}
    mine = next(m for m in index["maps"] if m["kind"] == "file")
    assert (root / mine["file"]).read_bytes() == grid.read_bytes()
    records = sorted((root / "runs" / "small" / "records").glob("*.json"))
    assert len(records) == 12 and len(list((out / "runs" / "small" / "records").glob("*.json"))) == 12
    assert {"numpy", "torch", "python"} <= set(index["exported_on"]["packages"])
    assert index["measured_on"] and index["measured_on"][0]["machine"]["cores"] == os.cpu_count()
    assert any(f.startswith("figures/") and f.endswith(".png") for f in index["files"])
    assert all(len(v) == 64 for v in index["files"].values())
    assert (root / "REPORT.md").is_file()


def test_a_changed_record_is_refused(bundles, tmp_path, capsys):
    root = _unpack(bundles[".zip"], tmp_path / "x")
    rec = next((root / "runs" / "small" / "records").glob("*.json"))
    rec.write_text(rec.read_text().replace('"coverage"', '"coverage" ', 1))
    assert main(["report", "--out", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and rec.name in err and "changed since the bundle was written" in err


def test_bad_bundle_requests_are_one_line_and_leave_nothing(finished, tmp_path, capsys):
    exp, out, _ = finished
    bad = tmp_path / "b.rar"
    assert main(["export", str(exp), "--results", str(out), "--format", "bundle", "--out", str(bad)]) == 2
    assert "a bundle is a .tar.gz, .tgz, .zip file" in capsys.readouterr().err
    assert main(["export", str(exp), "--results", str(tmp_path / "none"), "--format", "bundle",
                 "--out", str(tmp_path / "b.tgz")]) == 2
    assert "no records" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
