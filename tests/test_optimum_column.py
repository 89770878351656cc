"""The optimum (or best proven bound) of results/optimum.json beside each planner's steps in the report."""

from bench.optimum import best_bounds
from bench.report.tables import optimum_cell
from bench.results.aggregate import Row


def _row(test_map, uavs=3, actions=4):
    return Row(planner="ga", label="GA", train_map=None, test_map=test_map, uavs=uavs, actions=actions,
               reward="shaped", budget=None, budget_unit="", offline=True, learns=False)


def test_optimum_or_bound_per_task():
    bounds = best_bounds()
    assert optimum_cell(bounds, _row("E3")) == ("33 (optimum)", 33, True)
    assert optimum_cell(bounds, _row("E1")) == ("41 (optimum)", 41, True)  # the walks model
    text, steps, is_opt = optimum_cell(bounds, _row("random:12:12:1"))
    assert text == f"≥ {steps} (bound)" and not is_opt and steps >= 41
    assert optimum_cell(bounds, _row("E1", uavs=5))[0] == "—"  # not solved: another UAV count
    assert optimum_cell(bounds, _row("E3", actions=8))[0] == "—"
    assert optimum_cell({}, _row("E3"))[0] == "—"
