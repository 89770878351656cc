"""The paper's studies (Figs 5-20) and two of ours: run them, then draw each as a PNG with its data as CSV.

A study is an experiment file ``bench/experiments/study_*.toml`` (the ordinary schema, runnable with
``uavbench run``) plus an entry of :data:`STUDIES` here that says

- which **variants** to run beside the file's planners: the same planner table with some settings changed
  (PPO decentralized, one value of a one-factor sweep, PPO with a new generated map every episode). An experiment
  holds one table per planner, so each variant is expanded into an experiment of its own with the *same
  name*: all of a study's records share one folder, and a variant cell equal to a base cell (the centre of
  a sweep) has the same config hash and runs once;
- which **figures** to draw from the records: what is on x and y, one line (or bar) per what, one panel per
  what, the paper's statement, and the expected direction, from which the one-line summary is written.

Outputs, under ``OUT`` (default ``results/``)::

    OUT/runs/STUDY/records/*.json          the runner's records (``uavbench studies run``)
    OUT/figures/figNN_*.png, .csv          every figure and its data: mean and 95% CI over seeds per point
    OUT/STUDIES.md                         one section per study: provenance, and one line per figure

(``uavbench report`` reads STUDIES.md into REPORT.md's studies section; the studies never write REPORT.md.)

Every value is the mean over seeds of each seed's mean over its evaluation episodes, with the half-width of
the 95% Student-t confidence interval over seeds (:func:`bench.results.aggregate.mean_ci`); every line is written from
the records (nothing typed in), and says the budget. Files are written atomically (temporary file, rename).

Commands::

    uavbench studies list                          studies, their cells, trainings and estimated cost
    uavbench studies run [STUDY ...] [--jobs N]    run (resumable: finished cells are skipped)
    uavbench studies figures [STUDY ...]           figures, CSVs and STUDIES.md from the records
    uavbench studies maps                          (re)write the generated map files the studies use
    uavbench genmap --size 16 --seed 3 --out FILE  one random connected map (envs.maps.random_map)

``python -m bench.studies ARGS`` is ``uavbench studies ARGS``.

The package, in the order of the flow: :mod:`~bench.studies.definitions` (the studies as data: variants and
figures), :mod:`~bench.studies.variants` (a study -> its experiments, run as one), :mod:`~bench.studies.cost`
(what ``studies list`` estimates), :mod:`~bench.studies.points` (records -> points -> series),
:mod:`~bench.studies.plot` (PNG and CSV), :mod:`~bench.studies.summary` (the one line per figure),
:mod:`~bench.studies.markdown` (STUDIES.md), :mod:`~bench.studies.maps` (the generated maps) and
:mod:`~bench.studies.cli` (the commands).
"""
