"""The results model: a run's :class:`~bench.results.record.Record`, the store that writes and reads them,
the one aggregation over them and the provenance stated beside every number."""
