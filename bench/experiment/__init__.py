"""Experiments as files: the TOML schema, its validation, and the cells an experiment expands to.

An experiment is a product of axes (BenchMARL's ``Benchmark(algorithms, tasks, seeds)``)::

    name        = "paper"                     # names the records folder
    description = "what it reproduces"
    episodes    = 5                           # evaluation episodes per cell
    train_maps  = ["E1"]                      # learners train here ...
    test_maps   = ["E1", "E2", "E3"]          # ... and every planner is evaluated here
    uavs        = [3]
    actions     = [4]                         # 4, 5 or 8
    rewards     = ["shaped"]                  # T1, T2, T3, shaped
    seeds       = [0, 1, 2, 3, 4]
    skip_unregistered = false                 # true: warn and skip planners not in the registry
    unreachable = "error"                     # "ignore": cells no UAV reaches are not coverable (counted)

    [env]                                     # optional: more EnvConfig fields for every cell
    i_max = 200

    [planners.ppo]                            # one table per planner (registry name)
    budgets  = [60000]                        # agent-steps for learners, the planner's unit otherwise
    budget_unit = "agent-steps"               # optional: what the budget counts, for the tables
    settings = { n_copies = 8 }               # planner settings (checked by its settings dataclass)
    env      = { starts = "random" }          # optional EnvConfig overrides for this planner

    [planners.ppo_paper]                      # a variant: a registered planner under another name,
    planner  = "ppo"                          # one more row with its own settings and label
    label    = "PPO (paper's observation)"

    [planners.ppo_uavbench]
    planner  = "ppo"
    recipe   = "ppo_uavbench"                 # a training recipe's settings (bench/recipes/, episode maps
    settings = { n_copies = 16 }              # included) under the table's own (bench.experiment.recipe_ref)

Cells: for every planner, ``train_maps x test_maps x uavs x actions x rewards x seeds x budgets``.
Learners are trained once per (train map, uavs, actions, reward, seed, budget) and then transferred to
every test map; non-learners have no train map and run per test map. Everything is checked before any
work starts: an unknown key, a wrong type, a missing map or planner, a negative budget, a planner setting
its planner refuses (checked by building the planner, exactly as ``--set`` is), an empty or repeated list
entry, an experiment too large to run raise :class:`ExperimentError` (a ``ValueError`` whose message is one
line), which the CLI turns into exit 2.

A cell's config hash covers the *content* of its maps (:func:`envs.maps.map_digest`), not only their names:
editing a map file reruns the cells that use it, and trains their learners again.
"""

from bench.experiment.model import EXPERIMENTS_DIR, Cell, Experiment, ExperimentError, PlannerSpec
from bench.experiment.parse import load_experiment, parse_experiment, resolve

__all__ = ["EXPERIMENTS_DIR", "Cell", "Experiment", "ExperimentError", "PlannerSpec", "load_experiment",
           "parse_experiment", "resolve"]
