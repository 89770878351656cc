"""``python -m bench.studies ARGS`` is ``uavbench studies ARGS``."""

from bench.studies.cli import main

raise SystemExit(main())
