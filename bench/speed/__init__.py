"""Speed benchmarks, one command: ``uavbench bench env|rl|plan|cluster``.

- ``env`` (:mod:`bench.speed.env`): simulator and VecEnv agent-steps per second beside the reference sketch;
- ``rl`` (:mod:`bench.speed.rl`; also ``uavbench bench rl``): RL training throughput, decision latency and the
  shipped models' evaluation;
- ``plan`` (:mod:`bench.speed.plan`): plan time and plan quality of the offline tour planners;
- ``cluster`` (:mod:`bench.run.scaling`): an experiment on Ray clusters of 1, 2, ... nodes of this machine.
"""

from __future__ import annotations

import argparse

#: the benchmarks: name -> ("module:function", help), as the command table of :mod:`bench.cli`
BENCHMARKS: dict[str, tuple[str, str]] = {
    "env": ("bench.speed.env:add_env", "simulator throughput in agent-steps per second (observations included)"),
    "rl": ("bench.speed.rl:add_rl", "RL training throughput (vs the reference sketch) and decision latency"),
    "plan": ("bench.speed.plan:add_plan", "plan time and plan quality of the offline tour planners"),
    "cluster": ("bench.run.scaling:add_cluster", "an experiment on a Ray cluster of 1, 2, ... local nodes: "
                "wall and CPU time per cell"),
}


def add_bench(b: argparse.ArgumentParser) -> None:
    """``uavbench bench``: one subcommand per benchmark."""
    from bench.cli.common import resolve

    sub = b.add_subparsers(dest="benchmark", required=True, metavar="{" + ",".join(BENCHMARKS) + "}")
    for name, (target, help_) in BENCHMARKS.items():
        resolve(target)(sub.add_parser(name, help=help_))
