"""The benchmark harness: CLI, evaluation, rendering, speed benchmarks, the experiment runner and reports.

Its parts stand in layers, lowest first; a module imports from its own part and the layers below only
(``tests/test_layout.py`` keeps it, as it keeps ``envs -> planners -> bench``):

1. ``cli.common`` (the options and argument types every command's parser shares), ``stats`` (intervals and
   aggregate statistics)
2. ``evaluate`` (fly a planner, measure it), ``render`` (draw a rollout)
3. ``validation`` (checkpoint choice on validation maps), ``optimum`` (the exact solver's cached table)
4. ``recipes`` (training recipes as files)
5. ``experiment`` (experiment files and the cells they expand to)
6. ``results`` (records, runs.csv, aggregation)
7. ``run`` (the runner), ``speed`` (benchmarks), ``export``, ``tune``
8. ``check`` (a quick run against a baseline), ``report`` (tables, figures, REPORT.md, the unknown-map report)
9. ``studies`` (the paper's studies: experiments, figures)
10. ``cli`` (the one command table, ``uavbench``) and the ``python -m`` entry points

JSON, atomic writes and provenance (``git_commit``, ``package_versions``, ``machine``) are
:mod:`planners.atomic` and :mod:`planners.provenance`: model files need them too, and planners cannot import
bench.
"""
