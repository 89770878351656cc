"""``python -m bench.cli``: the ``uavbench`` command."""

import sys

from bench.cli import main

sys.exit(main())
