"""The studies (bench/studies.py): every study file and its variants load, the budgets fit the 2-hour
target, the generated maps are what the generator writes, and a tiny study (greedy, random and GA at tiny
budgets, a GA variant sweep) runs end to end into PNG + CSV + STUDIES.md, written atomically."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import pytest

from bench.cli import main
from bench.experiment import EXPERIMENTS_DIR
from bench.results.aggregate import mean_ci
from bench.results.store import load_records, records_path
from bench.run import run_experiment
from bench.studies import cost, definitions, markdown, points, variants
from bench.studies.definitions import STUDIES, Fig, Study, Variant
from bench.studies.summary import _trend, summary
from envs.maps import load_map, random_map
from planners.atomic import atomic_write

TINY = """
name = "study_tiny"
episodes = 1
train_maps = ["E1"]
test_maps = ["E1", "E2"]
uavs = [3, 4]
actions = [4]
rewards = ["shaped"]
seeds = [0, 1]

[planners.ga]
budgets = [2]
settings = { population = 8, offspring = 8 }
budget_unit = "generations"

[planners.greedy]

[planners.random]
"""

TINY_STUDY = Study("study_tiny", (
    Fig("tiny_coverage", "Fig T", "coverage vs uavs", "coverage", "uavs", panels="test_map",
        claim="coverage rises", expect="rises"),
    Fig("tiny_steps", "Fig T", "steps per map", "steps", "test_map", kind="bar", claim="-"),
    Fig("tiny_sweep", "Fig T", "GA population", "steps", "setting:population", series="base_label",
        groups=("population",), claim="-",
        where=({"planner": "ga", "uavs": 3, "test_map": "E1"},)),
), variants=(Variant("population", "ga", {"population": 12}, "population=12"),
             Variant("population", "ga", {"population": 8}, "population=8")))  # = the base: no new cells


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("study")
    path = tmp / "study_tiny.toml"
    path.write_text(TINY)
    out = tmp / "out"
    run = variants.combined(TINY_STUDY, path)
    res = run_experiment(run, out=out, jobs=1, stream=open(os.devnull, "w"))  # noqa: SIM115
    assert res.ok
    return path, out


def test_every_study_file_loads_with_its_variants_and_fits_the_budget():
    files = sorted(p.stem for p in EXPERIMENTS_DIR.glob("study_*.toml"))
    assert files == sorted(STUDIES)
    total = 0.0
    for s in STUDIES.values():
        run = variants.combined(s)
        assert {e.name for e in run.parts} == {s.name}  # one records folder per study
        assert len(run.parts) == 1 + len(s.variants)  # no study variant equals its base
        total += cost.estimate(s, run=run)["worker_s"]
    assert total / 2 < 100 * 60, "training alone must leave room for evaluation in ~2 h with 2 jobs"
    papers = {f.paper for s in STUDIES.values() for f in s.figures}
    assert {f"Fig {n}" for n in range(5, 21)} <= papers


def test_sweep_centre_is_one_cell_shared_by_every_sweep():
    s = STUDIES["study_ppo_sweeps"]
    run = variants.combined(s)
    cells = run.cells()
    per_seed = len(cells) // 3
    assert per_seed == 1 + sum(len(v) for v in definitions.SWEEPS.values())
    assert len({c.config_hash for c in cells}) == len(cells)


def test_generated_maps_are_the_generators_output(tmp_path: Path):
    for name, h, w, seed in definitions.MAPS:
        committed = (definitions.MAPS_DIR / name).read_text()
        assert committed == random_map(h, w, seed).to_text(), name
        assert load_map(str(definitions.MAPS_DIR / name)).shape == (h, w)
    out = tmp_path / "m.txt"
    assert main(["genmap", "--size", "10", "--width", "14", "--seed", "3", "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main(["genmap", "--size", "10", "--width", "14", "--seed", "3", "--out", str(out)]) == 0
    assert out.read_bytes() == first and load_map(str(out)).shape == (10, 14)


@pytest.mark.parametrize("argv", [["genmap", "--size", "2", "--seed", "1", "--out", "x.txt"],
                                  ["genmap", "--size", "8", "--seed", "1", "--obstacles", "1.5", "--out", "x.txt"],
                                  ["studies", "figures", "no_such_study"]])
def test_bad_input_is_one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavbench: error:") and "\n" not in err
    assert not (tmp_path / "x.txt").exists()


def test_figures_without_records_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    assert main(["studies", "figures", "study_actions", "--out", str(tmp_path)]) == 2
    assert "no finished records" in capsys.readouterr().err


def test_tiny_study_figures_csv_and_markdown(tiny: tuple[Path, Path]):
    path, out = tiny
    recs = load_records(records_path(out, "study_tiny"))
    # base: ga, greedy, random x 2 maps x 2 UAV counts x 2 seeds; the population=12 variant adds 8 GA cells
    assert len(recs) == 3 * 8 + 8
    written = markdown.write_study(TINY_STUDY, out, path)
    figs = out / "figures"
    for stem in ("tiny_coverage", "tiny_steps", "tiny_sweep"):
        assert (figs / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert figs / f"{stem}.csv" in written
    assert not [p for p in figs.iterdir() if p.name.startswith(".")]  # no temporary files left

    # the CSV holds the mean and CI over seeds of the records (nothing typed in)
    rows = list(csv.DictReader(open(figs / "tiny_coverage.csv")))
    want = [100 * r.metrics["coverage"] for r in recs if r.cell.planner == "random"
            and r.cell.uavs == 4 and r.cell.test_map == "E2" and r.cell.settings == {}]
    got = next(r for r in rows if r["series"] == "Random" and r["x"] == "4" and r["panel"] == "E2")
    assert float(got["mean"]) == pytest.approx(mean_ci(want)[0], rel=1e-5)
    assert float(got["ci95"]) == pytest.approx(mean_ci(want)[1], rel=1e-5)
    assert got["n_seeds"] == "2" and got["seeds"] == "0 1"
    sweep = list(csv.DictReader(open(figs / "tiny_sweep.csv")))
    assert sorted(r["x"] for r in sweep) == ["12", "8"] and {r["series"] for r in sweep} == {"GA (DEAP, tours)"}

    md = (out / "STUDIES.md").read_text()
    assert "<!-- study:study_tiny -->" in md
    for stem in ("tiny_coverage", "tiny_steps", "tiny_sweep"):
        line = next(x for x in md.splitlines() if f"`{stem}`" in x)
        assert "Paper:" in line and f"figures/{stem}.png" in line
    assert "Paper's direction (rises)" not in md  # only learners are judged against the paper's direction


def test_studies_md_keeps_other_sections_and_writes_atomically(tiny: tuple[Path, Path],
                                                               monkeypatch: pytest.MonkeyPatch):
    _, out = tiny
    md = out / "STUDIES.md"
    markdown.update_section(md, "study_other", "## study_other\n\nkept\n")
    markdown.update_section(md, "study_tiny", "## study_tiny\n\nnew\n")
    text = md.read_text()
    assert "kept" in text and "new" in text and text.count("<!-- study:study_tiny -->") == 1

    def boom(fh: object) -> None:
        raise OSError("disk full")

    before = md.read_bytes()
    with pytest.raises(OSError):
        atomic_write(md, boom)
    assert md.read_bytes() == before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_cli_list_and_figures(tiny: tuple[Path, Path], capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch):
    assert main(["studies", "list", "uavs"]) == 0
    assert "study_uavs" in capsys.readouterr().out
    path, out = tiny
    monkeypatch.setitem(STUDIES, "study_tiny", TINY_STUDY)
    monkeypatch.setattr(Study, "path", property(lambda self: path if self.name == "study_tiny"
                                                else EXPERIMENTS_DIR / f"{self.name}.toml"))
    assert main(["studies", "figures", "tiny", "--out", str(out)]) == 0
    assert "tiny_coverage.png" in capsys.readouterr().out


def test_a_study_file_without_an_entry_runs_and_says_it_has_no_figures(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]):
    path = tmp_path / "study_adhoc.toml"
    path.write_text(TINY.replace("study_tiny", "study_adhoc").replace("uavs = [3, 4]", "uavs = [3]")
                    .replace('test_maps = ["E1", "E2"]', 'test_maps = ["E1"]').replace("seeds = [0, 1]", "seeds = [0]"))
    out = tmp_path / "out"
    assert main(["studies", "run", str(path), "--out", str(out), "--jobs", "1"]) == 0
    assert len(load_records(records_path(out, "study_adhoc"))) == 3
    assert main(["studies", "figures", str(path), "--out", str(out)]) == 0
    assert "no figures are defined" in (out / "STUDIES.md").read_text()


def test_curve_points_bin_the_training_curves_by_agent_steps():
    """Each seed's rollouts are binned into equal spans of the longest training; a bin's value is the
    episode-weighted mean of the rollouts in it, so seeds whose episodes end in other rollouts still meet."""
    base = {"learns": True, "label": "PPO", "seed": 0}
    a = {**base, "curve": {"timesteps": [10, 20, 40], "episodes": [1, 3, 2], "coverage": [0.2, 0.6, 0.9]}}
    b = {**base, "seed": 1, "curve": {"timesteps": [30], "episodes": [4], "coverage": [0.5]}}
    pts = points.curve_points("curve:coverage", [a, b], bins=2)
    got = sorted((p["seed"], p["train_steps"], round(p["curve:coverage"], 6)) for p in pts)
    assert got == [(0, 20, round((0.2 + 3 * 0.6) / 4, 6)), (0, 40, 0.9), (1, 40, 0.5)]
    assert points.curve_points("curve:coverage", [{**base, "curve": {}}]) == []
    # rollouts without episodes carry None and are skipped; the clock takes the span's last rollout
    c = {"timesteps": [10, 20, 30, 40], "episodes": [0, 2, 0, 1], "coverage": [None, 0.4, None, 0.8],
         "wall_s": [1.0, 2.0, 3.0, 4.5]}
    pts = points.curve_points("curve:coverage", [{**base, "curve": c}], bins=2)
    assert sorted((p["train_steps"], p["curve:coverage"]) for p in pts) == [(20, 0.4), (40, 0.8)]
    pts = points.curve_points("curve:wall_s", [{**base, "curve": c}], bins=2)
    assert sorted((p["train_steps"], p["curve:wall_s"]) for p in pts) == [(20, 2.0), (40, 4.5)]


def test_trend_wording_says_when_a_change_is_within_the_ci():
    s = points.Series("", "GA", False, xs=[1, 2], stats=[(1.0, 5.0, [0]), (10.0, 5.0, [0])])
    assert _trend(s) == ("rises", True)
    s.stats = [(1.0, 20.0, [0]), (10.0, 20.0, [0])]
    assert _trend(s) == ("rises", False)
    line = summary(Fig("f", "Fig X", "t", "steps", "uavs", claim="-"), [s])
    assert "rises (within the 95% CI)" in line and "flat" not in line


def test_report_md_shows_every_study_figure_with_its_line(tiny: tuple[Path, Path]):
    """STUDIES.md flows one way: `studies figures` writes it (never REPORT.md), the report reads it."""
    from bench.report.markdown import studies_markdown

    path, out = tiny
    rep = out / "REPORT.md"
    rep.write_text("# report\n\n## Differences from the paper\n\n- one\n")
    markdown.write_study(TINY_STUDY, out, path)
    assert rep.read_text() == "# report\n\n## Differences from the paper\n\n- one\n"  # not written back
    text = studies_markdown(out)
    for stem in ("tiny_coverage", "tiny_steps", "tiny_sweep"):
        assert f"![{stem}](figures/{stem}.png)" in text
        assert next(x for x in text.splitlines() if x.startswith(f"**Fig T** `{stem}`"))
    markdown.write_study(TINY_STUDY, out, path)  # a second run replaces the study's section, it does not add one
    assert studies_markdown(out) == text
