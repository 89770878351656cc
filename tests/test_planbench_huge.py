"""``uavbench bench plan --huge``: every planner in its own process, peak memory recorded."""

import json

from bench.cli import main
from bench.speed import plan as planbench


def test_huge_table_measures_each_planner_in_its_own_process(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(planbench, "HUGE_SIDE", 16)  # the 256x256 run's code path on a small map
    out = tmp_path / "huge.json"
    assert main(["bench", "plan", "--huge", "--skip", "main", "--skip", "scaling", "--planners", "darp,greedy",
                           "--huge-uavs", "4", "--huge-maps", "rooms", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| darp | rooms16_s1 | 4 |" in text and "peak memory MB" in text
    recs = json.loads(out.read_text())["huge"]
    assert {r["planner"] for r in recs} == {"darp", "greedy"}
    assert all(r["coverage"] == 1.0 and r["peak_rss_mb"] > 10 and r["collisions_uav"] == 0 for r in recs)


def test_huge_options_are_checked():
    assert main(["bench", "plan", "--huge", "--huge-uavs", "129"]) == 2
    assert main(["bench", "plan", "--huge", "--huge-maps", "spiral"]) == 2
