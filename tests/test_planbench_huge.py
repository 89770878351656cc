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


def test_huge_cells_take_settings_a_timeout_and_moving_ai_files(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(planbench, "HUGE_SIDE", 16)
    city = tmp_path / "city16.map"
    rows = ("." * 16 if r % 4 == 0 else "..@" * 5 + "." for r in range(16))  # walls with a gap every 4 rows
    city.write_text("type octile\nheight 16\nwidth 16\nmap\n" + "\n".join(rows) + "\n")
    out = tmp_path / "huge.json"
    assert main(["bench", "plan", "--huge", "--skip", "main", "--skip", "scaling", "--planners", "ga,boustrophedon",
                 "--huge-uavs", "3", "--huge-maps", f"maze,{city}", "--huge-set", "ga:generations=2",
                 "--huge-actions", "5",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "lower bound" in text and "| ga | city16 | 3 |" in text
    recs = json.loads(out.read_text())["huge"]
    ga = [r for r in recs if r["planner"] == "ga"]
    assert [r["generations"] for r in ga] == [2, 2] and all(r["settings"] == {"generations": 2} for r in ga)
    assert all(r["lower_bound"] <= r["steps"] and len(r["load_avg"]) == 6 and r["actions"] == 5 for r in recs)
    assert main(["bench", "plan", "--huge", "--skip", "main", "--skip", "scaling", "--planners", "ga",
                 "--huge-uavs", "3", "--huge-maps", "maze", "--huge-timeout", "0.01", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["huge"][0]["error"] == "stopped after 0 s"


def test_huge_settings_and_files_are_checked(tmp_path):
    assert main(["bench", "plan", "--huge", "--huge-set", "nosuch:generations=2"]) == 2
    assert main(["bench", "plan", "--huge", "--huge-set", "ga:generations"]) == 2
    assert main(["bench", "plan", "--huge", "--huge-maps", str(tmp_path / "missing.map")]) == 2
    assert main(["bench", "plan", "--huge", "--huge-timeout", "-1"]) == 2
