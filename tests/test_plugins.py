"""Planners by entry point: the template package (examples/planner_plugin) installed into a temporary folder
and run through the CLI (list, settings, evaluate, render, an experiment on two worker processes, its report);
broken plug-ins (an import error, not a Planner, a built-in's name) are one line naming the distribution."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "examples" / "planner_plugin"
BROKEN = {"bad_import": "no_such_module_for_uavbench:Planner", "not_planner": "json:JSONDecoder",
          "greedy": "json:dumps", "misnamed": "uavbench_nearest:NearestPlanner"}


def _fake_dist(site: Path, name: str, entries: dict[str, str]) -> None:
    """An installed distribution's metadata only (what importlib.metadata reads), declaring ``entries``."""
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    lines = "".join(f"{k} = {v}\n" for k, v in entries.items())
    (info / "entry_points.txt").write_text(f"[uavbench.planners]\n{lines}")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The template installed with pip into a folder (no venv: ``--target``), the broken plug-ins beside it."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = tmp / "src"
    shutil.copytree(TEMPLATE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    site = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index",
                    "--target", str(site), str(src)], check=True, capture_output=True, timeout=300)
    assert (site / "uavbench_nearest-0.1.0.dist-info" / "entry_points.txt").is_file()
    broken = tmp / "broken"
    _fake_dist(broken, "uavbench-broken", BROKEN)
    return tmp


def _cli(site: Path, *args: str, broken: bool = False, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    path = [str(site / "site")] + ([str(site / "broken")] if broken else [])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True, text=True, env=env,
                          cwd=cwd or ROOT, timeout=300)


def test_listed_beside_the_builtins_and_broken_ones_warned(site: Path) -> None:
    from planners.registry import REGISTRY

    r = _cli(site, "planners", broken=True)
    assert r.returncode == 0, r.stderr
    names = [line.split("\t")[0] for line in r.stdout.splitlines()]
    assert names == [*REGISTRY, "nearest"]  # every built-in, the plug-in after them; the broken ones left out
    assert "plug-in:uavbench-nearest" in r.stdout.splitlines()[-1]
    warnings = r.stderr.strip().splitlines()
    assert len(warnings) == 4 and all(w.startswith("uavbench: warning: ") and "uavbench-broken" in w for w in warnings)
    for name in BROKEN:
        assert sum(f"'{name}'" in w for w in warnings) == 1, name
    assert any("built-in planner's" in w for w in warnings if "'greedy'" in w)
    shown = _cli(site, "planners", "nearest")
    assert shown.returncode == 0 and "avoid_nfz: bool = true" in shown.stdout and "claim: bool = true" in shown.stdout


