"""Running an experiment: groups of cells (:mod:`~bench.run.groups`), a backend that runs them
(:mod:`~bench.run.backends`), the progress line (:mod:`~bench.run.progress`) and the driver that writes
their records (:mod:`~bench.run.runner`, :func:`run_experiment`)."""

from bench.run.runner import RunSummary, run_experiment

__all__ = ["RunSummary", "run_experiment"]
