"""The peers' side of ``uavbench bench env --peers`` (:mod:`bench.speed.peer_table`): their pinned
requirements, ``setup.sh`` (``make peers``) and the runner scripts each peer's interpreter runs; these files
import nothing of this repo (:mod:`._protocol` is also this repo's timing loop, :func:`bench.speed.loop.rate`)."""