def test_evaluate_and_render_with_typed_settings(site: Path, tmp_path: Path) -> None:
    r = _cli(site, "evaluate", "--planner", "nearest", "--map", "E2", "--episodes", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["planner"] == "nearest" and out["coverage"] == 1.0 and out["collisions_uav"] == 0
    bad = _cli(site, "evaluate", "--planner", "nearest", "--map", "E2", "--set", "claim=3")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "claim must be true or false" in bad.stderr
    png = tmp_path / "nearest.png"
    drawn = _cli(site, "render", "--planner", "nearest", "--map", "E1", "--out", str(png))
    assert drawn.returncode == 0, drawn.stderr
    assert png.stat().st_size > 0


@pytest.mark.parametrize("name", ["bad_import", "not_planner", "misnamed"])
def test_broken_plugin_is_one_line_exit_2(site: Path, name: str) -> None:
    r = _cli(site, "evaluate", "--planner", name, "--map", "E1", "--episodes", "1", broken=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "uavbench-broken" in r.stderr and f"'{name}'" in r.stderr, r.stderr


def test_builtin_keeps_a_clashing_name(site: Path) -> None:
    r = _cli(site, "evaluate", "--planner", "greedy", "--map", "E2", "--episodes", "1", "--json", broken=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["coverage"] == 1.0


def _experiment(path: Path, planners: str) -> Path:
    path.write_text(f'name = "plug"\nepisodes = 2\ntest_maps = ["E1", "E2"]\nuavs = [3]\nseeds = [0, 1]\n{planners}\n')
    return path


def test_experiment_on_workers_and_its_report(site: Path, tmp_path: Path) -> None:
    exp = _experiment(tmp_path / "plug.toml", 'planners = ["nearest", "greedy"]')
    out = tmp_path / "out"
    ran = _cli(site, "run", str(exp), "--out", str(out), "--jobs", "2")  # spawned workers resolve it too
    assert ran.returncode == 0, ran.stderr
    records = [json.loads(p.read_text()) for p in (out / "runs" / "plug" / "records").glob("*.json")]
    mine = [r for r in records if r["cell"]["planner"] == "nearest"]
    assert len(records) == 8 and len(mine) == 4 and all(r["status"] == "ok" for r in records)
    assert all(r["cell"]["label"] == "Nearest cell (plug-in)" for r in mine)
    assert all(r["manifest"]["packages"]["uavbench-nearest"] == "0.1.0" for r in mine)
    assert all("uavbench-nearest" not in r["manifest"]["packages"] for r in records if r not in mine)
    rep = _cli(site, "report", str(exp), "--out", str(out))
    assert rep.returncode == 0, rep.stderr
    for table in ("table3.md", "aggregate.md", "planners.md"):
        assert "Nearest cell (plug-in)" in (out / "tables" / table).read_text(), table
    typed = _experiment(tmp_path / "typed.toml", "[planners.nearest]\nsettings = { claim = 2 }")
    refused = _cli(site, "run", str(typed), "--out", str(out))
    assert refused.returncode == 2 and "claim must be true or false" in refused.stderr


def test_broken_plugin_in_an_experiment_is_refused_before_work(site: Path, tmp_path: Path) -> None:
    exp = _experiment(tmp_path / "bad.toml", 'planners = ["greedy", "bad_import"]')
    r = _cli(site, "run", str(exp), "--out", str(tmp_path / "out"), broken=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert str(exp) in r.stderr and "uavbench-broken" in r.stderr and "No module named" in r.stderr
    assert not (tmp_path / "out" / "runs" / "plug" / "records").exists()


def test_a_worker_adopts_the_drivers_plugin(site: Path) -> None:
    """A Ray worker (or any process whose path lacks the plug-in) resolves it from what its group carries."""
    ref = f"'nearest', 'uavbench_nearest:NearestPlanner', 'uavbench-nearest', '0.1.0', {str(site / 'site')!r}"
    code = ("from planners.plugins import Plugin, adopt\nfrom planners import PLANNERS\n"
            f"assert 'nearest' not in PLANNERS\nadopt(Plugin({ref}))\n"
            "print(PLANNERS['nearest'].label)\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "Nearest cell (plug-in)", r.stderr


def test_groups_carry_the_plugin(site: Path, tmp_path: Path) -> None:
    exp = _experiment(tmp_path / "plug.toml", 'planners = ["nearest", "greedy"]')
    code = ("from bench.experiment import load_experiment\nfrom bench.run.groups import make_groups\n"
            f"e = load_experiment({str(exp)!r})\n"
            "gs = make_groups(e, e.cells())\n"
            "print(sorted((g.head.planner, g.plugin.dist if g.plugin else None) for g in gs)[0])\n")
    env = {**os.environ, "PYTHONPATH": str(site / "site")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "('greedy', None)", r.stderr
    code2 = code.replace("[0])", "[-1])")
    r = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.stdout.strip() == "('nearest', 'uavbench-nearest')", r.stderr


def test_the_templates_own_tests_pass(site: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(site / "site")}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(TEMPLATE / "tests"),
                        "--rootdir", str(TEMPLATE), "-o", "addopts="], capture_output=True, text=True, env=env,
                       cwd=site, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "3 passed" in r.stdout


def test_import_planners_reads_no_entry_points() -> None:
    code = ("import planners, planners.plugins as p\n"
            "assert p._declared_among.cache_info().currsize == 0\n"
            "planners.PLANNERS['greedy']\nassert 'greedy' in planners.PLANNERS\n"
            "assert p._declared_among.cache_info().currsize == 0\nprint('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.stdout.strip() == "ok", r.stderr


@pytest.mark.slow
def test_ray_workers_resolve_a_plugin_found_on_the_drivers_path(site: Path, tmp_path: Path) -> None:
    """The driver found the plug-in on a sys.path entry of its own (no PYTHONPATH): Ray tasks still run it."""
    pytest.importorskip("ray")
    exp = _experiment(tmp_path / "plug.toml", 'planners = ["nearest", "greedy"]')
    out = tmp_path / "out"
    argv = ["run", str(exp), "--out", str(out), "--backend", "ray", "--jobs", "1"]
    code = (f"import sys\nsys.path.insert(0, {str(site / 'site')!r})\nfrom bench.cli import main\n"
            f"raise SystemExit(main({argv!r}))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    records = [json.loads(p.read_text()) for p in (out / "runs" / "plug" / "records").glob("*.json")]
    assert len(records) == 8 and all(r["status"] == "ok" for r in records)
    assert {r["manifest"]["backend"] for r in records} == {"ray"}
