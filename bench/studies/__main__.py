"""``python -m bench.studies ARGS`` is ``uavbench studies ARGS``."""

import sys

from bench.cli import main

raise SystemExit(main(["studies", *sys.argv[1:]]))
