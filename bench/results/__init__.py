"""The results model: what a run leaves behind and every reader of it uses.

- :mod:`~bench.results.record`: :class:`~bench.results.record.Record` (cell, metrics, episodes, timings,
  manifest) with its JSON form, the format of ``OUT/runs/NAME/records/*.json``;
- :mod:`~bench.results.store`: the record files (atomic writes, checked reads, the run lock);
- :mod:`~bench.results.metrics`: the one list of metrics (runs.csv, tables, ``check``, export);
- :mod:`~bench.results.aggregate`: the one aggregation (records -> rows over seeds), the one t interval
  (``mean_ci``) and the provenance of a set of records;
- :mod:`~bench.results.runs_csv`: ``tables/runs.csv``, written from records and read back as records;
- :mod:`~bench.results.inputs`: what a report or an export reads (records or runs.csv, less stale cells);

The runner (:mod:`bench.run`) writes records; the reports (:mod:`bench.report`), the studies
(:mod:`bench.studies`), ``uavbench check`` and ``uavbench export`` read them, all through this package.
"""
